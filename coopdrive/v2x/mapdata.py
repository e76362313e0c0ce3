"""The J2735 MapData message (intersection geometry): SI lanes <-> J2735 values <->
bytes, and lane polylines in the receiver frame for the planner.

Nodes: an SI lane lists its centre-line points as ENU offsets [m] from the
intersection's refPoint. J2735 sends the first node relative to the refPoint and every
other relative to the previous one, in 1 cm units, each in the smallest
NodeOffsetPointXY alternative that fits (node-XY1 .. node-XY6); a step beyond +-327.68 m
becomes an absolute node-LatLon. Each delta is taken from the previous node *as the
receiver will decode it*, so every decoded node is within half a centimetre of its SI
point (no accumulated rounding); an absolute node is within half of 1e-7 deg (0.56 cm).

Decoding keeps what the SI lanes model (nodes, lane type, directions, approaches,
maneuvers, connections, speed limits); node attributes (dWidth, dElevation, per-node
speed limits, ...) are read and validated by the codec but not carried into SI.
Computed lanes are decoded as their reference lane shifted by the offsets; a computed
lane with rotation or scaling is an error naming the lane.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from coopdrive.conventions import MAP_LANES, MAP_POINTS
from coopdrive.geometry import world_to_frame
from coopdrive.v2x import codec, units as U
from coopdrive.v2x.errors import V2XValueError
from coopdrive.v2x.geodesy import GeoOrigin, Pose
from coopdrive.v2x.messages import MapConnection, MapIntersection, MapLane, MapMessage
from coopdrive.v2x.schema import parsed_modules

# (alternative, lowest, highest) [cm], smallest first
NODE_ALTERNATIVES = (
    ("node-XY1", -512, 511), ("node-XY2", -1024, 1023), ("node-XY3", -2048, 2047),
    ("node-XY4", -4096, 4095), ("node-XY5", -8192, 8191), ("node-XY6", -32768, 32767),
)
_VELOCITY = U.Quantity("Velocity", 0.02, 0, 8190, "m/s", 8191, saturate_hi=True)


def _named_bits(type_name: str) -> tuple[str, ...]:
    bits = parsed_modules()["CoopDrive-V2X-MAP"]["types"][type_name]["named-bits"]
    return tuple(name for name, _ in sorted(bits, key=lambda b: int(b[1])))


def maneuver_names() -> tuple[str, ...]:
    """AllowedManeuvers bit names, bit 0 first."""
    return _named_bits("AllowedManeuvers")


def _bits_from_names(names: Sequence[str], all_names: tuple[str, ...], field: str) -> tuple[bytes, int]:
    value = 0
    for name in names:
        if name not in all_names:
            raise V2XValueError(f"{field}: {name!r} is not one of {', '.join(all_names)}", field)
        value |= 1 << (len(all_names) - 1 - all_names.index(name))
    n = len(all_names)
    octets = (n + 7) // 8
    return ((value << (8 * octets - n)).to_bytes(octets, "big"), n)


def _names_from_bits(bits: tuple[bytes, int], all_names: tuple[str, ...]) -> tuple[str, ...]:
    data, n = bits
    value = int.from_bytes(data, "big") >> (8 * len(data) - n) if data else 0
    return tuple(name for i, name in enumerate(all_names[:n]) if value >> (n - 1 - i) & 1)


# --------------------------------------------------------------------------- nodes
def nodes_to_j2735(points: Sequence[tuple[float, float]], ref: GeoOrigin, field: str) -> list[dict]:
    """J2735 NodeXY list for ENU points [m] relative to the refPoint ``ref``."""
    if not 2 <= len(points) <= 63:
        raise V2XValueError(f"{field} has {len(points)} nodes; allowed 2..63", field)
    out, prev = [], (0.0, 0.0)
    for i, (x, y) in enumerate(points):
        dx = U.round_half_away((float(x) - prev[0]) / U.NODE_OFFSET)
        dy = U.round_half_away((float(y) - prev[1]) / U.NODE_OFFSET)
        for name, lo, hi in NODE_ALTERNATIVES:
            if lo <= dx <= hi and lo <= dy <= hi:
                out.append({"delta": (name, {"x": dx, "y": dy})})
                prev = (prev[0] + dx * U.NODE_OFFSET, prev[1] + dy * U.NODE_OFFSET)
                break
        else:
            lat, lon, _ = ref.enu_to_geodetic(float(x), float(y), 0.0)
            qlat = U.LATITUDE.to_j2735(float(lat), f"{field}[{i}].delta.node-LatLon.lat")
            qlon = U.longitude_to_j2735(float(lon), f"{field}[{i}].delta.node-LatLon.lon")
            out.append({"delta": ("node-LatLon", {"lon": qlon, "lat": qlat})})
            e, n, _ = ref.geodetic_to_enu(qlat * 1e-7, qlon * 1e-7, 0.0)
            prev = (float(e), float(n))
    return out


def nodes_from_j2735(nodes: list[dict], ref: GeoOrigin, field: str) -> tuple[tuple[float, float], ...]:
    """ENU points [m] from the refPoint of a decoded NodeXY list."""
    out, prev = [], (0.0, 0.0)
    for i, node in enumerate(nodes):
        name, d = node["delta"]
        if name == "node-LatLon":
            e, n, _ = ref.geodetic_to_enu(d["lat"] * 1e-7, d["lon"] * 1e-7, 0.0)
            prev = (float(e), float(n))
        elif name == "regional":
            raise V2XValueError(f"{field}[{i}].delta: a regional node offset cannot be placed", f"{field}[{i}]")
        else:
            prev = (prev[0] + d["x"] * U.NODE_OFFSET, prev[1] + d["y"] * U.NODE_OFFSET)
        out.append(prev)
    return tuple(out)


# --------------------------------------------------------------------------- lanes
def lane_to_j2735(lane: MapLane, ref: GeoOrigin, field: str) -> dict[str, Any]:
    kinds = [m["name"] for m in _lane_types()]
    if lane.kind not in kinds:
        raise V2XValueError(f"{field}.laneAttributes.laneType={lane.kind!r} is not one of {', '.join(kinds)}",
                            f"{field}.laneAttributes.laneType")
    type_bits = (b"\x00", 8) if lane.kind == "vehicle" else (b"\x00\x00", 16)
    value: dict[str, Any] = {"laneID": lane.lane_id}
    if lane.ingress_approach is not None:
        value["ingressApproach"] = lane.ingress_approach
    if lane.egress_approach is not None:
        value["egressApproach"] = lane.egress_approach
    value["laneAttributes"] = {
        "directionalUse": (bytes([(0x80 if lane.ingress else 0) | (0x40 if lane.egress else 0)]), 2),
        "sharedWith": (b"\x00\x00", 10),
        "laneType": (lane.kind, type_bits),
    }
    names = maneuver_names()
    if lane.maneuvers is not None:
        value["maneuvers"] = _bits_from_names(lane.maneuvers, names, f"{field}.maneuvers")
    value["nodeList"] = ("nodes", nodes_to_j2735(lane.nodes_m, ref, f"{field}.nodeList.nodes"))
    if lane.connections:
        conns = []
        for j, c in enumerate(lane.connections):
            cf = f"{field}.connectsTo[{j}]"
            lane_ref: dict[str, Any] = {"lane": c.lane_id}
            if c.has_maneuver:
                lane_ref["maneuver"] = _bits_from_names(c.maneuvers, names, f"{cf}.connectingLane.maneuver")
            conn: dict[str, Any] = {"connectingLane": lane_ref}
            if c.signal_group is not None:
                conn["signalGroup"] = c.signal_group
            if c.connection_id is not None:
                conn["connectionID"] = c.connection_id
            conns.append(conn)
        value["connectsTo"] = conns
    return value


def _lane_types() -> list:
    return [m for m in parsed_modules()["CoopDrive-V2X-MAP"]["types"]["LaneTypeAttributes"]["members"] if m]


def _lane_from_j2735(v: dict, ref: GeoOrigin, decoded: dict[int, MapLane], field: str) -> MapLane:
    names = maneuver_names()
    kind, _ = v["laneAttributes"]["laneType"]
    use = v["laneAttributes"]["directionalUse"][0][0]
    list_kind, nodes = v["nodeList"]
    if list_kind == "nodes":
        points = nodes_from_j2735(nodes, ref, f"{field}.nodeList.nodes")
    else:
        c = nodes
        if any(k in c for k in ("rotateXY", "scaleXaxis", "scaleYaxis")):
            raise V2XValueError(f"{field}.nodeList.computed: rotated or scaled computed lanes are not supported",
                                f"{field}.nodeList.computed")
        base = decoded.get(c["referenceLaneId"])
        if base is None:
            raise V2XValueError(
                f"{field}.nodeList.computed.referenceLaneId={c['referenceLaneId']} names no earlier lane",
                f"{field}.nodeList.computed.referenceLaneId")
        ox = c["offsetXaxis"][1] * U.NODE_OFFSET
        oy = c["offsetYaxis"][1] * U.NODE_OFFSET
        points = tuple((x + ox, y + oy) for x, y in base.nodes_m)
    conns = tuple(
        MapConnection(
            lane_id=c["connectingLane"]["lane"],
            maneuvers=_names_from_bits(c["connectingLane"]["maneuver"], names) if "maneuver" in c["connectingLane"] else (),
            signal_group=c.get("signalGroup"),
            connection_id=c.get("connectionID"),
            has_maneuver="maneuver" in c["connectingLane"],
        )
        for c in v.get("connectsTo", [])
    )
    return MapLane(
        lane_id=v["laneID"], nodes_m=points, kind=kind, ingress=bool(use & 0x80), egress=bool(use & 0x40),
        ingress_approach=v.get("ingressApproach"), egress_approach=v.get("egressApproach"),
        maneuvers=_names_from_bits(v["maneuvers"], names) if "maneuvers" in v else None,
        connections=conns,
    )


# --------------------------------------------------------------------------- messages
def _ref(lat: float, lon: float, alt: float | None) -> GeoOrigin:
    return GeoOrigin(lat, lon, 0.0 if alt is None else alt)


def map_to_j2735(m: MapMessage) -> dict[str, Any]:
    """The J2735 MapData value of ``m``."""
    value: dict[str, Any] = {}
    if m.minute_of_year is not None:
        value["timeStamp"] = m.minute_of_year
    value["msgIssueRevision"] = m.revision
    if m.layer_type is not None:
        value["layerType"] = m.layer_type
    if m.layer_id is not None:
        value["layerID"] = m.layer_id
    inters = []
    for k, it in enumerate(m.intersections):
        f = f"intersections[{k}]"
        ref_point: dict[str, Any] = {
            "lat": U.LATITUDE.to_j2735(it.ref_lat_deg, f"{f}.refPoint.lat"),
            "long": U.longitude_to_j2735(it.ref_lon_deg, f"{f}.refPoint.long"),
        }
        if it.ref_alt_m is not None:
            ref_point["elevation"] = U.ELEVATION.to_j2735(it.ref_alt_m, f"{f}.refPoint.elevation")
        ref = _ref(ref_point["lat"] * 1e-7, ref_point["long"] * 1e-7,
                   None if it.ref_alt_m is None else ref_point["elevation"] * 0.1)
        g: dict[str, Any] = {}
        if it.name is not None:
            g["name"] = it.name
        g["id"] = {"id": it.intersection_id} if it.region is None else {"region": it.region, "id": it.intersection_id}
        g["revision"] = it.revision
        g["refPoint"] = ref_point
        if it.lane_width_m is not None:
            g["laneWidth"] = U.LANE_WIDTH.to_j2735(it.lane_width_m, f"{f}.laneWidth")
        if it.speed_limits:
            g["speedLimits"] = [
                {"type": t, "speed": _VELOCITY.to_j2735(s, f"{f}.speedLimits[{j}].speed")}
                for j, (t, s) in enumerate(it.speed_limits)
            ]
        g["laneSet"] = [lane_to_j2735(l, ref, f"{f}.laneSet[{j}]") for j, l in enumerate(it.lanes)]
        inters.append(g)
    if inters:
        value["intersections"] = inters
    return value


def map_from_j2735(value: dict[str, Any]) -> MapMessage:
    """The SI MapData of a J2735 value (validated first); road segments are not read."""
    codec.validate("map", value)
    return _map_of_valid(value)


def _map_of_valid(value: dict[str, Any]) -> MapMessage:
    """The SI MapData of a value the codec has validated (decoding validates)."""
    inters = []
    for k, g in enumerate(value.get("intersections", [])):
        rp = g["refPoint"]
        alt = U.ELEVATION.from_j2735(rp["elevation"]) if "elevation" in rp else None
        ref = _ref(rp["lat"] * 1e-7, rp["long"] * 1e-7, alt)
        lanes: dict[int, MapLane] = {}
        ordered = []
        for j, lv in enumerate(g["laneSet"]):
            lane = _lane_from_j2735(lv, ref, lanes, f"intersections[{k}].laneSet[{j}]")
            lanes.setdefault(lane.lane_id, lane)
            ordered.append(lane)
        inters.append(MapIntersection(
            intersection_id=g["id"]["id"], revision=g["revision"],
            ref_lat_deg=rp["lat"] * 1e-7, ref_lon_deg=rp["long"] * 1e-7, lanes=tuple(ordered),
            ref_alt_m=alt, region=g["id"].get("region"),
            lane_width_m=g["laneWidth"] * U.LANE_WIDTH.step if "laneWidth" in g else None,
            speed_limits=tuple((s["type"], _VELOCITY.from_j2735(s["speed"])) for s in g.get("speedLimits", [])),
            name=g.get("name"),
        ))
    return MapMessage(
        revision=value["msgIssueRevision"], intersections=tuple(inters),
        minute_of_year=value.get("timeStamp"), layer_type=value.get("layerType"),
        layer_id=value.get("layerID"),
    )


def encode_map(m: MapMessage) -> bytes:
    """The UPER MessageFrame carrying ``m``."""
    return codec.encode("map", map_to_j2735(m))


def decode_map(frame: bytes) -> MapMessage:
    """The SI MapData carried by a UPER MessageFrame (raises V2XError on bad bytes)."""
    _, value = codec.decode(frame, "map")
    return _map_of_valid(value)


# --------------------------------------------------------------------------- planner input
def lane_polylines(m: MapMessage, origin: GeoOrigin, ego: Pose, max_lanes: int = MAP_LANES,
                   points: int = MAP_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """Lane centre lines in the ego frame (x forward, y left), nearest lanes first.

    Returns ``(lanes, mask)``: lanes (max_lanes, points, 2) float32, each lane resampled
    to ``points`` equally spaced points along its length; mask (max_lanes,) bool.
    """
    found = []
    for it in m.intersections:
        ref = _ref(it.ref_lat_deg, it.ref_lon_deg, it.ref_alt_m if it.ref_alt_m is not None else origin.alt_m)
        for lane in it.lanes:
            p = np.asarray(lane.nodes_m, dtype=np.float64)  # (N, 2) ENU at the refPoint
            wx, wy, _ = ref.enu_to_enu(origin, p[:, 0], p[:, 1], np.zeros(len(p)))
            local = world_to_frame(np.stack([np.asarray(wx), np.asarray(wy)], axis=-1), (ego.x_m, ego.y_m),
                                   ego.heading_rad)  # (N, 2)
            found.append((float(np.min(np.hypot(local[:, 0], local[:, 1]))), lane.lane_id, _resample(local, points)))
    found.sort(key=lambda f: (f[0], f[1]))
    lanes = np.zeros((max_lanes, points, 2), dtype=np.float32)  # (Nl, Np, 2)
    mask = np.zeros(max_lanes, dtype=bool)  # (Nl,)
    for j, (_, _, line) in enumerate(found[:max_lanes]):
        lanes[j] = line
        mask[j] = True
    return lanes, mask


def _resample(line: np.ndarray, points: int) -> np.ndarray:
    """``points`` points equally spaced along polyline ``line`` (N, 2)."""
    seg = np.hypot(*np.diff(line, axis=0).T)  # (N-1,)
    s = np.concatenate([[0.0], np.cumsum(seg)])  # (N,)
    if s[-1] == 0.0:
        return np.repeat(line[:1], points, axis=0)
    t = np.linspace(0.0, s[-1], points)
    return np.stack([np.interp(t, s, line[:, 0]), np.interp(t, s, line[:, 1])], axis=-1)
