"""RealSense D435i depth camera as a pinhole model (paper §IV-A.1, eq. 5).

Optical frame (OpenCV): x right, y down, z forward; pixel (u, v) has its centre at
(u + 0.5, v + 0.5). The camera link frame of the URDF mount is x forward, y left,
z up; ``OPTICAL_TO_LINK`` maps optical-frame vectors into it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

OPTICAL_TO_LINK = torch.tensor([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
"""[3, 3] R with v_link = R v_optical."""


@dataclass
class PinholeCfg:
  """D435i depth stream (defaults: ``docs/sensors.md``); also an mjlab ray pattern
  (``generate_rays``: one ray per pixel, camera link frame)."""

  width: int = 64
  height: int = 40
  fov_h_deg: float = 87.0
  fov_v_deg: float = 58.0
  min_range: float = 0.3
  """Closer returns are invalid [m] (depth)."""
  max_range: float = 6.0
  """Farther returns are invalid [m] (depth)."""

  def __post_init__(self) -> None:
    if self.width < 1 or self.height < 1:
      raise ValueError(f"resolution must be positive, got {self.width}x{self.height}")
    if not (0 < self.fov_h_deg < 180 and 0 < self.fov_v_deg < 180):
      raise ValueError("field of view must be in (0, 180) degrees")

  def generate_rays(self, mj_model, device: str) -> tuple[torch.Tensor, torch.Tensor]:
    """(local offsets [H*W, 3] (zeros), local directions [H*W, 3])."""
    del mj_model
    d = ray_directions(self)[0].to(device)
    return torch.zeros_like(d), d


def intrinsics(cfg: PinholeCfg) -> torch.Tensor:
  """[3, 3] K from the field of view: f = (size / 2) / tan(fov / 2), c = size / 2."""
  fx = cfg.width / 2 / math.tan(math.radians(cfg.fov_h_deg) / 2)
  fy = cfg.height / 2 / math.tan(math.radians(cfg.fov_v_deg) / 2)
  return torch.tensor(
    [[fx, 0.0, cfg.width / 2], [0.0, fy, cfg.height / 2], [0.0, 0.0, 1.0]]
  )


def pixel_grid(cfg: PinholeCfg) -> torch.Tensor:
  """[H, W, 3] homogeneous pixel centres (u + 0.5, v + 0.5, 1)."""
  v, u = torch.meshgrid(
    torch.arange(cfg.height) + 0.5, torch.arange(cfg.width) + 0.5, indexing="ij"
  )
  return torch.stack([u, v, torch.ones_like(u)], dim=-1)


def backproject(depth: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
  """p_c = d K⁻¹ [u, v, 1]ᵀ (eq. 5) for every pixel.

  Args:
    depth: [B, H, W] z-depth [m] (0 = invalid).
    k: [3, 3] or [B, 3, 3] intrinsics.

  Returns:
    [B, H, W, 3] points in the optical frame [m].
  """
  _, h, w = depth.shape
  v, u = torch.meshgrid(
    torch.arange(h, device=depth.device) + 0.5,
    torch.arange(w, device=depth.device) + 0.5,
    indexing="ij",
  )
  pix = torch.stack([u, v, torch.ones_like(u)], dim=-1).to(depth.dtype)  # [H, W, 3]
  rays = pix @ torch.linalg.inv(k).transpose(-1, -2).to(depth.dtype).unsqueeze(-3)
  return depth.unsqueeze(-1) * rays


def depth_to_world(
  depth: torch.Tensor, k: torch.Tensor, cam_pos: torch.Tensor, cam_rot: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
  """Back-project depth frames (eq. 5) into the world.

  Args:
    depth: [B, H, W] z-depth [m] (0 = invalid).
    k: [3, 3] intrinsics.
    cam_pos: [B, 3] camera position at capture, world frame [m].
    cam_rot: [B, 3, 3] camera *link* orientation at capture (x forward, y left, z up).

  Returns:
    [B, H*W, 3] points, world frame [m], and valid [B, H*W].
  """
  pts_opt = backproject(depth, k).flatten(1, 2)  # [B, HW, 3]
  rot = cam_rot @ OPTICAL_TO_LINK.to(device=depth.device, dtype=depth.dtype)
  pts = cam_pos.unsqueeze(1) + torch.einsum("bij,bnj->bni", rot, pts_opt)
  return pts, depth.flatten(1) > 0


def project(points: torch.Tensor, k: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
  """Optical-frame points [..., 3] -> pixel coordinates (u, v) [..., 2] and depth [...]."""
  z = points[..., 2]
  uv = (points @ k.transpose(-1, -2))[..., :2] / z.unsqueeze(-1)
  return uv, z


def ray_directions(cfg: PinholeCfg) -> tuple[torch.Tensor, torch.Tensor]:
  """Unit pixel rays in the camera *link* frame [H*W, 3] and, per ray, the z-depth
  per metre of range [H*W] (depth = range * scale)."""
  rays = pixel_grid(cfg).reshape(-1, 3) @ torch.linalg.inv(intrinsics(cfg)).T
  norm = rays.norm(dim=-1)
  unit = rays / norm.unsqueeze(-1)
  return unit @ OPTICAL_TO_LINK.T, 1.0 / norm
