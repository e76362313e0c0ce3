"""Vectorised plane geometry: the one home of every geometric helper of the project.

The bottom layer: it imports numpy only. Split by concept:

- :mod:`.frames`: angle wrapping, rotations, world <-> ego (or any pose's) frame, plan
  displacements <-> waypoints;
- :mod:`.boxes`: oriented box corners, overlap tests, convex polygons, areas and IoU;
- :mod:`.segments`: segment and ray crossings, polygon edges, point in polygon;
- :mod:`.polylines`: arc length, projection onto a polyline, poses along it, bend speeds.

Conventions (DESIGN.md): the world frame is x east, y north [m], headings counter-
clockwise from +x [rad]; an ego frame has x forward, y left, origin at the ego's box
centre. Every function takes and returns numpy arrays and works on whole batches.
"""

from coopdrive.geometry.boxes import (box_corners, box_intersection_area, box_iou, boxes_overlap,
                                      convex_overlap, paired_boxes_overlap, points_in_convex, polygon_area)
from coopdrive.geometry.frames import (EPS, cross2, displacements_to_waypoints, frame_to_world, heading_to_frame, rotate,
                                       rotation, unit, waypoints_to_displacements, world_to_frame, wrap_angle)
from coopdrive.geometry.polylines import (CURVATURE_BASE_M, STRAIGHT_MPS, Polyline, PolylineSegments, PolylineSet,
                                          curve_speeds, interp_polyline, polyline_arclength, polyline_segments,
                                          project_on_polyline)
from coopdrive.geometry.segments import (points_in_polygon, polygon_edges, ray_hits, segment_hits,
                                         segments_intersect)

__all__ = [
    "EPS", "box_corners", "box_intersection_area", "box_iou", "boxes_overlap", "convex_overlap",
    "paired_boxes_overlap", "points_in_convex", "polygon_area",
    "cross2", "displacements_to_waypoints", "frame_to_world", "heading_to_frame", "rotate", "rotation", "unit",
    "waypoints_to_displacements", "world_to_frame", "wrap_angle",
    "CURVATURE_BASE_M", "STRAIGHT_MPS", "Polyline", "PolylineSegments", "PolylineSet", "curve_speeds",
    "interp_polyline", "polyline_arclength", "polyline_segments", "project_on_polyline",
    "points_in_polygon", "polygon_edges", "ray_hits", "segment_hits", "segments_intersect",
]
