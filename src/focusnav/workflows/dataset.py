"""``focusnav dataset``: generate the perception dataset (frames of a student world).

Each split is its own world: the scenario's terrain built from that split's terrain
seed, so the test tiles never appear in training.

Two drivers make the frames. ``kinematic`` (the default) places each robot at a
random pose and stance and casts a fresh frame on every sensor. ``pilot`` rolls the
pilot out (the privileged planner on the locomotion prior, ``focusnav.locomotion``)
and records every env's frame every ``frame_every`` control steps: a real gait, its
tilt and head motion, obstacles moving while the robot moves, and each sensor's last
frame at its own rate. Envs that ended on a step are left out of that step's frames.

Each shard is generated from a seed of its own (dataset seed, split, shard index)
that restarts every random source the frames draw on (placement, episode resets,
sensor noise), so a resumed generation writes exactly the shards an uninterrupted
one would.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from focusnav.perception.capture import PlacementCfg
from focusnav.perception.dataset import (
  FORMAT,
  SPLITS,
  DatasetError,
  frame_layout,
  pack_frames,
  read_manifest,
  write_manifest,
  write_shard,
)
from focusnav.tasks.nav.env_cfgs import LABEL_SUPERSAMPLE
from focusnav.workflows.common import choose_backend, default_device


@dataclass
class DatasetConfig:
  """Perception frames: the student's sensors with the labels I_t, q_k and S_m."""

  out: str = "runs/dataset"
  """Dataset folder (created; an unfinished one resumes)."""
  scenario: str = "unstructured-dynamic"
  """World the frames come from (``focusnav.terrains.presets.SCENARIOS``)."""
  train_frames: int = 4096
  val_frames: int = 512
  test_frames: int = 512
  num_envs: int = 16
  """Frames captured per batch (one per env)."""
  shard_frames: int = 512
  """Frames per shard file (a multiple of ``num_envs`` is fastest)."""
  num_rows: int = 5
  """Terrain rows per split world (difficulty levels)."""
  seed: int = 0
  device: str | None = None
  backend: str | None = None
  """Physics backend; default mujoco-c on a CPU (only kinematics run)."""
  placement: PlacementCfg = field(default_factory=PlacementCfg)
  """``kinematic``: the placement's ranges."""
  driver: str = "kinematic"
  """``kinematic`` (random placements) or ``pilot`` (frames along pilot roll-outs)."""
  frame_every: int = 5
  """``pilot``: record every this many control steps (5: 0.1 s, one LiDAR frame)."""
  frame_phase: int = 0
  """``pilot``: record at the control steps k (1 after a shard's reset) with
  k mod ``frame_every`` equal to this. The reset casts every sensor, then the LiDAR
  (10 Hz at 50 Hz control) casts at k = 4, 9, 14, ... and the camera (30 Hz) at
  k = 1, 3, 4, 6, 8, 9, ...; so with ``frame_every`` 5 the recorded LiDAR frame is
  (phase + 1) mod 5 control steps old (0.02 s each): 0.02 s at phase 0, 0 at 4,
  0.08 s at 3 (the camera's 0 or 0.02 s). Other phases give the ages a policy sees
  between frames (``focusnav.sensors.student_sensors``)."""
  label_supersample: int = LABEL_SUPERSAMPLE
  """The labels' rule (``student_env_cfg``'s ``label_supersample``): a cell is
  non-traversable when any of k x k points spread over it lands on an obstacle (1:
  its centre, the rule of the datasets recorded before 2026-12-24; ``focusnav
  label-agreement`` measures both)."""

  def frames(self, split: str) -> int:
    return {
      "train": self.train_frames,
      "val": self.val_frames,
      "test": self.test_frames,
    }[split]

  def terrain_seed(self, split: str) -> int:
    """Terrain seed of a split: different for each split of a dataset seed."""
    return 1000 * self.seed + SPLITS.index(split)

  def identity(self) -> dict:
    """What a resumed generation must share with the one it continues (plain data)."""
    from focusnav.io import plain_data

    identity = {
      "scenario": self.scenario,
      "shard_frames": self.shard_frames,
      "num_rows": self.num_rows,
      "seed": self.seed,
      "placement": vars(self.placement),
      "frames": {s: self.frames(s) for s in SPLITS},
    }
    if self.driver != "kinematic":  # kinematic datasets keep their older identity
      identity.update(driver=self.driver, frame_every=self.frame_every)
    if self.label_supersample != 1:  # centre-rule datasets keep theirs too
      identity.update(label_supersample=self.label_supersample)
    if self.frame_phase:
      identity.update(frame_phase=self.frame_phase)
    return plain_data(identity)


def _shard_seed(seed: int, split: str, index: int) -> int:
  return (seed * 7919 + SPLITS.index(split) * 104729 + index * 15485863) % 2**31


def _student_env(cfg: DatasetConfig, split: str, device: str):
  import torch
  from mjlab.envs import ManagerBasedRlEnv

  import focusnav.tasks  # noqa: F401  (the physics backend switch)
  from focusnav.tasks.nav.env_cfgs import scenario_env_cfg

  if cfg.label_supersample < 1:
    raise ValueError(f"--label-supersample must be >= 1, got {cfg.label_supersample}")
  env_cfg = scenario_env_cfg(
    cfg.scenario,
    num_envs=cfg.num_envs,
    num_rows=cfg.num_rows,
    student=True,
    label_supersample=cfg.label_supersample,
  )
  env_cfg.scene.terrain.terrain_generator.seed = cfg.terrain_seed(split)
  env_cfg.sim.backend = choose_backend(cfg.backend, device)
  env_cfg.seed = cfg.terrain_seed(split)
  torch.manual_seed(cfg.terrain_seed(split))
  return ManagerBasedRlEnv(env_cfg, device=device)


