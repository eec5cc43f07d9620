"""Ray pattern for the privileged maps: a robot-centred, yaw-aligned grid of vertical rays.

An mjlab ``RayCastSensor`` accepts any pattern with ``generate_rays``. This one places
one downward ray over the centre of every map cell. Cell (i, j) covers
x in [x_min + i*res, x_min + (i+1)*res], y in [y_min + j*res, ...] of the yaw frame
(i indexes x = forward, j indexes y = left), flattened row-major as i * W + j.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass
class MapGridPatternCfg:
  """Downward rays over the cells of the privileged map grid."""

  x_range: tuple[float, float] = (-1.0, 3.0)
  """Forward extent of the map in the yaw frame [m]."""
  y_range: tuple[float, float] = (-2.0, 2.0)
  """Lateral extent of the map in the yaw frame [m] (+y is left)."""
  resolution: float = 0.1
  """Cell side [m]."""
  origin_height: float = 2.5
  """Ray origins sit this far above the sensor frame (the pelvis) [m], above pillar tops."""

  @property
  def shape(self) -> tuple[int, int]:
    """(H, W) = (cells along x, cells along y)."""
    h = round((self.x_range[1] - self.x_range[0]) / self.resolution)
    w = round((self.y_range[1] - self.y_range[0]) / self.resolution)
    return h, w

  def cell_centers(self, device: str = "cpu") -> torch.Tensor:
    """[H, W, 2] (x, y) of every cell centre in the yaw frame [m]."""
    h, w = self.shape
    r = self.resolution
    x = self.x_range[0] + (torch.arange(h, device=device) + 0.5) * r
    y = self.y_range[0] + (torch.arange(w, device=device) + 0.5) * r
    gx, gy = torch.meshgrid(x, y, indexing="ij")
    return torch.stack([gx, gy], dim=-1)

  def generate_rays(self, mj_model, device: str) -> tuple[torch.Tensor, torch.Tensor]:
    """(local_offsets [H*W, 3], local_directions [H*W, 3]) in the sensor frame."""
    del mj_model
    xy = self.cell_centers(device).reshape(-1, 2)
    offsets = torch.cat([xy, torch.full_like(xy[:, :1], self.origin_height)], dim=-1)
    dirs = torch.zeros_like(offsets)
    dirs[:, 2] = -1.0
    return offsets, dirs
