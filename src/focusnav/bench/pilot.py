"""The pilot's cost next to the oracle env step, and the prior's top speed (JSON).

In one process, per env count, on the MuJoCo C backend: alternating windows of the
oracle env stepped with zero actions and of the env stepped by the pilot (plan +
prior + the step). The pilot's cost is (pilot window time - env window time) / env
window time, per pair of windows (the spread shows the machine's drift); its parts,
the planner and the prior's inference, are timed on their own too. Then the prior
with a constant command of (1, 0, 0) on mjlab's G1 flat plane: the top speed the
time budgets must be compared with.
"""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass

from focusnav.bench.common import finish


@dataclass
class PilotBenchConfig:
  """The pilot's share of the oracle env step; the prior's top speed."""

  task: str = "FocusNav-Oracle-Rough-Unitree-G1"
  num_envs: tuple[int, ...] = (16, 256)
  windows: int = 3
  """Timing windows per side (alternating)."""
  steps: int = 20
  """Env steps per window."""
  terrain_rows: int = 4
  speed_envs: int = 8
  """Envs of the top-speed measurement (0: skip it)."""
  speed_seconds: float = 6.0
  """Measured after 2 s of acceleration [s]."""
  json: str | None = None


def _timed(fn, steps: int) -> float:
  t = time.perf_counter()
  for _ in range(steps):
    fn()
  return (time.perf_counter() - t) / steps


def _one(cfg: PilotBenchConfig, n: int) -> dict:
  import torch
  from mjlab.envs import ManagerBasedRlEnv
  from mjlab.rl import RslRlVecEnvWrapper
  from mjlab.tasks.registry import load_env_cfg

  import focusnav.tasks  # noqa: F401
  from focusnav.locomotion.env_pilot import PilotPolicy

  env_cfg = load_env_cfg(cfg.task, play=True)
  env_cfg.scene.num_envs = n
  env_cfg.sim.backend = "mujoco-c"
  env_cfg.scene.terrain.terrain_generator.num_rows = cfg.terrain_rows
  env_cfg.scene.terrain.max_init_terrain_level = cfg.terrain_rows - 1
  env = RslRlVecEnvWrapper(ManagerBasedRlEnv(env_cfg, device="cpu"))
  try:
    obs = env.get_observations()
    pilot = PilotPolicy()
    pilot.bind(env)
    zero = torch.zeros(n, env.num_actions)
    state = {"obs": obs}

    def env_only():
      env.step(zero)

    def piloted():
      obs, _, dones, _ = env.step(pilot.act(state["obs"]))
      pilot.reset(dones)
      state["obs"] = obs

    for _ in range(5):
      piloted()
    bare, full = [], []
    for _ in range(cfg.windows):
      bare.append(_timed(env_only, cfg.steps))
      full.append(_timed(piloted, cfg.steps))
    plan = _timed(pilot.plan, cfg.steps)
    d = pilot.driver
    cmd = torch.zeros(n, 3)
    prior = _timed(lambda: d.actions(cmd), cfg.steps)
    shares = [round((f - b) / b, 3) for f, b in zip(full, bare, strict=True)]
    return {
      "num_envs": n,
      "env_step_ms": round(1e3 * statistics.median(bare), 2),
      "piloted_step_ms": round(1e3 * statistics.median(full), 2),
      "pilot_share_of_env_step": statistics.median(shares),
      "pilot_share_per_window": shares,
      "planner_ms": round(1e3 * plan, 2),
      "prior_ms": round(1e3 * prior, 2),
    }
  finally:
    env.close()


def prior_top_speed(num_envs: int, seconds: float) -> dict:
  """Mean and min planar speed [m/s] of the prior at (1, 0, 0) on mjlab's G1 flat
  plane (randomised feet), after 2 s of acceleration, over the envs that did not
  fall, and the falls."""
  import torch
  from mjlab.envs import ManagerBasedRlEnv
  from mjlab.tasks.velocity.config.g1.env_cfgs import unitree_g1_flat_env_cfg

  from focusnav.locomotion.env_pilot import PriorDriver

  cfg = unitree_g1_flat_env_cfg(play=True)
  cfg.scene.num_envs = num_envs
  env = ManagerBasedRlEnv(cfg, device="cpu")
  try:
    env.reset()
    driver = PriorDriver(env)
    robot = env.scene["robot"]
    cmd = torch.tensor([[1.0, 0.0, 0.0]]).repeat(num_envs, 1)
    falls = 0
    fell = torch.zeros(num_envs, dtype=torch.bool)
    warm = int(round(2.0 / env.step_dt))
    steps = int(round(seconds / env.step_dt))
    for k in range(warm + steps):
      if k == warm:
        start = robot.data.root_link_pos_w[:, :2].clone()
      _, _, terminated, timed_out, _ = env.step(driver.actions(cmd))
      falls += int(terminated.sum())
      fell |= terminated.cpu()
      driver.reset(terminated | timed_out)
    speed = (robot.data.root_link_pos_w[:, :2] - start).norm(dim=-1).cpu() / seconds
    up = speed[~fell] if bool((~fell).any()) else speed
    return {
      "command": [1.0, 0.0, 0.0],
      "mean_m_per_s": round(float(up.mean()), 3),
      "min_m_per_s": round(float(up.min()), 3),
      "over": "the envs that did not fall",
      "falls": falls,
      "envs_that_fell": int(fell.sum()),
      "envs": num_envs,
      "seconds": seconds,
    }
  finally:
    env.close()


def bench_pilot(cfg: PilotBenchConfig, progress=print) -> dict:
  import torch

  threads = torch.get_num_threads()
  rows = []
  for n in cfg.num_envs:
    progress(f"[bench pilot] {n} envs")
    rows.append(_one(cfg, n))
  result = {
    "task": cfg.task,
    "backend": "mujoco-c",
    "torch_threads": threads,
    "rows": rows,
    "target_share": 0.25,
  }
  if cfg.speed_envs > 0:
    progress("[bench pilot] the prior's top speed")
    result["prior_top_speed"] = prior_top_speed(cfg.speed_envs, cfg.speed_seconds)
  return finish(result, cfg.json)
