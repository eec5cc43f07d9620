"""Env throughput benchmark: FocusNav oracle vs mjlab's G1 rough task, same process."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path


@dataclass
class EnvBenchConfig:
  """Env-steps/s of FocusNav-Oracle-Rough-Unitree-G1 and Mjlab-Velocity-Rough-Unitree-G1."""

  num_envs: int = 16
  steps: int = 20
  """Env steps per timing window."""
  rounds: int = 5
  """Timing windows per env, alternating between the two envs; the median is reported."""
  warmup: int = 5
  device: str | None = None
  json: str | None = None
  """Write the result to this file."""


class _Timed:
  def __init__(self, task: str, cfg: EnvBenchConfig, device: str) -> None:
    import torch
    from mjlab.envs import ManagerBasedRlEnv
    from mjlab.tasks.registry import load_env_cfg

    env_cfg = load_env_cfg(task)
    env_cfg.scene.num_envs = cfg.num_envs
    self.env = ManagerBasedRlEnv(env_cfg, device=device)
    self.env.reset()
    self.action = torch.zeros(
      cfg.num_envs, self.env.action_manager.total_action_dim, device=device
    )
    self.device = device
    self.rates: list[float] = []
    for _ in range(cfg.warmup):
      self.env.step(self.action)

  def window(self, steps: int) -> None:
    import torch

    t = time.perf_counter()
    for _ in range(steps):
      self.env.step(self.action)
    if self.device.startswith("cuda"):
      torch.cuda.synchronize()
    self.rates.append(steps * self.env.num_envs / (time.perf_counter() - t))


def bench_env(cfg: EnvBenchConfig) -> dict:
  """Both envs live in one process; timing windows alternate so drift hits both."""
  import statistics

  import mjlab.tasks  # noqa: F401

  import focusnav.tasks  # noqa: F401
  from focusnav.cli import default_device

  device = cfg.device or default_device()
  theirs = _Timed("Mjlab-Velocity-Rough-Unitree-G1", cfg, device)
  ours = _Timed("FocusNav-Oracle-Rough-Unitree-G1", cfg, device)
  for _ in range(cfg.rounds):
    theirs.window(cfg.steps)
    ours.window(cfg.steps)
  ours_rate = statistics.median(ours.rates)
  mjlab_rate = statistics.median(theirs.rates)
  result = {
    "focusnav_env_steps_per_s": round(ours_rate, 1),
    "mjlab_env_steps_per_s": round(mjlab_rate, 1),
    "ratio": round(ours_rate / mjlab_rate, 3),
    "num_envs": cfg.num_envs,
    "device": device,
    "rounds": cfg.rounds,
    "steps_per_round": cfg.steps,
    "window_ratios": [
      round(a / b, 3) for a, b in zip(ours.rates, theirs.rates, strict=True)
    ],
  }
  if cfg.json:
    Path(cfg.json).parent.mkdir(parents=True, exist_ok=True)
    Path(cfg.json).write_text(json.dumps(result, indent=2))
  return result
