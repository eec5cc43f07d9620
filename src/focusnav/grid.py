"""The one grid of the robot's surroundings: the privileged maps, the point-cloud crop
and the student's BEV all derive from it.

The grid lives in the robot's yaw-aligned frame (origin at the base, x forward, y left,
z up relative to the base). Cell (i, j) of a map covers
x in [x_min + i res, x_min + (i + 1) res] and y in [y_min + j res, y_min + (j + 1) res]:
i indexes x (the H axis), j indexes y (the W axis), flattened row-major as i * W + j.
The BEV voxel grid adds z bins (the D axis) on the same x-y cells. Pure code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch


@dataclass
class BevGridCfg:
  """Extent and resolution of the maps, the cloud crop and the BEV voxels."""

  x_range: tuple[float, float] = (-1.0, 4.0)
  """Forward extent [m]; the H axis. 4 m ahead: distal waypoints and what the LiDAR
  sees of them (goals lie up to 6 m away)."""
  y_range: tuple[float, float] = (-2.0, 2.0)
  """Leftward extent [m]; the W axis."""
  z_range: tuple[float, float] = (-2.0, 1.0)
  """Height relative to the base [m]; the BEV's D axis (the maps have no z bins).
  Down to 2 m below the base (about 1.2 m below the feet): the ground 2 m ahead on a
  22 degree descent and three steps down a 0.20 m stair are inside."""
  xy_resolution: float = 0.125
  """Cell side in x and y [m]; chosen with the reach so that the student stays within
  its onboard latency budget (``docs/student.md``)."""
  z_resolution: float = 0.3
  """Voxel height [m] (10 bins over the default z extent; the VFE keeps each point's
  offset inside its voxel, so finer heights such as a stair's rise survive)."""

  def __post_init__(self) -> None:
    for name in ("x_range", "y_range", "z_range"):
      lo, hi = getattr(self, name)
      if not lo < hi:
        raise ValueError(f"grid {name} {(lo, hi)} must be increasing")
    if self.xy_resolution <= 0 or self.z_resolution <= 0:
      raise ValueError("grid resolutions must be positive")

  @property
  def map_shape(self) -> tuple[int, int]:
    """(H, W) = (cells along x, cells along y) of the maps and the BEV."""
    return (
      _bins(self.x_range, self.xy_resolution),
      _bins(self.y_range, self.xy_resolution),
    )

  @property
  def shape(self) -> tuple[int, int, int]:
    """(D, H, W) = (z bins, x bins, y bins) of the BEV voxel grid."""
    return (_bins(self.z_range, self.z_resolution), *self.map_shape)

  @property
  def reach(self) -> float:
    """Horizontal distance from the base to the farthest corner of the grid [m]."""
    return math.hypot(
      max(abs(v) for v in self.x_range), max(abs(v) for v in self.y_range)
    )

  def cell_centers(self, device: str | torch.device = "cpu") -> torch.Tensor:
    """[H, W, 2] (x, y) of every cell centre in the yaw frame [m]."""
    h, w = self.map_shape
    r = self.xy_resolution
    x = self.x_range[0] + (torch.arange(h, device=device) + 0.5) * r
    y = self.y_range[0] + (torch.arange(w, device=device) + 0.5) * r
    gx, gy = torch.meshgrid(x, y, indexing="ij")
    return torch.stack([gx, gy], dim=-1)

  def in_bounds(self, points: torch.Tensor) -> torch.Tensor:
    """[..., N] bool: points [..., N, 3] (yaw frame) inside the x, y and z extent."""
    lo = points.new_tensor([self.x_range[0], self.y_range[0], self.z_range[0]])
    hi = points.new_tensor([self.x_range[1], self.y_range[1], self.z_range[1]])
    return ((points >= lo) & (points < hi)).all(dim=-1)


def _bins(extent: tuple[float, float], resolution: float) -> int:
  n = (extent[1] - extent[0]) / resolution
  if n < 1 or abs(n - round(n)) > 1e-6:
    raise ValueError(f"extent {extent} is not a whole number of {resolution} m cells")
  return round(n)
