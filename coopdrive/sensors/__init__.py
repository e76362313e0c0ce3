"""Sensors: the roadside unit's lidar detector, the ego's front camera and its GNSS.

Each sensor reads a :class:`coopdrive.sim.truth.Snapshot` and draws its randomness from
a ``numpy.random.Generator`` passed in, so the same seed and scene give the same output.
Settings live in :mod:`coopdrive.sensors.config`; the RSU's tracker is
:mod:`coopdrive.tracking`.

- :class:`RsuSensor` -> :class:`Detections` (rsu.py; line of sight in line_of_sight.py)
- :class:`FrontCamera` + :class:`GroundMap` -> :class:`CameraFrame` (camera.py, ground.py; the map is :mod:`coopdrive.sim.truth`'s)
- :class:`Gnss` -> :class:`GnssFix` (gnss.py)
- detector-quality measurement (AP) in quality.py
"""

from coopdrive.sensors.camera import CameraFrame, FrontCamera
from coopdrive.sensors.config import CameraConfig, GnssConfig, RsuSensorConfig, TrackerConfig
from coopdrive.sensors.gnss import Gnss, GnssFix
from coopdrive.sensors.rsu import Detections, RsuSensor
from coopdrive.sim.truth import GroundMap  # the simulator's output the camera renders

__all__ = ["CameraConfig", "CameraFrame", "Detections", "FrontCamera", "Gnss", "GnssConfig",
           "GnssFix", "GroundMap", "RsuSensor", "RsuSensorConfig", "TrackerConfig"]
