"""Sensor mounts and frame schedules, shared by the simulated sensors and the deploy
runtime. Pure torch.
"""

from __future__ import annotations

import math

import torch


def urdf_rpy_matrix(rpy: tuple[float, float, float]) -> torch.Tensor:
  """[3, 3] rotation of a URDF ``rpy`` (fixed axes X, Y, Z): Rz(yaw) Ry(pitch) Rx(roll)."""
  r, p, y = rpy
  cr, sr, cp, sp, cy, sy = (
    math.cos(r),
    math.sin(r),
    math.cos(p),
    math.sin(p),
    math.cos(y),
    math.sin(y),
  )
  rx = torch.tensor([[1, 0, 0], [0, cr, -sr], [0, sr, cr]], dtype=torch.float32)
  ry = torch.tensor([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]], dtype=torch.float32)
  rz = torch.tensor([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]], dtype=torch.float32)
  return rz @ ry @ rx


def frame_due(k: int, rate_hz: float, policy_dt: float) -> bool:
  """Whether policy step ``k`` (1 for the first step after start) starts a new frame
  of a sensor running at ``rate_hz`` on the policy clock ``policy_dt``: the first
  step does, then every step where floor(k * rate * dt) moves on."""
  per = rate_hz * policy_dt
  return k == 1 or math.floor(k * per + 1e-9) > math.floor((k - 1) * per + 1e-9)
