"""GuideOracle rewards (paper eq. 2, eq. 3) and the obstacle-collision penalty."""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

from focusnav.tasks.nav.mdp.contacts import obstacle_contact

if TYPE_CHECKING:
  from mjlab.envs import ManagerBasedRlEnv


def target_position_reward(
  p_xy: torch.Tensor, t: torch.Tensor, t_max: torch.Tensor, t_r: torch.Tensor
) -> torch.Tensor:
  """Eq. 2: r_task = 1 / (1 + |p_xy|^2) * 1(t > T_max - T_r) / T_r.

  Args:
    p_xy: [B, 2] goal relative to the robot [m].
    t: [B] time since the episode started [s].
    t_max: [B] time budget [s].
    t_r: [B] duration of the reward window at the end of the budget [s].

  Returns:
    [B] reward rate [1/s]; integrated over the window it is at most 1.
  """
  active = (t > t_max - t_r).float()
  return active / (1.0 + p_xy.square().sum(-1)) / t_r


def orientation_reward(
  e_yaw: torch.Tensor, yaw_rate: torch.Tensor, delta_yaw: float
) -> torch.Tensor:
  """Eq. 3: r_ori = exp(-|e_yaw - omega_yaw| * delta_yaw).

  Args:
    e_yaw: [B] heading error towards the goal [rad].
    yaw_rate: [B] base yaw rate [rad/s].
    delta_yaw: Weighting coefficient.
  """
  return torch.exp(-(e_yaw - yaw_rate).abs() * delta_yaw)


def track_target_position(
  env: ManagerBasedRlEnv, command_name: str, window_fraction: float, min_window: float
) -> torch.Tensor:
  """Eq. 2 with T_r = max(window_fraction * T_max, min_window)."""
  term = env.command_manager.get_term(command_name)
  t_r = (window_fraction * term.t_max).clamp(min=min_window)
  return target_position_reward(term.command[:, :2], term.time_elapsed, term.t_max, t_r)


def track_target_orientation(
  env: ManagerBasedRlEnv,
  command_name: str,
  delta_yaw: float,
  entity_name: str = "robot",
) -> torch.Tensor:
  """Eq. 3 on the live command and the base yaw rate."""
  e_yaw = env.command_manager.get_command(command_name)[:, 2]
  yaw_rate = env.scene[entity_name].data.root_link_ang_vel_b[:, 2]
  return orientation_reward(e_yaw, yaw_rate, delta_yaw)


def obstacle_collision(
  env: ManagerBasedRlEnv, sensor_names: tuple[str, ...]
) -> torch.Tensor:
  """[B] 1.0 while the robot touches any obstacle (pillar or moving obstacle)."""
  return obstacle_contact(env, sensor_names).float()
