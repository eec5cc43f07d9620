"""Run an ``EpisodePlan`` in a navigation env: seeded resets, per-env quotas, one record
per finished episode.

mjlab resets finished envs inside ``env.step``; the harness wraps the env's
``_reset_idx`` so that each env is reset on its own, onto the terrain tile of its next
episode and with the torch generator seeded for that episode (``EpisodePlan``). The
random draws of a reset (start pose, goal, obstacle motions) are then those of the
episode index alone.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from focusnav.evaluation.episodes import EpisodePlan
from focusnav.evaluation.policies import EvalPolicy
from focusnav.tasks.nav.env_cfgs import GOAL


def num_tiles(env) -> int:
  """Terrain tiles of the env's world (1 without a terrain generator)."""
  terrain = env.unwrapped.scene.terrain
  origins = getattr(terrain, "terrain_origins", None)
  return 1 if origins is None else int(origins.shape[0] * origins.shape[1])


def tile_names_of(base) -> list[list[str]] | None:
  """[rows][cols] the sub-terrain of each tile of the env's world (None for a world
  of one kind, or without a generator: ``focusnav.terrains.layout.tile_names``),
  found once per env."""
  cached = base.__dict__.get("_focusnav_tile_names", False)
  if cached is not False:
    return cached
  from focusnav.terrains.layout import tile_names

  terrain = base.cfg.scene.terrain
  gen = getattr(terrain, "terrain_generator", None)
  names = None
  if terrain.terrain_type == "generator" and gen is not None and gen.seed is not None:
    names = tile_names(gen)
  base.__dict__["_focusnav_tile_names"] = names
  return names


def _place_on_tile(base, env_id: int, tile: int) -> tuple[int, int]:
  """Move env ``env_id``'s origin to flat tile index ``tile``; returns (row, col)."""
  terrain = base.scene.terrain
  origins = getattr(terrain, "terrain_origins", None)
  if origins is None:
    return 0, 0
  row, col = divmod(tile, origins.shape[1])
  terrain.terrain_levels[env_id] = row
  terrain.terrain_types[env_id] = col
  terrain.env_origins[env_id] = origins[row, col]
  return row, col


class _SeededResets:
  """The env's ``_reset_idx``, one env at a time, each onto its planned episode."""

  def __init__(self, base, plan: EpisodePlan, on_finished: Callable[[int, dict], None]):
    self.base = base
    self.plan = plan
    self.on_finished = on_finished
    self.term = base.command_manager.get_term(GOAL)
    self.term.cfg.record_episodes = True
    self.running: list[dict | None] = [None] * base.num_envs
    """Per env: the episode it runs (index, seed, tile) or None for a spare."""
    self._orig = base._reset_idx
    self.tile_names = tile_names_of(base)
    cuda = torch.device(base.device).type == "cuda"
    self._devices = [torch.device(base.device)] if cuda else []

  def __call__(self, env_ids: torch.Tensor | None = None) -> None:
    base = self.base
    if env_ids is None:
      env_ids = torch.arange(base.num_envs, device=base.device)
    for e in env_ids.tolist():
      episode, tile, seed = self.plan.next_episode(e)
      row, col = _place_on_tile(base, e, tile)
      self.term.episode_log.clear()
      with torch.random.fork_rng(devices=self._devices):
        torch.manual_seed(seed)
        self._orig(torch.tensor([e], device=base.device, dtype=torch.long))
      finished = self.running[e]
      for row_metrics in self.term.episode_log:
        if finished is not None:
          self.on_finished(e, {**finished, **row_metrics})
      self.term.episode_log.clear()
      if episode is None:
        self.running[e] = None
      else:
        self.running[e] = {
          "episode": episode,
          "env": e,
          "episode_seed": seed,
          "tile": [row, col],
          **(
            {"terrain": self.tile_names[row][col]}
            if self.tile_names is not None
            else {}
          ),
          "start_xy": [round(v, 4) for v in self.term.start_w[e, :2].tolist()],
          "goal_xy": [round(v, 4) for v in self.term.goal_w[e, :2].tolist()],
        }

  def install(self) -> None:
    self.base._reset_idx = self

  def uninstall(self) -> None:
    self.base.__dict__.pop("_reset_idx", None)


def run_episodes(
  env,
  policy: EvalPolicy,
  plan: EpisodePlan,
  on_episode: Callable[[dict], None],
  progress: Callable[[int], None] | None = None,
  on_step: Callable[[object, EvalPolicy, torch.Tensor], None] | None = None,
  recorder=None,
) -> int:
  """Roll ``policy`` out in ``env`` (an ``RslRlVecEnvWrapper``) until every pending
  episode of ``plan`` has finished; returns how many were recorded.

  Args:
    on_episode: Called with each counted episode's record as it finishes: the goal
      command's episode metrics plus ``episode``, ``env``, ``episode_seed``, ``tile``,
      ``start_xy`` and ``goal_xy`` (world frame [m]); ``terrain``, the tile's
      sub-terrain, in a world of several (``tile_names_of``).
    progress: Called with the number of counted episodes finished so far.
    on_step: Called after every env step with (env, policy, dones).
    recorder: A ``focusnav.evaluation.recorder.RolloutRecorder``: given the state and
      the policy's output before every step, and each counted episode as it ends.

  Raises:
    RuntimeError: The episodes did not finish in the step budget (an episode that
      never ends), or the simulator produced NaN observations.
  """
  base = env.unwrapped
  wanted = set(plan.pending)
  done: set[int] = set()

  def finished(env_id: int, record: dict) -> None:
    if record["episode"] in wanted and record["episode"] not in done:
      done.add(record["episode"])
      on_episode(record)
      if recorder is not None:
        recorder.finish(env_id, record)
      if progress is not None:
        progress(len(done))

  if not wanted:
    return 0
  resets = _SeededResets(base, plan, finished)
  resets.install()
  budget = (plan.quota + 1) * int(base.max_episode_length) + 10
  decodes = hasattr(policy, "traversability_rows")
  # All of it in inference mode: an env stepped there holds inference tensors, which a
  # later reset (the next policy in the same env) could not write outside it.
  try:
    with torch.inference_mode():
      obs, _ = env.reset()
      policy.bind(env)
      policy.reset(torch.ones(base.num_envs, dtype=torch.bool, device=base.device))
      for _ in range(budget):
        if decodes:  # Î_t only where the recorder reads it (no action reads it)
          policy.traversability_rows = (
            recorder.recording(resets.running) if recorder is not None else ()
          )
        actions = policy.act(obs)
        if not bool(torch.isfinite(actions).all()):
          raise RuntimeError("the policy returned NaN or infinite actions")
        if recorder is not None:
          recorder.step(env, policy, resets.running, obs)
        obs, _, dones, _ = env.step(actions)
        policy.reset(dones)
        if on_step is not None:
          on_step(env, policy, dones)
        if len(done) == len(wanted):
          return len(done)
    raise RuntimeError(
      f"{len(wanted) - len(done)} episodes did not finish within {budget} steps"
    )
  finally:
    resets.uninstall()
    if decodes:
      policy.traversability_rows = None  # every env again, for other callers
