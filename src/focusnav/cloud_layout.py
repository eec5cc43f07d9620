"""The channel layout of the fused point cloud P_LC as the student observes it.

The ``cloud`` observation is [B, P, 5]: x, y, z in the robot's yaw frame (z relative
to the base) [m], valid (1.0 for a real point, 0.0 for padding) and source (0.0 LiDAR,
1.0 depth camera). Everything that writes or reads that tensor goes through this
module. Pure code.
"""

from __future__ import annotations

import torch

CLOUD_CHANNELS = ("x", "y", "z", "valid", "source")
"""Channel names, in order."""
XYZ = slice(0, 3)
VALID = 3
SOURCE = 4
NUM_CHANNELS = len(CLOUD_CHANNELS)

LIDAR = 0
"""Source tag of LiDAR points."""
DEPTH = 1
"""Source tag of depth-camera points."""


def pack_cloud(
  points: torch.Tensor, mask: torch.Tensor, source: torch.Tensor
) -> torch.Tensor:
  """(points [B, P, 3], mask [B, P] bool, source [B, P] int) -> cloud [B, P, 5]."""
  return torch.cat(
    [
      points,
      mask.unsqueeze(-1).to(points.dtype),
      source.unsqueeze(-1).to(points.dtype),
    ],
    dim=-1,
  )


def unpack_cloud(
  cloud: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
  """cloud [..., P, 5] -> (points [..., P, 3], mask [..., P] bool, source [..., P]
  int64)."""
  if cloud.shape[-1] != NUM_CHANNELS:
    raise ValueError(
      f"a cloud has {NUM_CHANNELS} channels {CLOUD_CHANNELS}, got {cloud.shape[-1]}"
    )
  return cloud[..., XYZ], cloud[..., VALID] > 0.5, cloud[..., SOURCE].round().long()