def _pilot_frames(env, pilot, count: int, every: int, bar_update, phase: int = 0):
  """``count`` frames recorded along pilot roll-outs (module docstring), at the
  control steps k = phase, phase + every, ... (k >= 1)."""
  import torch

  from focusnav.perception.capture import read_frames

  parts, got, steps = [], 0, 0
  while got < count:
    actions = pilot.act(None)
    _, _, terminated, truncated, _ = env.step(actions)
    done = (terminated | truncated).bool()
    pilot.reset(done)
    steps += 1
    if (steps - phase) % every or bool(done.all()):
      continue
    frames = read_frames(env)
    keep = (~done).nonzero().squeeze(-1)
    frames = {k: torch.index_select(v, 0, keep) for k, v in frames.items()}
    parts.append(frames)
    got += len(keep)
    bar_update(min(len(keep), count - (got - len(keep))))
  return parts


def _layout(env, frames: dict) -> dict:
  """The frames' layout plus the moving obstacles' names."""
  from focusnav.tasks.nav.env_cfgs import GOAL

  names = env.command_manager.get_term(GOAL).cfg.obstacle_names
  return {**frame_layout(frames), "obstacles": list(names)}


def make_dataset(cfg: DatasetConfig) -> Path:
  """Generate (or finish) the dataset in ``cfg.out``; returns the folder."""
  import numpy as np
  import torch

  from focusnav.io import plain_data
  from focusnav.perception.capture import capture
  from focusnav.progress import CountBar
  from focusnav.tasks.nav.env_cfgs import DEPTH_SENSOR, LIDAR_SENSOR
  from focusnav.terrains.presets import SCENARIOS

  if cfg.scenario not in SCENARIOS:
    raise ValueError(
      f"unknown scenario {cfg.scenario!r}; valid: {', '.join(SCENARIOS)}"
    )
  if cfg.shard_frames <= 0 or cfg.num_envs <= 0:
    raise ValueError("shard_frames and num_envs must be positive")
  if cfg.driver not in ("kinematic", "pilot"):
    raise ValueError(f"unknown driver {cfg.driver!r}; valid: kinematic, pilot")
  if cfg.frame_every <= 0:
    raise ValueError("frame_every must be positive")
  if not 0 <= cfg.frame_phase < cfg.frame_every:
    raise ValueError(
      f"--frame-phase must be in [0, --frame-every), got {cfg.frame_phase} with "
      f"--frame-every {cfg.frame_every}"
    )
  root = Path(cfg.out)
  manifest = read_manifest(root) if (root / "manifest.json").exists() else None
  if manifest is not None and manifest["config"] != cfg.identity():
    raise DatasetError(
      f"{root}: holds a dataset of another config ({manifest['config']}); "
      "use a new --out or the same settings to resume"
    )
  device = cfg.device or default_device()
  total = sum(cfg.frames(s) for s in SPLITS)
  done = (
    0
    if manifest is None
    else sum(e["frames"] for s in manifest["splits"].values() for e in s["shards"])
  )
  start = time.perf_counter()
  made = 0
  with CountBar(total, "frames", "[focusnav] dataset") as bar:
    bar.update_to(done)
    for split in SPLITS:
      want = cfg.frames(split)
      shards = -(-want // cfg.shard_frames)
      have = [] if manifest is None else manifest["splits"][split]["shards"]
      if len(have) >= shards:
        continue
      env = _student_env(cfg, split, device)
      try:
        env.reset()
        pilot = None
        if cfg.driver == "pilot":
          from focusnav.locomotion.env_pilot import PilotPolicy

          pilot = PilotPolicy()
          pilot.bind(env)
        if manifest is None:
          manifest = {
            "format": FORMAT,
            "config": cfg.identity(),
            "grid": plain_data(env.cfg.grid),
            "splits": {
              s: {"terrain_seed": cfg.terrain_seed(s), "shards": []} for s in SPLITS
            },
          }
        for index in range(len(have), shards):
          count = min(cfg.shard_frames, want - index * cfg.shard_frames)
          seed = _shard_seed(cfg.seed, split, index)
          torch.manual_seed(seed)
          gen = torch.Generator(device=env.device).manual_seed(seed)
          for k, name in enumerate((LIDAR_SENSOR, DEPTH_SENSOR)):
            env.scene[name].reseed(seed + k)
          env.reset()  # fresh obstacle trajectories for this shard
          if pilot is not None:

            def update(n):
              nonlocal made
              made += n
              bar.update_to(done + made)

            pilot.reset(torch.ones(env.num_envs, dtype=torch.bool, device=env.device))
            frame_parts = _pilot_frames(
              env, pilot, count, cfg.frame_every, update, cfg.frame_phase
            )
            parts = [pack_frames(f) for f in frame_parts]
            if "layout" not in manifest:
              manifest["layout"] = _layout(env, frame_parts[0])
          else:
            parts = []
            got = 0
            while got < count:
              frames = capture(env, cfg.placement, gen)
              if "layout" not in manifest:
                manifest["layout"] = _layout(env, frames)
              parts.append(pack_frames(frames))
              got += cfg.num_envs
              made += min(cfg.num_envs, count - (got - cfg.num_envs))
              bar.update_to(done + made)
          arrays = {k: np.concatenate([p[k] for p in parts])[:count] for k in parts[0]}
          entry = write_shard(root / split / f"shard_{index:05d}.npz", arrays)
          manifest["splits"][split]["shards"].append(entry)
          write_manifest(root, manifest)
      finally:
        env.close()
  if made:
    rate = made / (time.perf_counter() - start)
    print(f"[focusnav] dataset: {made} frames at {rate:.1f} frames/s -> {root}")
  return root
