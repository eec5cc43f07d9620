"""Planner benchmark: planned envs/s of ``plan_waypoints`` at several batch sizes on
the default grid, and what the waypoint labels cost the student env's step.

The batches are maps with random obstacles (0.5 m blobs, about one per five square
metres of map, each grown by the robot's clearance in the planner)
and goals 1.5-6 m away in any direction. The fraction is measured on the student
task itself: the planner on the env's own maps and goals, timed in windows that
alternate with windows of whole env steps (which include it)."""

from __future__ import annotations

import statistics
from dataclasses import dataclass

from focusnav.bench.common import TimedEnv, finish, median_seconds


@dataclass
class PlannerBenchConfig:
  """Planned envs/s per batch size and the labels' share of the student step."""

  batches: tuple[int, ...] = (16, 256, 4096)
  """Batch sizes B of the planner alone."""
  repeats: int = 5
  """Timed calls per batch size (median reported)."""
  num_envs: int = 16
  """Envs of the student task for the fraction."""
  backend: str = "mujoco-c"
  """Physics backend of the student task (the CPU path)."""
  steps: int = 10
  """Env steps per timing window."""
  rounds: int = 5
  seed: int = 0
  json: str | None = None
  """Write the result to this file."""


def random_maps(batch: int, grid, seed: int):
  """[B, H, W] traversable maps with blob obstacles, [B, 2] goals (yaw frame)."""
  import torch
  import torch.nn.functional as F

  gen = torch.Generator().manual_seed(seed)
  h, w = grid.map_shape
  seeds = (torch.rand(batch, 1, h, w, generator=gen) < 0.002).float()
  blobs = F.max_pool2d(seeds, 5, stride=1, padding=2)[:, 0] > 0
  dist = 1.5 + 4.5 * torch.rand(batch, generator=gen)
  angle = (2 * torch.rand(batch, generator=gen) - 1) * torch.pi
  goals = torch.stack([dist * angle.cos(), dist * angle.sin()], dim=-1)
  return ~blobs, goals


def bench_planner(cfg: PlannerBenchConfig, progress=print) -> dict:
  from focusnav.grid import BevGridCfg
  from focusnav.planning import plan_waypoints
  from focusnav.tasks.nav import STUDENT_ROUGH
  from focusnav.tasks.nav.env_cfgs import GOAL

  grid = BevGridCfg()
  result: dict = {"grid": list(grid.map_shape), "device": "cpu"}
  for b in cfg.batches:
    progress(f"[bench planner] B = {b} ...")
    trav, goals = random_maps(b, grid, cfg.seed)
    s = median_seconds(lambda: plan_waypoints(trav, goals, grid), cfg.repeats)  # noqa: B023
    result[f"planned_envs_per_s_{b}"] = round(b / s, 1)
    result[f"ms_per_call_{b}"] = round(1e3 * s, 2)

  progress(f"[bench planner] student task, {cfg.num_envs} envs ...")
  student = TimedEnv(STUDENT_ROUGH, cfg.num_envs, "cpu", backend=cfg.backend)
  env = student.env
  plan_s = []
  for _ in range(cfg.rounds):
    student.window(cfg.steps)
    maps = env.observation_manager.compute()["maps"]
    goal = env.command_manager.get_command(GOAL)[:, :2]
    traversable = maps[:, 1] > 0.5
    plan_s.append(
      median_seconds(lambda: plan_waypoints(traversable, goal, env.cfg.grid), cfg.steps)  # noqa: B023
    )
  step_s = cfg.num_envs / student.median
  labels_s = statistics.median(plan_s)
  result.update(
    {
      "student_env_steps_per_s": round(student.median, 1),
      "student_step_ms": round(1e3 * step_s, 2),
      "waypoint_labels_ms": round(1e3 * labels_s, 2),
      "labels_fraction_of_student_step": round(labels_s / step_s, 3),
      "num_envs": cfg.num_envs,
      "backend": cfg.backend,
    }
  )
  student.close()
  return finish(result, cfg.json)
