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

CURRICULUM_STATE = "curriculum_state"
"""``infos`` key: {term name: state_dict()} of the env's stateful curriculum terms
(the exploration bias's decay), restored on load so a resumed run continues them."""


TERRAIN_STATE = "terrain_state"
"""``infos`` key: each env's terrain row (curriculum level, ``levels`` [N]) and column
(``types`` [N]), restored on load so a resumed run continues at the levels its envs
had reached instead of drawing the initial ones again."""


def terrain_state(env) -> dict | None:
  """The terrain curriculum's per-env state (``TERRAIN_STATE``; None without a
  terrain grid)."""
  terrain = env.unwrapped.scene.terrain
  if getattr(terrain, "terrain_origins", None) is None:
    return None
  return {
    "levels": terrain.terrain_levels.detach().cpu().clone(),
    "types": terrain.terrain_types.detach().cpu().clone(),
  }


def restore_terrain_state(env, state: dict, generator=None) -> None:
  """Put every env back on the terrain row and column ``state`` holds
  (``terrain_state``), clamped to this grid, and reset it there; with another
  number of envs each env takes the state of a saved env drawn at random
  (``generator``), which keeps the saved distribution over levels."""
  import torch

  terrain = env.unwrapped.scene.terrain
  if getattr(terrain, "terrain_origins", None) is None:
    return
  levels, types = state["levels"], state["types"]
  n = terrain.terrain_levels.shape[0]
  if levels.shape[0] != n:
    pick = torch.randint(levels.shape[0], (n,), generator=generator)
    levels, types = levels[pick], types[pick]
  rows, cols = terrain.terrain_origins.shape[:2]
  device = terrain.terrain_levels.device
  terrain.terrain_levels[:] = levels.to(device).clamp(0, rows - 1)
  terrain.terrain_types[:] = types.to(device).clamp(0, cols - 1)
  terrain.env_origins[:] = terrain.terrain_origins[
    terrain.terrain_levels, terrain.terrain_types
  ]
  # The running episodes began on the initial tiles: start every env again on its
  # restored one. The curriculum is held for this reset, which would otherwise score
  # each env by its distance from a tile it never walked on.
  base = env.unwrapped
  manager = base.curriculum_manager
  compute = manager.compute
  manager.compute = lambda env_ids=None: None
  try:
    base.reset()
  finally:
    manager.compute = compute


def curriculum_terms(env) -> dict:
  """{name: term} of the env's curriculum terms that keep a ``state_dict``."""
  manager = getattr(env.unwrapped, "curriculum_manager", None)
  if manager is None or not hasattr(manager, "_term_cfgs"):
    return {}
  return {
    name: cfg.func
    for name, cfg in zip(manager.active_terms, manager._term_cfgs, strict=True)
    if hasattr(cfg.func, "state_dict") and hasattr(cfg.func, "load_state_dict")
  }


class OracleRunner(MjlabOnPolicyRunner):
  """mjlab's runner whose checkpoints are written atomically, record the actor's
  observation history, the curricula's state and the envs' terrain levels, and
  that refuses a checkpoint that does not fit the task, naming the tensor."""

  resume_terrain: bool = False
  """Whether ``load`` puts the envs back on the terrain levels the checkpoint holds
  (a resumed training run, ``focusnav train --resume``); a checkpoint loaded to be
  evaluated or played leaves the env's tiles to its caller."""

  def save(self, path: str, infos=None) -> None:
    """mjlab's ``save`` into a temporary file renamed over ``path``; the model upload
    (``upload_model``) then sends the renamed file. ``infos`` gains the actor group's
    history (``ACTOR_HISTORY``), which every later reader of the checkpoint needs to
    build the observation the actor was trained on."""
    infos = {**(infos or {}), ACTOR_HISTORY: actor_history_of_env(self.env)}
    from focusnav.learning.prior_head_ppo import HEAD_INFO, head_info

    head = head_info(self.alg.get_policy())
    if head is not None:
      infos[HEAD_INFO] = head
    infos[CURRICULUM_STATE] = {
      name: term.state_dict() for name, term in curriculum_terms(self.env).items()
    }
    terrain = terrain_state(self.env)
    if terrain is not None:
      infos[TERRAIN_STATE] = terrain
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
      infos = super().load(io.BytesIO(raw), load_cfg, strict, map_location)
    except Exception:
      self._explain_mismatch(path, raw)
      raise
    saved = (infos or {}).get(CURRICULUM_STATE, {})
    for name, term in curriculum_terms(self.env).items():
      if name in saved:  # older checkpoints: the schedule starts afresh
        term.load_state_dict(saved[name])
    if self.resume_terrain and (infos or {}).get(TERRAIN_STATE) is not None:
      restore_terrain_state(self.env, infos[TERRAIN_STATE])  # older: initial levels
    return infos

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
