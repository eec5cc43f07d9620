"""Tiny scenes shared by the simulator tests."""

from __future__ import annotations

import gc
import os
from dataclasses import dataclass

# Offscreen rendering (the sim2sim video) on a headless machine: chosen when mujoco
# is first imported, so before that.
os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np
import pytest
from mjlab.terrains.terrain_generator import TerrainGeometry, TerrainOutput

import focusnav.tasks  # noqa: F401
from focusnav.geom_groups import PILLAR_GROUP
from focusnav.terrains.sub_terrains import PILLAR_BODY, PillarForestTerrainCfg


def _rss_mb() -> float:
  """Resident memory of this process [MB] (Linux; 0 elsewhere)."""
  try:
    with open(f"/proc/{os.getpid()}/statm") as f:
      return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
  except OSError:
    return 0.0


_RSS_AFTER_COLLECT = [0.0]


@pytest.fixture(autouse=True)
def _free_closed_worlds():
  """A closed env's simulation sits in reference cycles that Python's cyclic
  collector frees late: a test worker grew by 300-500 MB a test through
  ``test_tasks.py`` to 9.5 GB and was killed for memory. After a test that grew the
  process by 300 MB since the last collection, collect."""
  yield
  if _rss_mb() - _RSS_AFTER_COLLECT[0] > 300:
    gc.collect()
    _RSS_AFTER_COLLECT[0] = _rss_mb()


STEP_X = 1.0
"""The known step starts this far ahead of the spawn [m]."""
STEP_HEIGHT = 0.15
PILLAR_XY = (2.0, -1.0)
"""Known box pillar centre relative to the spawn [m]."""
PILLAR_HALF = 0.2
PILLAR_TOP = 2.0


@dataclass(kw_only=True)
class KnownSceneCfg(PillarForestTerrainCfg):
  """Flat ground, a 0.15 m step at x >= 1 m (unless ``step`` is False) and one box
  pillar at (2, -1) m."""

  step: bool = True

  def function(self, difficulty, spec, rng) -> TerrainOutput:
    del difficulty, rng
    body = spec.body("terrain")
    pillars = spec.worldbody.add_body(name=PILLAR_BODY)
    cx, cy = self.size[0] / 2, self.size[1] / 2
    geoms = [
      body.add_geom(
        type=mujoco.mjtGeom.mjGEOM_BOX, size=(cx, cy, 0.5), pos=(cx, cy, -0.5)
      ),
    ]
    if self.step:
      geoms.append(
        body.add_geom(
          type=mujoco.mjtGeom.mjGEOM_BOX,
          size=((cx - STEP_X) / 2, cy, 0.5),
          pos=(cx + STEP_X + (cx - STEP_X) / 2, cy, STEP_HEIGHT - 0.5),
        )
      )
    hz = (PILLAR_TOP + 0.5) / 2
    pillar = pillars.add_geom(
      type=mujoco.mjtGeom.mjGEOM_BOX,
      size=(PILLAR_HALF, PILLAR_HALF, hz),
      pos=(cx + PILLAR_XY[0], cy + PILLAR_XY[1], PILLAR_TOP - hz),
    )
    pillar.group = PILLAR_GROUP
    geoms.append(pillar)
    out = [TerrainGeometry(geom=g) for g in geoms]
    return TerrainOutput(origin=np.array([cx, cy, 0.0]), geometries=out)


def known_scene_cfg(
  num_envs: int = 2,
  num_obstacles: int = 1,
  student: bool = False,
  map_source: str = "cache",
  step: bool = True,
):
  """Oracle (or student, exact sensors) env config on the known scene, robots at the
  spawn facing +x; ``map_source="rays"`` adds the per-step map ray sensor."""
  from focusnav.tasks.nav.env_cfgs import oracle_env_cfg, student_env_cfg

  if student:
    cfg = student_env_cfg("flat", num_obstacles=num_obstacles, play=True, num_rows=1)
  else:
    cfg = oracle_env_cfg(
      "flat", num_obstacles=num_obstacles, play=True, num_rows=1, map_source=map_source
    )
  gen = cfg.scene.terrain.terrain_generator
  gen.sub_terrains = {"known": KnownSceneCfg(step=step)}
  gen.num_cols = 1
  gen.curriculum = False
  cfg.scene.num_envs = num_envs
  cfg.events["reset_base"].params["pose_range"] = {}
  for name in ("foot_friction", "encoder_bias", "base_com"):
    cfg.events.pop(name, None)
  return cfg


@pytest.fixture(scope="module")
def known_env():
  from mjlab.envs import ManagerBasedRlEnv

  cfg = known_scene_cfg()  # focusnav.tasks, imported above, switches the backend
  cfg.sim.backend = "mujoco-c"  # the same MuJoCo physics, 5-8x faster on a CPU
  env = ManagerBasedRlEnv(cfg, device="cpu")
  env.reset()
  yield env
  env.close()


def assert_nan_resets_only_that_env(env, warmup_steps: int = 2) -> dict:
  """Inject a NaN into env 1's state: env 1 terminates and restarts, env 0 goes on.

  Returns a copy of that step's log (termination counts) for further checks.
  """
  import math

  import torch

  action = torch.zeros(env.num_envs, env.action_manager.total_action_dim)
  env.reset()
  for _ in range(warmup_steps):
    env.step(action)
  before = env.episode_length_buf.clone()
  env.sim.data.qvel[1, 0] = math.nan
  _, _, terminated, _, extras = env.step(action)
  log = dict(extras.get("log", {}))  # the env reuses extras on the next step
  assert terminated.tolist() == [False, True]
  assert env.episode_length_buf.tolist() == [int(before[0]) + 1, 0]
  assert (
    torch.isfinite(env.sim.data.qpos).all() and torch.isfinite(env.sim.data.qvel).all()
  )
  env.step(action)
  assert (
    torch.isfinite(env.sim.data.qpos).all() and torch.isfinite(env.sim.data.qvel).all()
  )
  return log


@pytest.fixture(scope="session")
def focusnav_onnx(tmp_path_factory):
  """A randomly initialised FocusNav student (seed 0), saved and exported once per
  session: (policy, checkpoint path, ONNX path)."""
  import torch

  from focusnav.deploy.onnx_export import export_onnx
  from focusnav.models import StudentModelCfg, StudentPolicy
  from focusnav.models.checkpoint import save_student

  folder = tmp_path_factory.mktemp("focusnav_student")
  torch.manual_seed(0)
  policy = StudentPolicy(StudentModelCfg(method="focusnav"))
  save_student(policy, folder / "s.pt")
  export_onnx(policy, folder / "s.onnx", num_points=512)
  return policy, folder / "s.pt", folder / "s.onnx"
