"""PPO runner for the GuideOracle: mjlab's runner with atomic checkpoints and checks."""

from __future__ import annotations

from mjlab.rl import MjlabOnPolicyRunner

from focusnav.learning.checkpoint import (
  atomic_torch_save,
  check_state_dict_fits,
  load_checkpoint,
)


class OracleRunner(MjlabOnPolicyRunner):
  """Saves checkpoints atomically; refuses checkpoints that do not fit the task."""

  def save(self, path: str, infos=None) -> None:
    env_state = {"common_step_counter": self.env.unwrapped.common_step_counter}
    saved = self.alg.save()
    saved["iter"] = self.current_learning_iteration
    saved["infos"] = {**(infos or {}), "env_state": env_state}
    atomic_torch_save(saved, path)

  def load(self, path: str, load_cfg=None, strict: bool = True, map_location=None):
    data = load_checkpoint(path)
    check_state_dict_fits(
      self.alg.actor.state_dict(), data["actor_state_dict"], "actor"
    )
    if "critic_state_dict" in data:
      check_state_dict_fits(
        self.alg.critic.state_dict(), data["critic_state_dict"], "critic"
      )
    return super().load(path, load_cfg, strict, map_location)
