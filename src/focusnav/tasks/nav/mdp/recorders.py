"""Recorder terms: mjlab's hooks around a reset."""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from mjlab.managers.recorder_manager import RecorderTerm, RecorderTermCfg

if TYPE_CHECKING:
  from mjlab.envs import ManagerBasedRlEnv


class GoalTerminalState(RecorderTerm):
  """Hands the terminal state of finishing envs to the goal command's metrics
  (``GoalCommand.observe_terminal``) before mjlab resets them.

  ``params``: ``command_name``, the goal command's name.
  """

  def __init__(self, cfg: RecorderTermCfg, env: ManagerBasedRlEnv):
    super().__init__(cfg, env)
    self.term = env.command_manager.get_term(cfg.params["command_name"])

  def record_pre_reset(self, env_ids: torch.Tensor) -> None:
    self.term.observe_terminal(env_ids)
