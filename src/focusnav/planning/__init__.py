"""Batched path planning on the privileged maps: the ground-truth waypoints q_k of
eq. 9 and the geodesic distances of the traverse-rate metric. Pure torch, the same
code on CPU and CUDA."""

from focusnav.planning.geodesic import geodesic_distance, neighbour_costs
from focusnav.planning.waypoints import (
  WaypointPlan,
  dilate,
  plan_waypoints,
  resample_polyline,
  wide_regions,
)

__all__ = [
  "WaypointPlan",
  "dilate",
  "geodesic_distance",
  "neighbour_costs",
  "plan_waypoints",
  "resample_polyline",
  "wide_regions",
]
