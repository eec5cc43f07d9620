"""Cross-modal point cloud P_LC (paper §IV-A.2, eq. 5): LiDAR + depth, robot yaw frame.

LiDAR returns are voxel-downsampled in the world frame once per LiDAR frame (one point
per occupied voxel, its centroid); depth pixels are back-projected (eq. 5). Both reach
the world frame through each sensor's (nominal) extrinsics, are expressed in the
robot's yaw-aligned frame (origin at the base, z relative to the base) every step and
cropped to the BEV bounds; the LiDAR part keeps the voxels nearest the robot when there
are more than its budget, every valid depth pixel is kept. The result is a fixed-size
padded tensor with a validity mask and a source tag.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from focusnav.cloud_layout import DEPTH, LIDAR, pack_cloud
from focusnav.grid import BevGridCfg


@dataclass
class PointCloud:
  points: torch.Tensor
  """[B, P, 3] yaw-aligned robot frame, z relative to the base [m]; 0 where padded."""
  mask: torch.Tensor
  """[B, P] bool, True for real points."""
  source: torch.Tensor
  """[B, P] int64: ``LIDAR`` or ``DEPTH`` (``focusnav.cloud_layout``)."""

  def packed(self) -> torch.Tensor:
    """The observation layout [B, P, 5] (``focusnav.cloud_layout``)."""
    return pack_cloud(self.points, self.mask, self.source)


def yaw_frame(
  points_w: torch.Tensor, base_pos_w: torch.Tensor, base_yaw: torch.Tensor
) -> torch.Tensor:
  """World points [B, N, 3] -> the robot's yaw-aligned frame (base origin)."""
  c, s = base_yaw.cos().unsqueeze(-1), base_yaw.sin().unsqueeze(-1)
  d = points_w - base_pos_w.unsqueeze(1)
  x = c * d[..., 0] + s * d[..., 1]
  y = -s * d[..., 0] + c * d[..., 1]
  return torch.stack([x, y, d[..., 2]], dim=-1)


_BOUNDARY = 0.5 + 1e-4
"""The cell of p is floor(p / voxel + _BOUNDARY) (see ``voxel_downsample``)."""


