"""Terminations: time budget T_max spent (a time-out), goal reached (evaluation, a
time-out too), simulator blow-up."""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:
  from mjlab.envs import ManagerBasedRlEnv


def goal_time_out(env: ManagerBasedRlEnv, command_name: str) -> torch.Tensor:
  """[B] True where this step's state is the one at T_max (t >= T_max after it).

  Terminations run before the command counts the step's time down, so the step's
  state is at ``time_elapsed + step_dt``: an episode lasts ceil(T_max / dt) steps,
  its last state (rewarded, and observed by the metrics through the pre-reset hook)
  the one at T_max when T_max is a whole number of steps, as protocol v2's is.
  """
  term = env.command_manager.get_term(command_name)
  # Counted in whole steps (float32's running time_left drifts by microseconds over
  # an episode); a time_left spent from outside (scripted episodes) ends it too.
  steps = torch.ceil(term.t_max / env.step_dt - 1e-3)
  return (env.episode_length_buf >= steps) | (term.time_left - env.step_dt <= 1e-6)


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
