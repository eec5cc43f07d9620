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
  steps: int = 40
  """Timed env steps (after warm-up)."""
  warmup: int = 5
  device: str | None = None
  json: str | None = None
  """Write the result to this file."""


def _steps_per_s(task: str, cfg: EnvBenchConfig, device: str) -> float:
  import torch
  from mjlab.envs import ManagerBasedRlEnv
  from mjlab.tasks.registry import load_env_cfg

  env_cfg = load_env_cfg(task)
  env_cfg.scene.num_envs = cfg.num_envs
  env = ManagerBasedRlEnv(env_cfg, device=device)
  env.reset()
  action = torch.zeros(cfg.num_envs, env.action_manager.total_action_dim, device=device)
  for _ in range(cfg.warmup):
    env.step(action)
  t = time.perf_counter()
  for _ in range(cfg.steps):
    env.step(action)
  if device.startswith("cuda"):
    torch.cuda.synchronize()
  rate = cfg.steps * cfg.num_envs / (time.perf_counter() - t)
  env.close()
  return rate


def bench_env(cfg: EnvBenchConfig) -> dict:
  import mjlab.tasks  # noqa: F401

  import focusnav.tasks  # noqa: F401
  from focusnav.cli import default_device

  device = cfg.device or default_device()
  mjlab_rate = _steps_per_s("Mjlab-Velocity-Rough-Unitree-G1", cfg, device)
  ours = _steps_per_s("FocusNav-Oracle-Rough-Unitree-G1", cfg, device)
  result = {
    "focusnav_env_steps_per_s": round(ours, 1),
    "mjlab_env_steps_per_s": round(mjlab_rate, 1),
    "ratio": round(ours / mjlab_rate, 3),
    "num_envs": cfg.num_envs,
    "device": device,
  }
  if cfg.json:
    Path(cfg.json).parent.mkdir(parents=True, exist_ok=True)
    Path(cfg.json).write_text(json.dumps(result, indent=2))
  return result
