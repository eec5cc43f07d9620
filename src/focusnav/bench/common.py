"""What every benchmark shares: an env timed in windows, medians, the JSON result."""

from __future__ import annotations

import statistics
import time
from pathlib import Path

from focusnav.io import write_json


class TimedEnv:
  """An mjlab env of ``task`` stepped with zero actions in timing windows.

  Args:
    task: Registered task id.
    num_envs: Parallel envs.
    device: Torch/Warp device.
    warmup: Untimed steps after the reset.
    backend: Physics backend (``warp``/``mujoco-c``); None keeps the task's.
    num_threads: Worker threads of the mujoco-c backend (0 = all cores).
    terrain_rows: Rows (difficulty levels) of the terrain grid; None keeps the task's.
    edit: Applied to the task's env config (after the sizes) before the env is
      built; returns the config to build.
  """

  def __init__(
    self,
    task: str,
    num_envs: int,
    device: str,
    warmup: int = 5,
    backend: str | None = None,
    num_threads: int = 0,
    terrain_rows: int | None = None,
    edit=None,
  ) -> None:
    import torch
    from mjlab.envs import ManagerBasedRlEnv
    from mjlab.tasks.registry import load_env_cfg

    import focusnav.tasks  # noqa: F401  (the physics backend switch)

    env_cfg = load_env_cfg(task)
    env_cfg.scene.num_envs = num_envs
    if backend is not None:
      env_cfg.sim.backend = backend
    env_cfg.sim.num_threads = num_threads
    if terrain_rows is not None:
      env_cfg.scene.terrain.terrain_generator.num_rows = terrain_rows
      env_cfg.scene.terrain.max_init_terrain_level = terrain_rows - 1
    if edit is not None:
      env_cfg = edit(env_cfg)
    self.env = ManagerBasedRlEnv(env_cfg, device=device)
    self.env.reset()
    self.action = torch.zeros(
      num_envs, self.env.action_manager.total_action_dim, device=device
    )
    self.device = device
    self.rates: list[float] = []
    """Env-steps/s of each timing window so far."""
    for _ in range(warmup):
      self.env.step(self.action)

  def window(self, steps: int) -> float:
    """Time ``steps`` env steps; record and return the env-steps/s."""
    import torch

    t = time.perf_counter()
    for _ in range(steps):
      self.env.step(self.action)
    if self.device.startswith("cuda"):
      torch.cuda.synchronize()
    rate = steps * self.env.num_envs / (time.perf_counter() - t)
    self.rates.append(rate)
    return rate

  @property
  def median(self) -> float:
    return statistics.median(self.rates)

  def close(self) -> None:
    self.env.close()


def median_seconds(fn, repeats: int, warmup: int = 1) -> float:
  """Median wall time of ``fn()`` over ``repeats`` calls, after ``warmup`` calls [s]."""
  for _ in range(warmup):
    fn()
  times = []
  for _ in range(repeats):
    t = time.perf_counter()
    fn()
    times.append(time.perf_counter() - t)
  return statistics.median(times)


def rate(fn, count: int, repeats: int) -> float:
  """``count * repeats / seconds`` of calling ``fn`` ``repeats`` times."""
  t = time.perf_counter()
  for _ in range(repeats):
    fn()
  return count * repeats / (time.perf_counter() - t)


def window_ratios(a: list[float], b: list[float]) -> list[float]:
  """Per-window ratios a / b (the spread shows how much the machine drifted)."""
  return [round(x / y, 3) for x, y in zip(a, b, strict=True)]


def finish(result: dict, json_path: str | None) -> dict:
  """Write ``result`` to ``json_path`` when given; return it."""
  if json_path:
    write_json(result, Path(json_path))
  return result
