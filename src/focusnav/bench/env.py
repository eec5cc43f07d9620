"""Env throughput: FocusNav oracle vs mjlab's G1 rough task, same process."""

from __future__ import annotations

from dataclasses import dataclass

from focusnav.bench.common import TimedEnv, finish, window_ratios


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


def bench_env(cfg: EnvBenchConfig) -> dict:
  """Both envs live in one process; timing windows alternate so drift hits both."""
  import mjlab.tasks  # noqa: F401  (registers mjlab's tasks)

  from focusnav.tasks.nav import ORACLE_ROUGH
  from focusnav.workflows.common import default_device

  device = cfg.device or default_device()
  theirs = TimedEnv("Mjlab-Velocity-Rough-Unitree-G1", cfg.num_envs, device, cfg.warmup)
  ours = TimedEnv(ORACLE_ROUGH, cfg.num_envs, device, cfg.warmup)
  for _ in range(cfg.rounds):
    theirs.window(cfg.steps)
    ours.window(cfg.steps)
  result = {
    "focusnav_env_steps_per_s": round(ours.median, 1),
    "mjlab_env_steps_per_s": round(theirs.median, 1),
    "ratio": round(ours.median / theirs.median, 3),
    "num_envs": cfg.num_envs,
    "device": device,
    "rounds": cfg.rounds,
    "steps_per_round": cfg.steps,
    "window_ratios": window_ratios(ours.rates, theirs.rates),
  }
  ours.close()
  theirs.close()
  return finish(result, cfg.json)
