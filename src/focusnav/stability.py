"""The stability metric S_m (paper eq. 13), shared by the env metrics and the gate labels.

Pure torch so that models and tests can use it without a simulator.
"""

from __future__ import annotations

import math

import torch

K1_DEFAULT = 1.0 / math.radians(15.0) ** 2
"""k1 such that S_m = 0.5 at 15 deg tilt and no wobble (``docs/design.md``)."""
K2_DEFAULT = 1.0
"""k2 such that S_m = 0.5 at 1 rad/s roll/pitch rate and no tilt (``docs/design.md``)."""


def roll_pitch_from_gravity(projected_gravity_b: torch.Tensor) -> torch.Tensor:
  """Base roll and pitch from gravity in the body frame.

  Args:
    projected_gravity_b: [B, 3] unit gravity direction in the base frame
      ((0, 0, -1) when upright).

  Returns:
    [B, 2] (roll, pitch) [rad]: roll = atan2(-g_y, -g_z), pitch = atan2(g_x, -g_z).
  """
  g = projected_gravity_b
  roll = torch.atan2(-g[:, 1], -g[:, 2])
  pitch = torch.atan2(g[:, 0], -g[:, 2])
  return torch.stack([roll, pitch], dim=-1)


def stability_metric(
  projected_gravity_b: torch.Tensor,
  ang_vel_b: torch.Tensor,
  k1: float = K1_DEFAULT,
  k2: float = K2_DEFAULT,
) -> torch.Tensor:
  """Eq. 13: S_m = 1 / (1 + k1 |phi_xy|^2 + k2 |omega_xy|^2), in (0, 1].

  Args:
    projected_gravity_b: [B, 3] gravity direction in the base frame.
    ang_vel_b: [B, 3] base angular velocity in the base frame [rad/s].
    k1: Weight of the squared roll/pitch angle [1/rad^2].
    k2: Weight of the squared roll/pitch rate [s^2/rad^2].

  Returns:
    [B] stability metric, 1 when upright and still.
  """
  phi = roll_pitch_from_gravity(projected_gravity_b)
  omega = ang_vel_b[:, :2]
  return 1.0 / (1.0 + k1 * phi.square().sum(-1) + k2 * omega.square().sum(-1))
