"""The gait command: mjlab's gait rewards, gated on the goal command.

mjlab's G1 gait terms (``pose``, ``air_time``, ``foot_clearance``,
``foot_swing_height``, ``foot_slip``, ``soft_landing``) read a twist command and are
active while ``|v_xy| + |w_z|`` exceeds their threshold. The navigation task has no
twist: this term gives them one derived from c_t, so that they act as in Gallant's
reward (kept by the paper) while the robot must move, and switch to their standing
form once the goal is within the success radius.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import torch
from mjlab.managers.command_manager import CommandTerm, CommandTermCfg

if TYPE_CHECKING:
  from mjlab.envs import ManagerBasedRlEnv

_NEVER = (1.0e9, 1.0e9)


def gait_twist(
  command: torch.Tensor, success_radius: float, max_speed: float
) -> torch.Tensor:
  """[B, 3] pseudo twist (v_x, v_y, w_z) of the gait rewards from c_t [B, 4].

  v_x is the speed that would reach the goal in the time left, |p_xy| / t_remaining,
  clipped to [``min_speed``, ``max_speed``] with ``min_speed`` = 0.1 m/s (so a
  generous budget still counts as walking), and 0 once |p_xy| < ``success_radius``
  (standing); v_y = w_z = 0. The gait rewards only read |v_xy| + |w_z| against their
  thresholds and ``pose``'s speed regimes (standing below 0.05, running from 1.5).
  """
  dist = command[:, :2].norm(dim=-1)
  speed = (dist / command[:, 3].clamp(min=1e-3)).clamp(0.1, max_speed)
  speed = torch.where(dist > success_radius, speed, torch.zeros_like(speed))
  out = torch.zeros(command.shape[0], 3, device=command.device, dtype=command.dtype)
  out[:, 0] = speed
  return out


@dataclass(kw_only=True)
class GaitCommandCfg(CommandTermCfg):
  """A twist for the gait rewards, read from the goal command (``gait_twist``)."""

  resampling_time_range: tuple[float, float] = _NEVER
  goal_command_name: str = "goal"
  success_radius: float = 0.3
  """Below this goal distance the robot should stand [m] (the goal's epsilon)."""
  max_speed: float = 1.0
  """Top of the pseudo speed [m/s]: below ``pose``'s running regime."""

  def build(self, env: ManagerBasedRlEnv) -> GaitCommand:
    return GaitCommand(self, env)


class GaitCommand(CommandTerm):
  cfg: GaitCommandCfg

  @property
  def command(self) -> torch.Tensor:
    """[B, 3] (v_x, v_y, w_z) of ``gait_twist`` on the goal command as it is now."""
    goal = self._env.command_manager.get_term(self.cfg.goal_command_name)
    return gait_twist(goal.command, self.cfg.success_radius, self.cfg.max_speed)

  def _update_metrics(self) -> None:
    pass

  def _resample_command(self, env_ids: torch.Tensor) -> None:
    pass

  def _update_command(self, env_ids: torch.Tensor | None) -> None:
    pass
