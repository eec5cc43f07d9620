"""Terminations: time budget T_max spent (a time-out, not a failure)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:
  from mjlab.envs import ManagerBasedRlEnv


def goal_time_out(env: ManagerBasedRlEnv, command_name: str) -> torch.Tensor:
  """[B] True once t >= T_max of the episode's goal."""
  return env.command_manager.get_term(command_name).time_left <= 1e-6
