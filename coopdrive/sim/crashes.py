"""Crash handling: what a frame's contacts do to the road users involved.

:mod:`coopdrive.sim.collisions` finds the contacts (vehicle-vehicle, vehicle-occluder,
vehicle-pedestrian/cyclist); this module applies their consequences: a crashed ego keeps
the kind of its first hit, a background vehicle stops where it crashed, a vehicle does not
enter a building, and struck pedestrians and cyclists are marked.
"""

from __future__ import annotations

import numpy as np

from coopdrive.sim.collisions import frame_contacts
from coopdrive.sim.ego import EgoVehicle


def resolve_contacts(world, before: list[np.ndarray]) -> None:
    """Test the frame's contacts and crash whoever is in one; ``before`` holds each of
    ``world.road.vehicles``' highway-env positions before the frame moved them."""
    vs = world.road.vehicles
    if not vs:
        return
    va = world._vehicle_arrays()
    # a background vehicle that has crashed already stands still: crash() with another
    # vehicle changes nothing for it, so two such wrecks need not be tested against each other
    wrecks = [v.crashed and not isinstance(v, EgoVehicle) for v in vs]
    contacts = frame_contacts(va.xy, va.heading, va.size[:, :2], world.occluder_geometry,
                              world.vrus.state() if len(world.vrus) else None,
                              settled=np.array(wrecks) if sum(wrecks) > 1 else None)
    for i, j in contacts.vehicle_pairs:
        crash(world, vs[i], "vehicle")
        crash(world, vs[j], "vehicle")
    for i in contacts.into_occluder:
        v = vs[i]
        v.position = before[i]  # solid: it stops where it was, it does not enter
        v.speed = 0.0
        v.on_state_update()
        world.invalidate_kinematics()
        crash(world, v, "occluder")
    if len(contacts.vrus_struck):
        world.vrus.strike(contacts.vrus_struck)
        for i in contacts.vehicles_striking:
            crash(world, vs[i], "vru")


def crash(world, v, kind: str) -> None:
    """Vehicle ``v`` crashed into a ``kind`` ("vehicle", "occluder" or "vru")."""
    if isinstance(v, EgoVehicle):
        v.hit_kind = v.hit_kind or kind
    elif not v.crashed:
        # the impact stops a background vehicle where it is: highway-env lets a wreck
        # coast on with its steering at zero (it decelerates at -speed), so a crash
        # between two of them in the junction slid into a third, often the ego
        v.speed = 0.0
        world.invalidate_kinematics()
    v.crashed = True
