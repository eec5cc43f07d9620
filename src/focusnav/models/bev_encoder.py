"""VoxelNet-like BEV encoder (paper §IV-A.3, eq. 6) and the traversability decoder (eq. 7).

Point clouds arrive padded to a fixed size P with a validity mask, in the robot's
yaw-aligned frame with z relative to the base. Grid axes: D = z bins, H = x bins
(forward), W = y bins (left), as the privileged maps (cell (i, j): i along x, j along y).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from focusnav.grid import BevGridCfg
from focusnav.models.config import StudentModelCfg

CONV3D_GEOMETRY = (3, 2, 1)
"""(kernel, stride, padding) of ``BEVEncoder.conv3d`` on every axis."""

VFE_INPUTS = 7
"""Per-point VFE features: xyz, offset to the voxel centroid, source tag."""


def voxel_indices(
  points: torch.Tensor, mask: torch.Tensor, grid: BevGridCfg
) -> torch.Tensor:
  """Voxelisation V of eq. 6: flat voxel index of every point.

  Args:
    points: [B, P, 3] yaw frame, z relative to the base [m].
    mask: [B, P] bool, True for real points.
    grid: The voxel grid.

  Returns:
    [B, P] int64 index ``(z * H + x) * W + y`` in [0, D*H*W), or D*H*W (a dump slot
    dropped later) for padded points and points outside the grid.
  """
  d, h, w = grid.shape
  lo = points.new_tensor([grid.x_range[0], grid.y_range[0], grid.z_range[0]])
  res = points.new_tensor([grid.xy_resolution, grid.xy_resolution, grid.z_resolution])
  cell = torch.floor((points - lo) / res)  # NaN compares False below
  upper = points.new_tensor([h, w, d])
  inside = mask & ((cell >= 0) & (cell < upper)).all(dim=-1)
  cell = cell.clamp(min=0).long()
  flat = (cell[..., 2] * h + cell[..., 0]) * w + cell[..., 1]
  return torch.where(inside, flat, torch.full_like(flat, d * h * w))


class VoxelFeatureEncoding(nn.Module):
  """Per-point MLP on (xyz, offset to voxel centroid, source tag), max over each voxel.

  The MLP ends in a ReLU, so a zero-initialised grid scatter-maxed with the point
  features leaves empty voxels at exactly 0; padded points go to the dump slot.
  """

  def __init__(self, grid: BevGridCfg, channels: int) -> None:
    super().__init__()
    self.grid = grid
    self.channels = channels
    self.mlp = nn.Sequential(
      nn.Linear(VFE_INPUTS, channels),
      nn.ReLU(),
      nn.Linear(channels, channels),
      nn.ReLU(),
    )

  def point_features(
    self, points: torch.Tensor, index: torch.Tensor, source: torch.Tensor
  ) -> torch.Tensor:
    """[B, P, 7] VFE inputs (xyz, xyz - voxel centroid, source tag).

    Padded points are zeroed (so no NaN reaches the gradients) and sit in the dump
    slot, which the grid drops.
    """
    d, h, w = self.grid.shape
    valid = (index < d * h * w).unsqueeze(-1)
    pts = torch.where(valid, points, torch.zeros_like(points))
    # One scatter-add of (xyz, 1) gives each voxel's point sum and count.
    idx = index.unsqueeze(-1).expand(-1, -1, 4)
    acc = pts.new_zeros(pts.shape[0], d * h * w + 1, 4).scatter_add(
      1, idx, torch.cat([pts, torch.ones_like(pts[..., :1])], dim=-1)
    )
    mine = torch.gather(acc, 1, idx)  # [B, P, 4]: sum and count of my voxel
    centroid = mine[..., :3] / mine[..., 3:].clamp(min=1.0)
    tag = source.to(pts.dtype).unsqueeze(-1)
    return torch.cat([pts, pts - centroid, tag], dim=-1)

  def forward(
    self, points: torch.Tensor, mask: torch.Tensor, source: torch.Tensor
  ) -> torch.Tensor:
    """Dense voxel features.

    Args:
      points: [B, P, 3] yaw frame, z relative to the base [m].
      mask: [B, P] bool.
      source: [B, P] 0 = LiDAR, 1 = depth camera.

    Returns:
      [B, C, D, H, W] features, 0 in empty voxels.
    """
    d, h, w = self.grid.shape
    index = voxel_indices(points, mask, self.grid)
    feats = self.mlp(self.point_features(points, index, source)).transpose(1, 2)
    b, c, _ = feats.shape
    grid = feats.new_zeros(b, c, d * h * w + 1).scatter_reduce(
      2, index.unsqueeze(1).expand(-1, c, -1), feats, reduce="amax"
    )
    return grid[:, :, :-1].reshape(b, c, d, h, w)


class BEVEncoder(nn.Module):
  """F_bev = G ∘ P_z ∘ C_3D ∘ V(P_LC) (eq. 6).

  C_3D is one stride-2 3D convolution (downsampling early keeps the step cheap on a
  CPU), P_z a max over the z axis, and G a two-scale 2D network (stride 1 and stride 2,
  the coarse branch upsampled and fused with the fine one by a 1x1 convolution).
  """

  def __init__(self, cfg: StudentModelCfg) -> None:
    super().__init__()
    c3, cb = cfg.conv3d_channels, cfg.bev_channels
    self.vfe = VoxelFeatureEncoding(cfg.grid, cfg.vfe_channels)
    kernel, stride, padding = CONV3D_GEOMETRY
    self.conv3d = nn.Conv3d(cfg.vfe_channels, c3, kernel, stride, padding)
    self.fine = nn.Conv2d(c3, cb, 3, padding=1)
    self.coarse = nn.Sequential(
      nn.Conv2d(c3, 2 * cb, 3, stride=2, padding=1),
      nn.ReLU(),
      nn.Conv2d(2 * cb, 2 * cb, 3, padding=1),
      nn.ReLU(),
      nn.ConvTranspose2d(2 * cb, cb, 2, stride=2),
    )
    self.fuse = nn.Conv2d(2 * cb, cb, 1)

  def forward(
    self, points: torch.Tensor, mask: torch.Tensor, source: torch.Tensor
  ) -> torch.Tensor:
    """[B, P, 3], [B, P], [B, P] -> F_bev [B, C, H/2, W/2] (x rows, y columns)."""
    return self.features(points, mask, source)[0]

  def features(
    self, points: torch.Tensor, mask: torch.Tensor, source: torch.Tensor
  ) -> tuple[torch.Tensor, torch.Tensor]:
    """(F_bev [B, C, H/2, W/2], the VFE grid's max over z [B, C_vfe, H, W]: the
    full-resolution features a skip decoder reads)."""
    voxels = self.vfe(points, mask, source)
    vox = F.relu(self.conv3d(voxels))
    bev = vox.amax(dim=2)  # P_z
    fine, coarse = F.relu(self.fine(bev)), F.relu(self.coarse(bev))
    return F.relu(self.fuse(torch.cat([fine, coarse], dim=1))), voxels.amax(dim=2)


class TraversabilityDecoder(nn.Module):
  """Upsamples F_bev to traversability logits on the privileged map's grid.

  With ``cfg.traversability_skip`` the upsampled F_bev is joined by the voxel
  features at full resolution (``BEVEncoder.features``) before two 3x3
  convolutions; otherwise one transposed convolution and one 3x3 convolution.
  """

  def __init__(self, cfg: StudentModelCfg) -> None:
    super().__init__()
    cb = cfg.bev_channels
    self.skip = cfg.traversability_skip
    if self.skip:
      self.up = nn.ConvTranspose2d(cb, cb // 2, 2, stride=2)
      self.head = nn.Sequential(
        nn.Conv2d(cb // 2 + cfg.vfe_channels, cb // 2, 3, padding=1),
        nn.ReLU(),
        nn.Conv2d(cb // 2, 1, 3, padding=1),
      )
    else:
      self.net = nn.Sequential(
        nn.ConvTranspose2d(cb, cb // 2, 2, stride=2),
        nn.ReLU(),
        nn.Conv2d(cb // 2, 1, 3, padding=1),
      )

  def forward(
    self, bev: torch.Tensor, fine: torch.Tensor | None = None
  ) -> torch.Tensor:
    """F_bev [B, C, H/2, W/2] (and, with the skip, the full-resolution features
    [B, C_vfe, H, W]) -> logits of Î_t [B, H, W] (sigmoid = P(traversable))."""
    if not self.skip:
      return self.net(bev).squeeze(1)
    if fine is None:
      raise ValueError("this traversability decoder reads the full-resolution features")
    up = F.relu(self.up(bev))
    return self.head(torch.cat([up, fine], dim=1)).squeeze(1)


def traversability_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
  """L_t of eq. 7: mean binary cross-entropy of Î_t = sigmoid(logits) against I_t.

  Computed from logits for numerical stability.

  Args:
    logits: [B, H, W].
    target: [B, H, W] I_t in {0, 1} (1 = traversable).
  """
  return F.binary_cross_entropy_with_logits(logits, target.to(logits.dtype))
