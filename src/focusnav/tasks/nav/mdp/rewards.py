"""GuideOracle rewards (paper eq. 2, eq. 3) and the obstacle-collision penalty."""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

from focusnav.tasks.nav.mdp.commands import goal_in_yaw_frame, heading_error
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
  e_yaw: torch.Tensor,
  yaw_rate: torch.Tensor,
  delta_yaw: float,
  goal_distance: torch.Tensor | None = None,
  success_radius: float = 0.0,
) -> torch.Tensor:
  """Eq. 3: r_ori = exp(-|e_yaw - omega_yaw| * delta_yaw).

  e_yaw = atan2(p_y, p_x) is undefined where p_xy vanishes (it flips by up to pi
  as the robot crosses the goal), so inside the success radius r_ori is its
  maximum, 1: the heading there is free, and standing at the goal must not be worth
  less than circling just outside it.

  Args:
    e_yaw: [B] heading error towards the goal [rad].
    yaw_rate: [B] base yaw rate [rad/s].
    delta_yaw: Weighting coefficient.
    goal_distance: [B] |p_xy| [m] (None: no mask).
    success_radius: epsilon of §III-A [m].
  """
  r = torch.exp(-(e_yaw - yaw_rate).abs() * delta_yaw)
  if goal_distance is None:
    return r
  return torch.where(goal_distance < success_radius, torch.ones_like(r), r)


def _goal_now(env: ManagerBasedRlEnv, command_name: str, entity_name: str):
  """(p_xy [B, 2], t [B]) at s_{t+1}, the state the step's action led to: the
  reward runs after the physics and before the command updates, so the command's
  own c_t still holds s_t."""
  term = env.command_manager.get_term(command_name)
  data = env.scene[entity_name].data
  p_xy = goal_in_yaw_frame(term.goal_w, data.root_link_pos_w, data.root_link_quat_w)
  return p_xy, term.time_elapsed + env.step_dt


def track_target_position(
  env: ManagerBasedRlEnv,
  command_name: str,
  window_fraction: float,
  min_window: float,
  entity_name: str = "robot",
) -> torch.Tensor:
  """Eq. 2 with T_r = max(window_fraction * T_max, min_window); p_xy and t at the
  same step (s_{t+1})."""
  term = env.command_manager.get_term(command_name)
  t_r = (window_fraction * term.t_max).clamp(min=min_window)
  p_xy, t = _goal_now(env, command_name, entity_name)
  return target_position_reward(p_xy, t, term.t_max, t_r)


def track_target_orientation(
  env: ManagerBasedRlEnv,
  command_name: str,
  delta_yaw: float,
  entity_name: str = "robot",
) -> torch.Tensor:
  """Eq. 3 with e_yaw and omega_yaw at the same step (s_{t+1}), masked inside the
  goal's success radius."""
  p_xy, _ = _goal_now(env, command_name, entity_name)
  yaw_rate = env.scene[entity_name].data.root_link_ang_vel_b[:, 2]
  radius = env.command_manager.get_term(command_name).cfg.success_radius
  return orientation_reward(
    heading_error(p_xy), yaw_rate, delta_yaw, p_xy.norm(dim=-1), radius
  )


def obstacle_collision(
  env: ManagerBasedRlEnv, sensor_names: tuple[str, ...]
) -> torch.Tensor:
  """[B] 1.0 while the robot touches any obstacle (pillar or moving obstacle)."""
  return obstacle_contact(env, sensor_names).float()
