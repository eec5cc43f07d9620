"""Terminations: time budget T_max spent (a time-out), goal reached (evaluation, a
time-out too), simulator blow-up."""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:
  from mjlab.envs import ManagerBasedRlEnv


def goal_time_out(env: ManagerBasedRlEnv, command_name: str) -> torch.Tensor:
  """[B] True once t >= T_max of the episode's goal."""
  return env.command_manager.get_term(command_name).time_left <= 1e-6


def goal_reached(env: ManagerBasedRlEnv, command_name: str) -> torch.Tensor:
  """[B] True once the episode's goal was reached (``GoalCommand.reached``, set at
  the previous step): evaluation ends its episodes at arrival."""
  return env.command_manager.get_term(command_name).reached.clone()


def state_blow_up(
  env: ManagerBasedRlEnv, max_abs_qvel: float = 1.0e3, entity_name: str = "robot"
) -> torch.Tensor:
  """[B] True where the simulator blew up without a NaN: any |qvel| > ``max_abs_qvel``."""
  qvel = env.scene[entity_name].data.data.qvel
  return (qvel.abs() > max_abs_qvel).any(dim=-1)
