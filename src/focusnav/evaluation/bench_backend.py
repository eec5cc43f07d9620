"""Backend benchmark: the oracle task on MuJoCo Warp and on MuJoCo C, and MuJoCo C
physics alone (4 x mj_step + mj_forward per env step, same threads), one run (JSON).

Physics alone is timed twice: per env back to back (``c_physics_only_...``, the limit
the targets refer to) and in lockstep, every env per sub-step, as an env steps
(``c_physics_lockstep_...``; the data of 100+ envs does not stay in cache between
sub-steps). Timing windows of the backends alternate, so drift of the machine's speed
hits all of them alike."""

from __future__ import annotations

import json
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class BackendBenchConfig:
  """Env-steps/s of FocusNav-Oracle-Rough-Unitree-G1 per backend and env count."""

  num_envs: tuple[int, ...] = (16, 256)
  steps: tuple[int, ...] = field(default_factory=lambda: (20, 4))
  """Env steps per timing window, per env count."""
  rounds: int = 5
  """Timing windows per backend (median reported)."""
  num_threads: int = 0
  """Worker threads of the mujoco-c backend (0 = all cores)."""
  json: str | None = None
  """Write the result to this file."""


def _env(task: str, num_envs: int, backend: str, threads: int):
  import torch
  from mjlab.envs import ManagerBasedRlEnv
  from mjlab.tasks.registry import load_env_cfg

  cfg = load_env_cfg(task)
  cfg.scene.num_envs = num_envs
  cfg.sim.backend = backend
  cfg.sim.num_threads = threads
  env = ManagerBasedRlEnv(cfg, device="cpu")
  env.reset()
  action = torch.zeros(num_envs, env.action_manager.total_action_dim)
  env.step(action)
  return env, action


def _rate(fn, num_envs: int, steps: int) -> float:
  t = time.perf_counter()
  for _ in range(steps):
    fn()
  return steps * num_envs / (time.perf_counter() - t)


def bench_backend(cfg: BackendBenchConfig, progress=print) -> dict:
  import focusnav.tasks  # noqa: F401
  from focusnav.tasks.nav import ORACLE_ROUGH

  result: dict = {"task": ORACLE_ROUGH, "device": "cpu"}
  steps = dict(zip(cfg.num_envs, cfg.steps, strict=False))
  for n in cfg.num_envs:
    k = steps.get(n, 4)
    progress(f"[bench backend] {n} envs ...")
    warp, wa = _env(ORACLE_ROUGH, n, "warp", cfg.num_threads)
    c, ca = _env(ORACLE_ROUGH, n, "mujoco-c", cfg.num_threads)
    decimation = c.cfg.decimation
    rates: dict[str, list[float]] = {"warp": [], "c": [], "physics": [], "lock": []}
    sim = c.sim
    for _ in range(cfg.rounds):
      rates["warp"].append(_rate(lambda: warp.step(wa), n, k))  # noqa: B023
      rates["c"].append(_rate(lambda: c.step(ca), n, 4 * k))  # noqa: B023
      rates["physics"].append(
        _rate(lambda: sim.physics_only(decimation), n, 4 * k)  # noqa: B023
      )
      rates["lock"].append(
        _rate(lambda: sim.physics_only(decimation, lockstep=True), n, 4 * k)  # noqa: B023
      )
    med = {key: statistics.median(v) for key, v in rates.items()}
    result[str(n)] = {
      "warp_env_steps_per_s": round(med["warp"], 1),
      "c_env_steps_per_s": round(med["c"], 1),
      "c_physics_only_env_steps_per_s": round(med["physics"], 1),
      "speedup": round(med["c"] / med["warp"], 2),
      "fraction_of_physics_limit": round(med["c"] / med["physics"], 3),
      # Extra: physics alone in the order an env steps (all envs per sub-step).
      "c_physics_lockstep_env_steps_per_s": round(med["lock"], 1),
      "fraction_of_lockstep_limit": round(med["c"] / med["lock"], 3),
      "threads": c.sim.num_threads,
    }
    warp.close()
    c.close()
  if cfg.json:
    Path(cfg.json).parent.mkdir(parents=True, exist_ok=True)
    Path(cfg.json).write_text(json.dumps(result, indent=2))
  return result
