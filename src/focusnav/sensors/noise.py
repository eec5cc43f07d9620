"""Sensor noise and domain randomisation for the student's LiDAR and depth camera.

Rays are cast along the *true* directions (jittered, through a perturbed mount) while
the reported measurement pairs each range with the *nominal* direction and mount, as a
real robot's driver and calibration would: the errors show up as a misaligned cloud.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch


@dataclass
class SensorNoiseCfg:
  """Noise of one sensor; ``enabled=False`` makes it exact."""

  enabled: bool = True
  range_std: float = 0.01
  """Gaussian range noise sigma [m]."""
  angle_std_deg: float = 0.1
  """Gaussian angular jitter of each ray, per axis [deg]."""
  dropout: float = 0.02
  """Probability that a return is lost."""
  latency_frames: int = 0
  """Frames between capture and delivery."""
  extrinsic_pos_std: float = 0.005
  """Per-env mount position error sigma [m], resampled on reset."""
  extrinsic_rot_std_deg: float = 0.5
  """Per-env mount rotation error sigma per axis [deg], resampled on reset."""

  def __post_init__(self) -> None:
    if not 0.0 <= self.dropout <= 1.0:
      raise ValueError(f"dropout must be in [0, 1], got {self.dropout}")
    if self.latency_frames < 0:
      raise ValueError(f"latency_frames must be >= 0, got {self.latency_frames}")
    if min(self.range_std, self.angle_std_deg) < 0:
      raise ValueError("noise sigmas must be >= 0")
    if min(self.extrinsic_pos_std, self.extrinsic_rot_std_deg) < 0:
      raise ValueError("noise sigmas must be >= 0")


def exact() -> SensorNoiseCfg:
  """No noise, no dropout, no latency, exact mount (tests, evaluation of geometry)."""
  return SensorNoiseCfg(
    enabled=False,
    range_std=0.0,
    angle_std_deg=0.0,
    dropout=0.0,
    latency_frames=0,
    extrinsic_pos_std=0.0,
    extrinsic_rot_std_deg=0.0,
  )


def small_rotation(rotvec: torch.Tensor) -> torch.Tensor:
  """[..., 3] rotation vectors -> [..., 3, 3] matrices (Rodrigues)."""
  theta = rotvec.norm(dim=-1, keepdim=True).unsqueeze(-1)  # [..., 1, 1]
  k = rotvec / rotvec.norm(dim=-1, keepdim=True).clamp(min=1e-12)
  kx, ky, kz = k.unbind(-1)
  zero = torch.zeros_like(kx)
  cross = torch.stack([zero, -kz, ky, kz, zero, -kx, -ky, kx, zero], dim=-1).reshape(
    *k.shape[:-1], 3, 3
  )
  eye = torch.eye(3, dtype=rotvec.dtype, device=rotvec.device).expand_as(cross)
  return eye + theta.sin() * cross + (1 - theta.cos()) * (cross @ cross)


def jitter_directions(
  dirs: torch.Tensor, std_deg: float, generator: torch.Generator | None = None
) -> torch.Tensor:
  """Tilt each unit direction [..., 3] by a random small angle, sigma per axis.

  ``normalize(d + sigma n)`` with n ~ N(0, I): the components of sigma n across d tilt
  it by sigma (to first order) about each perpendicular axis; the one along d is
  removed by the normalisation. Three ops per ray instead of a rotation matrix.
  """
  if std_deg == 0:
    return dirs
  noise = torch.randn(dirs.shape, generator=generator, device=dirs.device)
  out = dirs + math.radians(std_deg) * noise.to(dirs.dtype)
  return out / out.norm(dim=-1, keepdim=True)


def noisy_ranges(
  dist: torch.Tensor, cfg: SensorNoiseCfg, generator: torch.Generator | None = None
) -> torch.Tensor:
  """Add range noise and dropout to ranges [...] (-1 = no return stays -1)."""
  hit = dist >= 0
  out = dist
  if cfg.range_std > 0:
    noise = torch.randn(dist.shape, generator=generator, device=dist.device)
    out = (out + cfg.range_std * noise.to(dist.dtype)).clamp(min=0.0)
  if cfg.dropout > 0:
    u = torch.rand(dist.shape, generator=generator, device=dist.device)
    hit = hit & (u >= cfg.dropout)
  return torch.where(hit, out, torch.full_like(out, -1.0))
