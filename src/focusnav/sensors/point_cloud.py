"""Cross-modal point cloud P_LC (paper §IV-A.2, eq. 5): LiDAR + depth, robot yaw frame.

LiDAR returns and back-projected depth pixels go to the world frame through each
sensor's (nominal) extrinsics, then into the robot's yaw-aligned frame (origin at the
base, z relative to the base) and are cropped to the BEV bounds. The LiDAR part is
voxel-downsampled there (one point per occupied voxel, its centroid; the voxels nearest
the robot first when there are more than the budget); every valid depth pixel is kept.
The result is a fixed-size padded tensor with a validity mask and a source tag.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from focusnav.models.config import BevGridCfg

LIDAR = 0
DEPTH = 1


@dataclass
class PointCloud:
  points: torch.Tensor
  """[B, P, 3] yaw-aligned robot frame, z relative to the base [m]; 0 where padded."""
  mask: torch.Tensor
  """[B, P] bool, True for real points."""
  source: torch.Tensor
  """[B, P] int64: 0 = LiDAR, 1 = depth camera."""


def yaw_frame(
  points_w: torch.Tensor, base_pos_w: torch.Tensor, base_yaw: torch.Tensor
) -> torch.Tensor:
  """World points [B, N, 3] -> the robot's yaw-aligned frame (base origin)."""
  c, s = base_yaw.cos().unsqueeze(-1), base_yaw.sin().unsqueeze(-1)
  d = points_w - base_pos_w.unsqueeze(1)
  x = c * d[..., 0] + s * d[..., 1]
  y = -s * d[..., 0] + c * d[..., 1]
  return torch.stack([x, y, d[..., 2]], dim=-1)


def in_bounds(points: torch.Tensor, grid: BevGridCfg) -> torch.Tensor:
  """[B, N] bool: inside the BEV grid's x, y and z extent."""
  lo = points.new_tensor([grid.x_range[0], grid.y_range[0], grid.z_range[0]])
  hi = points.new_tensor([grid.x_range[1], grid.y_range[1], grid.z_range[1]])
  return ((points >= lo) & (points < hi)).all(dim=-1)


def voxel_downsample(
  points: torch.Tensor, valid: torch.Tensor, voxel: float, max_points: int
) -> tuple[torch.Tensor, torch.Tensor]:
  """One point per occupied voxel (the centroid of its points).

  Args:
    points: [B, N, 3] [m], within +-100 m of the origin.
    valid: [B, N] bool.
    voxel: Voxel side [m].
    max_points: Output size M; if more voxels are occupied, those whose centroid is
      nearest the origin are kept.

  Returns:
    centroids [B, M, 3] (0 where padded) and mask [B, M].
  """
  b, n, _ = points.shape
  dev = points.device
  span = 1 << 12  # voxel coordinates offset into [0, 4096) per axis
  cell = torch.floor(torch.nan_to_num(points) / voxel).long() + span // 2
  inside = valid & ((cell >= 0) & (cell < span)).all(dim=-1)
  batch = torch.arange(b, device=dev).unsqueeze(-1).expand(b, n)
  key = ((batch * span + cell[..., 0]) * span + cell[..., 1]) * span + cell[..., 2]
  key = key[inside]
  out = points.new_zeros(b, max_points, 3)
  mask = torch.zeros(b, max_points, dtype=torch.bool, device=dev)
  if key.numel() == 0:
    return out, mask
  uniq, inverse = torch.unique(key, return_inverse=True)
  u = uniq.numel()
  sums = points.new_zeros(u, 3).index_add_(0, inverse, points[inside])
  counts = points.new_zeros(u).index_add_(
    0, inverse, torch.ones_like(inverse, dtype=points.dtype)
  )
  centroid = sums / counts.unsqueeze(-1)
  vb = uniq // span**3
  # Nearest first within each batch: sort by (batch, distance).
  dist = centroid.norm(dim=-1).double()
  order = torch.argsort(vb.double() * 1e6 + dist)
  vb, centroid = vb[order], centroid[order]
  first = torch.searchsorted(vb, torch.arange(b, device=dev))
  rank = torch.arange(u, device=dev) - first[vb]
  keep = rank < max_points
  out[vb[keep], rank[keep]] = centroid[keep]
  mask[vb[keep], rank[keep]] = True
  return out, mask


def fuse_point_cloud(
  lidar_w: torch.Tensor,
  lidar_valid: torch.Tensor,
  depth_w: torch.Tensor,
  depth_valid: torch.Tensor,
  base_pos_w: torch.Tensor,
  base_yaw: torch.Tensor,
  grid: BevGridCfg,
  lidar_voxel: float,
  lidar_max_points: int,
) -> PointCloud:
  """P_LC = crop(yaw(V(LiDAR)) ∪ yaw(backprojected depth)) as a padded tensor.

  Args:
    lidar_w: [B, N_l, 3] LiDAR returns, world frame [m].
    lidar_valid: [B, N_l] bool.
    depth_w: [B, N_d, 3] back-projected depth pixels, world frame [m].
    depth_valid: [B, N_d] bool.
    base_pos_w: [B, 3] base position, world frame [m].
    base_yaw: [B] base yaw [rad].
    grid: BEV bounds for the crop.
    lidar_voxel: Voxel side of the LiDAR downsampling [m].
    lidar_max_points: LiDAR budget M_l; P = M_l + N_d.

  Returns:
    Points, mask and source tag, LiDAR first.
  """
  lidar_y = yaw_frame(lidar_w, base_pos_w, base_yaw)
  lidar_ok = lidar_valid & in_bounds(lidar_y, grid)
  lidar_pts, lidar_mask = voxel_downsample(
    lidar_y, lidar_ok, lidar_voxel, lidar_max_points
  )
  depth_y = yaw_frame(depth_w, base_pos_w, base_yaw)
  depth_ok = depth_valid & in_bounds(depth_y, grid)
  depth_y = torch.where(depth_ok.unsqueeze(-1), depth_y, torch.zeros_like(depth_y))
  points = torch.cat([lidar_pts, depth_y], dim=1)
  mask = torch.cat([lidar_mask, depth_ok], dim=1)
  source = torch.cat(
    [
      torch.full(lidar_mask.shape, LIDAR, dtype=torch.long, device=mask.device),
      torch.full(depth_ok.shape, DEPTH, dtype=torch.long, device=mask.device),
    ],
    dim=1,
  )
  return PointCloud(points, mask, source)
