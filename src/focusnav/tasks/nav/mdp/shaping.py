"""Task shaping of the GuideOracle reward, after Gallant's G1 navigation config.

The paper's task terms (eq. 2, eq. 3) pay only near the goal and at the end of the
budget. Gallant, whose reward FocusNav says it follows, adds dense shaping; the
terms here are its ``velocity_direction``, ``reaching_target`` and
``stall_penalty`` rewards and its ``no_moving`` termination, written over batched
tensors. ``velocity_direction`` is also Rudin et al.'s (2022) exploration bias; its
weight decays with ``focusnav.tasks.nav.mdp.bias_decay``. Every rate is per second
(mjlab's reward manager multiplies by weight x dt). Sources and weights:
``docs/reward.md``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:
  from mjlab.envs import ManagerBasedRlEnv

SPEED_FLOOR = 0.2
"""[m/s] Below this speed ``velocity_direction`` scales with the speed instead of
being the cosine alone, so a robot swaying on the spot is paid ~0, not +-1."""

STALL_BAND = (0.4, 0.8)
"""[m/s] Gallant's walking-speed band: speeds outside it are a stall."""


def velocity_direction_reward(
  v_xy: torch.Tensor,
  to_goal_xy: torch.Tensor,
  success_radius: float,
  speed_floor: float = SPEED_FLOOR,
) -> torch.Tensor:
  """Velocity towards the goal: (v . d) / (max(|v|, v_floor) |d|).

  The cosine between the planar velocity and the direction to the goal (Rudin et
  al. 2022's bias term), scaled down linearly below ``speed_floor``. Inside the
  success radius the direction is undefined and the term is its maximum, 1, so
  standing at the goal is never worth less than walking towards it.

  Args:
    v_xy: [B, 2] planar base velocity, world frame [m/s].
    to_goal_xy: [B, 2] goal minus base position, world frame [m].
    success_radius: epsilon of §III-A [m].
    speed_floor: [m/s].

  Returns:
    [B] in [-1, 1].
  """
  dist = to_goal_xy.norm(dim=-1)
  along = (v_xy * to_goal_xy).sum(-1) / dist.clamp(min=1e-6)
  r = along / v_xy.norm(dim=-1).clamp(min=speed_floor)
  return torch.where(dist < success_radius, torch.ones_like(r), r)


def reaching_target_reward(
  distance: torch.Tensor,
  t: torch.Tensor,
  t_max: torch.Tensor,
  radius: float = 0.2,
  window: float = 2.0,
) -> torch.Tensor:
  """1 while the goal is within ``radius`` during the last ``window`` seconds of the
  budget (Gallant's ``reaching_target``: 0.2 m, 2 s), else 0.

  Args:
    distance: [B] |p_xy| [m].
    t: [B] time since the episode started [s].
    t_max: [B] time budget [s].
  """
  return ((distance < radius) & (t > t_max - window)).float()


def stall_penalty(
  speed: torch.Tensor,
  distance: torch.Tensor,
  success_radius: float,
  band: tuple[float, float] = STALL_BAND,
) -> torch.Tensor:
  """1 while the goal is not reached (|p_xy| >= epsilon) and the planar speed is
  outside ``band`` (Gallant's ``stall_penalty``: 0.4-0.8 m/s), else 0. Weighted
  negative.

  Args:
    speed: [B] planar base speed [m/s].
    distance: [B] |p_xy| [m].
  """
  outside = (speed < band[0]) | (speed > band[1])
  return (outside & (distance >= success_radius)).float()


def no_moving(
  displacement: torch.Tensor,
  t: torch.Tensor,
  reached: torch.Tensor,
  min_displacement: float = 1.0,
  after: float | torch.Tensor = 4.0,
) -> torch.Tensor:
  """[B] True where, ``after`` seconds into the episode, the robot is still within
  ``min_displacement`` of where it started and has not reached its goal (Gallant's
  ``no_moving`` termination: 1 m after 4 s).

  Args:
    displacement: [B] planar distance from the start [m].
    t: [B] time since the episode started [s].
    reached: [B] bool, goal reached earlier in the episode.
    after: [s], a float or per env [B].
  """
  return (t >= after) & (displacement < min_displacement) & ~reached


# -- mjlab terms ---------------------------------------------------------------


def _planar(env: ManagerBasedRlEnv, command_name: str, entity_name: str):
  """(v_xy [B, 2], goal - base [B, 2], t [B]) at s_{t+1}, world frame."""
  term = env.command_manager.get_term(command_name)
  data = env.scene[entity_name].data
  to_goal = term.goal_w[:, :2] - data.root_link_pos_w[:, :2]
  return data.root_link_lin_vel_w[:, :2], to_goal, term.time_elapsed + env.step_dt


def velocity_direction(
  env: ManagerBasedRlEnv, command_name: str, entity_name: str = "robot"
) -> torch.Tensor:
  """``velocity_direction_reward`` on the env (Gallant weight 2.0)."""
  v_xy, to_goal, _ = _planar(env, command_name, entity_name)
  radius = env.command_manager.get_term(command_name).cfg.success_radius
  return velocity_direction_reward(v_xy, to_goal, radius)


def reaching_target(
  env: ManagerBasedRlEnv,
  command_name: str,
  radius: float = 0.2,
  window: float = 2.0,
  entity_name: str = "robot",
) -> torch.Tensor:
  """``reaching_target_reward`` on the env (Gallant weight 1.0)."""
  _, to_goal, t = _planar(env, command_name, entity_name)
  t_max = env.command_manager.get_term(command_name).t_max
  return reaching_target_reward(to_goal.norm(dim=-1), t, t_max, radius, window)


def stall(
  env: ManagerBasedRlEnv, command_name: str, entity_name: str = "robot"
) -> torch.Tensor:
  """``stall_penalty`` on the env (Gallant weight -1.0)."""
  v_xy, to_goal, _ = _planar(env, command_name, entity_name)
  radius = env.command_manager.get_term(command_name).cfg.success_radius
  return stall_penalty(v_xy.norm(dim=-1), to_goal.norm(dim=-1), radius)


def no_moving_termination(
  env: ManagerBasedRlEnv,
  command_name: str,
  min_displacement: float = 1.0,
  after: float = 4.0,
  entity_name: str = "robot",
) -> torch.Tensor:
  """``no_moving`` on the env's state after the step (a failure, not a time-out).

  The check comes ``after`` seconds plus the turn the budget grants
  (``GoalCommand.turn_time``, |initial bearing| / omega_turn): the G1's prior turns
  on the spot before it walks to a goal behind it, and Gallant's 4 s alone cut
  half of the pilot's training episodes (``docs/reward.md``)."""
  term = env.command_manager.get_term(command_name)
  xy = env.scene[entity_name].data.root_link_pos_w[:, :2]
  displacement = (xy - term.start_w[:, :2]).norm(dim=-1)
  t = term.time_elapsed + env.step_dt
  return no_moving(
    displacement, t, term.reached, min_displacement, after + term.turn_time
  )


def failed(env: ManagerBasedRlEnv, exclude: tuple[str, ...] = ()) -> torch.Tensor:
  """[B] 1.0 where the step ended the episode by a failure (a termination that is
  not a time-out) other than the terminations named in ``exclude``: the fall
  penalty, which an episode ended for not moving does not pay. Names the env does
  not have are ignored."""
  manager = env.termination_manager
  out = manager.terminated.clone()
  for name in exclude:
    if name in manager.active_terms:  # absent where the task pops it (evaluation)
      out &= ~manager.get_term(name)
  return out.float()