def voxel_downsample(
  points: torch.Tensor,
  valid: torch.Tensor,
  voxel: float,
  max_points: int,
  center: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
  """One point per occupied voxel (the centroid of its points), voxels aligned with
  the axes of ``points``' frame and centred on multiples of ``voxel``: the cell of a
  point p is round(p / voxel). Flat ground at z = 0 (and other surfaces at round
  coordinates) lies mid-voxel, not on a boundary, where float rounding of the hits
  would split it into two layers of voxels at random. The boundaries sit a further
  1e-4 voxel below the odd multiples of voxel / 2, so a surface at such a round
  height (a 0.15 m step top with 0.1 m voxels) also falls in one voxel, whatever
  float error its hits carry (two ray casters of the same scene then agree).

  Args:
    points: [B, N, 3] [m], within +-200 m of the origin.
    valid: [B, N] bool.
    voxel: Voxel side [m].
    max_points: Output size M; if more voxels are occupied, those whose centroid is
      nearest ``center`` are kept. Voxels come nearest first; equal distances keep
      the order of the voxels' cells, so an env's output does not depend on which
      other envs share the call.
    center: [B, 3] reference of "nearest" (default the origin).

  Returns:
    centroids [B, M, 3] (0 where padded) and mask [B, M].
  """
  b, n, _ = points.shape
  dev = points.device
  span = 1 << 12  # voxel coordinates offset into [0, 4096) per axis
  if voxel * span / 2 < 200.0:
    raise ValueError(f"voxel {voxel} m too small for a +-200 m key range")
  out = points.new_zeros(b, max_points, 3)
  mask = torch.zeros(b, max_points, dtype=torch.bool, device=dev)
  # The valid points first (a LiDAR frame's crop keeps about two thirds): every
  # later op runs on them only.
  idx = valid.reshape(-1).nonzero().squeeze(1)
  p = points.reshape(-1, 3).index_select(0, idx)
  cell = torch.floor(torch.nan_to_num(p).div_(voxel).add_(_BOUNDARY)).long()
  cell.add_(span // 2)
  inside = ((cell >= 0) & (cell < span)).all(dim=-1)
  if not bool(inside.all()):
    idx, p, cell = idx[inside], p[inside], cell[inside]
  if idx.numel() == 0:
    return out, mask
  batch = idx // n
  key = ((batch * span + cell[:, 0]) * span + cell[:, 1]) * span + cell[:, 2]
  uniq, inverse = torch.unique(key, return_inverse=True)
  u = uniq.numel()
  sums = points.new_zeros(u, 3).index_add_(0, inverse, p)
  counts = torch.bincount(inverse, minlength=u).to(points.dtype)
  centroid = sums / counts.unsqueeze(-1)
  vb = uniq // span**3
  # Nearest first within each batch: sort by (batch, distance).
  ref = centroid if center is None else centroid - center[vb]
  dist = ref.norm(dim=-1).double()
  order = torch.argsort(vb.double() * 1e6 + dist, stable=True)
  vb, centroid = vb[order], centroid[order]
  first = torch.searchsorted(vb, torch.arange(b, device=dev))
  rank = torch.arange(u, device=dev) - first[vb]
  keep = rank < max_points
  out[vb[keep], rank[keep]] = centroid[keep]
  mask[vb[keep], rank[keep]] = True
  return out, mask


def lidar_frame_cloud(
  hits_w: torch.Tensor,
  valid: torch.Tensor,
  sensor_pos_w: torch.Tensor,
  radius: float,
  voxel: float,
  max_points: int,
) -> tuple[torch.Tensor, torch.Tensor]:
  """One LiDAR frame's returns as the cloud keeps them: those within ``radius`` of
  the sensor horizontally, voxel-downsampled (``voxel_downsample``, nearest the
  sensor first). The simulated LiDAR and the deploy controller both call this.

  Args:
    hits_w: [B, N, 3] returns, world (or odometry) frame [m].
    valid: [B, N] bool.
    sensor_pos_w: [B, 3] sensor position at capture [m].
    radius, voxel, max_points: Crop radius [m], voxel side [m], output size M.

  Returns:
    centroids [B, M, 3] and mask [B, M].
  """
  d = hits_w[..., :2] - sensor_pos_w[:, None, :2]
  near = (d * d).sum(dim=-1) < radius * radius
  return voxel_downsample(hits_w, valid & near, voxel, max_points, center=sensor_pos_w)


def nearest_first(
  points: torch.Tensor, valid: torch.Tensor, max_points: int
) -> tuple[torch.Tensor, torch.Tensor]:
  """Pack the valid points [B, N, 3] nearest the origin into [B, M, 3] and a mask."""
  m = min(max_points, points.shape[1])
  dist = torch.where(
    valid, points.norm(dim=-1), torch.full_like(points[..., 0], torch.inf)
  )
  d, idx = torch.topk(dist, m, dim=1, largest=False)
  out = torch.gather(points, 1, idx.unsqueeze(-1).expand(-1, -1, 3))
  mask = torch.isfinite(d)
  out = torch.where(mask.unsqueeze(-1), out, torch.zeros_like(out))
  if m < max_points:
    pad = max_points - m
    out = torch.cat([out, out.new_zeros(out.shape[0], pad, 3)], dim=1)
    mask = torch.cat([mask, mask.new_zeros(mask.shape[0], pad)], dim=1)
  return out, mask


def fuse_point_cloud(
  lidar_w: torch.Tensor,
  lidar_valid: torch.Tensor,
  depth_w: torch.Tensor,
  depth_valid: torch.Tensor,
  base_pos_w: torch.Tensor,
  base_yaw: torch.Tensor,
  grid: BevGridCfg,
  lidar_max_points: int,
) -> PointCloud:
  """P_LC = crop(yaw(V(LiDAR) ∪ backprojected depth)) as a padded tensor.

  Args:
    lidar_w: [B, N_l, 3] voxel-downsampled LiDAR returns (``voxel_downsample``; the
      LiDAR sensor does it once per frame), world frame [m].
    lidar_valid: [B, N_l] bool.
    depth_w: [B, N_d, 3] back-projected depth pixels, world frame [m].
    depth_valid: [B, N_d] bool.
    base_pos_w: [B, 3] base position, world frame [m].
    base_yaw: [B] base yaw [rad].
    grid: BEV bounds for the crop.
    lidar_max_points: LiDAR budget M_l (nearest the base first); P = M_l + N_d.

  Returns:
    Points, mask and source tag, LiDAR first.
  """
  lidar_y = yaw_frame(lidar_w, base_pos_w, base_yaw)
  lidar_ok = lidar_valid & grid.in_bounds(lidar_y)
  lidar_pts, lidar_mask = nearest_first(lidar_y, lidar_ok, lidar_max_points)
  depth_y = yaw_frame(depth_w, base_pos_w, base_yaw)
  depth_ok = depth_valid & grid.in_bounds(depth_y)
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
