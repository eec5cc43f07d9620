"""The student env as a distillation from the pilot steps it: every observation
group, next to only what the pilot and the update of a frozen perception and
waypoint predictor read (``distillation_env_cfg``: no maps, no planner labels, no
I_t), in one process."""

from __future__ import annotations

from dataclasses import dataclass

from focusnav.bench.common import TimedEnv, finish, window_ratios


@dataclass
class DistillEnvBenchConfig:
  """Env-steps/s of the student task with all its groups and with a distillation's."""

  num_envs: int = 16
  steps: int = 24
  """Env steps per timing window (a roll-out's)."""
  rounds: int = 5
  """Timing windows per env, alternating between the two; the median is reported."""
  warmup: int = 5
  backend: str | None = None
  """Physics backend; default mujoco-c on a CPU, warp on a GPU."""
  terrain_rows: int = 2
  device: str | None = None
  json: str | None = None
  """Write the result to this file."""


def bench_distill_env(cfg: DistillEnvBenchConfig) -> dict:
  """``{full_env_steps_per_s, lean_env_steps_per_s, lean_over_full, ...}``; zero
  actions in both (the pilot's own cost is ``focusnav bench pilot``'s)."""
  from tensordict import TensorDict

  from focusnav.learning.distillation import NestedRolloutStorage
  from focusnav.tasks.nav import STUDENT_ROUGH
  from focusnav.tasks.nav.env_cfgs import distillation_env_cfg
  from focusnav.workflows.common import choose_backend, default_device

  device = cfg.device or default_device()
  backend = choose_backend(cfg.backend, device)
  kw = dict(backend=backend, terrain_rows=cfg.terrain_rows)
  full = TimedEnv(STUDENT_ROUGH, cfg.num_envs, device, cfg.warmup, **kw)
  lean = TimedEnv(
    STUDENT_ROUGH,
    cfg.num_envs,
    device,
    cfg.warmup,
    edit=lambda c: distillation_env_cfg(
      c, pilot_teacher=True, waypoint_labels=False, traversability_labels=False
    ),
    **kw,
  )
  try:
    for _ in range(cfg.rounds):
      full.window(cfg.steps)
      lean.window(cfg.steps)
    sizes = {
      name: NestedRolloutStorage.bytes_per_env_step(
        TensorDict(t.env.get_observations(), batch_size=[cfg.num_envs])
      )
      for name, t in (("full", full), ("lean", lean))
    }
    result = {
      "full_env_steps_per_s": round(full.median, 1),
      "lean_env_steps_per_s": round(lean.median, 1),
      "lean_over_full": round(lean.median / full.median, 3),
      "window_ratios": window_ratios(lean.rates, full.rates),
      "groups": {
        "full": sorted(sizes["full"]),
        "lean": sorted(sizes["lean"]),
      },
      "bytes_per_env_step": {k: sum(v.values()) for k, v in sizes.items()},
      "num_envs": cfg.num_envs,
      "backend": backend,
      "device": device,
      "rounds": cfg.rounds,
      "steps_per_round": cfg.steps,
    }
  finally:
    full.close()
    lean.close()
  return finish(result, cfg.json)
