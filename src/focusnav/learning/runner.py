"""PPO runner for the GuideOracle: mjlab's runner with atomic checkpoints and checks."""

from __future__ import annotations

import io
from pathlib import Path

from mjlab.rl import MjlabOnPolicyRunner

from focusnav.io import atomic_path, check_state_dict_fits
from focusnav.learning.checkpoint import (
  ACTOR_HISTORY,
  actor_history_of,
  actor_history_of_env,
  check_history_fits,
  load_checkpoint,
)


class OracleRunner(MjlabOnPolicyRunner):
  """mjlab's runner whose checkpoints are written atomically, record the actor's
  observation history, and that refuses a checkpoint that does not fit the task,
  naming the tensor."""

  def save(self, path: str, infos=None) -> None:
    """mjlab's ``save`` into a temporary file renamed over ``path``; the model upload
    (``upload_model``) then sends the renamed file. ``infos`` gains the actor group's
    history (``ACTOR_HISTORY``), which every later reader of the checkpoint needs to
    build the observation the actor was trained on."""
    infos = {**(infos or {}), ACTOR_HISTORY: actor_history_of_env(self.env)}
    upload = self.cfg.get("upload_model", False)
    self.cfg["upload_model"] = False
    try:
      with atomic_path(path) as tmp:
        super().save(str(tmp), infos)
    finally:
      self.cfg["upload_model"] = upload
    if upload:
      self.logger.save_model(path, self.current_learning_iteration)

  def load(self, path: str, load_cfg=None, strict: bool = True, map_location=None):
    """mjlab's ``load`` from the file's bytes, read once. If it fails, the checkpoint
    is examined for the reason (missing file, foreign file, another observation
    history of the actor, a tensor of another shape) and that is raised instead."""
    path = Path(path)
    if not path.is_file():
      raise FileNotFoundError(f"checkpoint not found: {path}")
    raw = path.read_bytes()
    try:
      return super().load(io.BytesIO(raw), load_cfg, strict, map_location)
    except Exception:
      self._explain_mismatch(path, raw)
      raise

  def _explain_mismatch(self, path: Path, raw: bytes) -> None:
    """Raise ``CheckpointMismatchError`` if ``raw`` (the bytes of ``path``) is not a
    checkpoint of this runner's shapes; return if it is."""
    data = load_checkpoint(path, raw)
    check_history_fits(actor_history_of(data), self.env, path)
    check_state_dict_fits(
      self.alg.actor.state_dict(), data["actor_state_dict"], "actor"
    )
    if "critic_state_dict" in data:
      check_state_dict_fits(
        self.alg.critic.state_dict(), data["critic_state_dict"], "critic"
      )
