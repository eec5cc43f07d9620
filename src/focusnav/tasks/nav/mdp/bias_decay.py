"""The exploration bias's decay (Rudin et al. 2022): the dense velocity-towards-goal
term is removed once the task reward reaches half its maximum.

Rudin et al. remove their bias term when the task reward first reaches 50 % of its
maximum. Here the running mean of the finished episodes' eq. 2 return is watched;
once it crosses ``threshold`` x its maximum the bias weight falls linearly to 0
over ``decay_steps`` env steps (not at once: the critic has time to follow), and
never comes back. The state (scale, running mean, progress) is saved in the
training checkpoint (``focusnav.learning.runner.OracleRunner``), so a resumed run
continues the schedule where it stopped.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:
  from mjlab.envs import ManagerBasedRlEnv
  from mjlab.managers.curriculum_manager import CurriculumTermCfg


def running_mean(mean: float, batch_mean: float, count: int, horizon: float) -> float:
  """Exponential moving average over episodes: ``count`` episodes of mean
  ``batch_mean`` each weigh 1/``horizon``, so the result does not depend on how
  the episodes were batched. (1 - 1/horizon)^count of the old mean is kept."""
  keep = (1.0 - 1.0 / horizon) ** count
  return keep * mean + (1.0 - keep) * batch_mean


def bias_scale(progress_steps: float, decay_steps: int) -> float:
  """Linear decay: 1 before the decay starts (progress 0), 0 after ``decay_steps``."""
  if decay_steps <= 0:
    return 0.0 if progress_steps > 0 else 1.0
  return max(0.0, 1.0 - progress_steps / decay_steps)


class VelocityBiasDecay:
  """mjlab curriculum term: scales the weight of reward ``bias_name`` by
  ``bias_scale`` once the running mean of reward ``task_name``'s episode return
  reaches ``threshold`` x ``task_max`` x that reward's weight.

  Params (``CurriculumTermCfg.params``): ``bias_name``, ``task_name``,
  ``task_max`` (the largest return of one episode of the task term's raw rate;
  eq. 2 integrates to at most 1), ``threshold`` (0.5, Rudin et al.),
  ``decay_steps`` (env steps of the linear decay), ``horizon`` (episodes of the
  running mean).
  """

  def __init__(self, cfg: CurriculumTermCfg, env: ManagerBasedRlEnv):
    self._env = env
    p = cfg.params
    rewards = env.reward_manager
    self.bias_name = p.get("bias_name", "velocity_direction")
    self.task_name = p.get("task_name", "task")
    self.base_weight = float(rewards.get_term_cfg(self.bias_name).weight)
    task_weight = float(rewards.get_term_cfg(self.task_name).weight)
    self.target = float(p.get("threshold", 0.5)) * float(p.get("task_max", 1.0))
    self.target *= task_weight
    self.decay_steps = int(p.get("decay_steps", 2400))
    self.horizon = float(p.get("horizon", 200.0))
    self.mean_task = 0.0
    self.episodes = 0
    self.progress = 0.0
    self._last_counter = int(env.common_step_counter)

  @property
  def scale(self) -> float:
    return bias_scale(self.progress, self.decay_steps)

  @property
  def decaying(self) -> bool:
    return self.progress > 0 or (self.episodes > 0 and self.mean_task >= self.target)

  def __call__(
    self, env: ManagerBasedRlEnv, env_ids: torch.Tensor | slice, **_
  ) -> dict[str, torch.Tensor]:
    counter = self._advance()
    if counter > 0:  # not the first reset of every env at construction
      sums = env.reward_manager._episode_sums[self.task_name][env_ids]
      if sums.numel() > 0:
        self.mean_task = running_mean(
          self.mean_task, float(sums.mean()), int(sums.numel()), self.horizon
        )
        self.episodes += int(sums.numel())
        if self.progress == 0 and self.mean_task >= self.target:
          self.progress = 1e-9  # started: decays from the next step on
    self._apply()
    return {
      "scale": torch.tensor(self.scale),
      "mean_task_return": torch.tensor(self.mean_task),
    }

  def _advance(self) -> int:
    """Count the env steps since the last call into the decay (once started);
    returns the env's step counter."""
    counter = int(self._env.common_step_counter)
    elapsed, self._last_counter = max(0, counter - self._last_counter), counter
    if self.decaying:
      self.progress += elapsed
    return counter

  def _apply(self) -> None:
    weight = self.base_weight * self.scale
    # mjlab skips a term of weight 0.0 (no wasted compute once decayed).
    self._env.reward_manager.get_term_cfg(self.bias_name).weight = weight

  def reset(self, env_ids=None) -> None:
    """Nothing per env: the schedule is global."""

  def state_dict(self) -> dict:
    """The schedule up to the env's current step (a checkpoint between resets)."""
    self._advance()
    self._apply()
    return {
      "mean_task": self.mean_task,
      "episodes": self.episodes,
      "progress": self.progress,
    }

  def load_state_dict(self, state: dict) -> None:
    self.mean_task = float(state["mean_task"])
    self.episodes = int(state["episodes"])
    self.progress = float(state["progress"])
    if not math.isfinite(self.mean_task) or self.progress < 0:
      raise ValueError(f"corrupt bias-decay state in the checkpoint: {state}")
    self._last_counter = int(self._env.common_step_counter)
    self._apply()
