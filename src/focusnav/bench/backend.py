"""Backend benchmark: the oracle task on MuJoCo Warp and on MuJoCo C, and MuJoCo C
physics alone (4 x mj_step + mj_forward per env step, same threads), one run (JSON).

Physics alone is timed twice: per env back to back (``c_physics_only_...``, the limit
the targets refer to) and in lockstep, every env per sub-step, as an env steps
(``c_physics_lockstep_...``; the data of 100+ envs does not stay in cache between
sub-steps). Timing windows of the backends alternate, so drift of the machine's speed
hits all of them alike."""

from __future__ import annotations

import statistics
from dataclasses import dataclass, field

from focusnav.bench.common import TimedEnv, finish, rate, window_ratios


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
  warp_ground: bool = True
  """Also time the C env with the moving obstacles' ground cast through MuJoCo
  Warp's rays (the path before the CPU caster took it): the same env, switched
  between the two paths window by window."""
  warmup: int = 5
  """Untimed steps of each env after its reset."""
  terrain_rows: int | None = None
  """Rows of the terrain grid (None: the task's 10; fewer build faster)."""
  json: str | None = None
  """Write the result to this file."""


def physics_only(sim, nsubsteps: int, lockstep: bool = False) -> None:
  """``nsubsteps`` x ``mj_step`` + ``mj_forward`` per env of a ``MujocoCSimulation``
  on its workers, with no copies to mjlab's storage. Per env back to back by default;
  ``lockstep=True`` runs each sub-step for all envs before the next, the order an env
  steps in since mjlab runs its managers between sub-steps."""
  import mujoco

  from focusnav.sim.mujoco_c.state import STATE_SPEC

  state = sim.integration_state
  set_state, get_state = mujoco.mj_setState, mujoco.mj_getState

  def per_env(k: int, lo: int, hi: int) -> None:
    m, d = sim.worker(k)
    for i in range(lo, hi):
      set_state(m, d, state[i], STATE_SPEC)
      for _ in range(nsubsteps):
        mujoco.mj_step(m, d)
      mujoco.mj_forward(m, d)
      get_state(m, d, state[i], STATE_SPEC)

  def one(fn, keep: bool):
    def work(k: int, lo: int, hi: int) -> None:
      m, d = sim.worker(k)
      for i in range(lo, hi):
        set_state(m, d, state[i], STATE_SPEC)
        fn(m, d)
        if keep:
          get_state(m, d, state[i], STATE_SPEC)

    return work

  if lockstep:
    for _ in range(nsubsteps):
      sim.parallel(one(mujoco.mj_step, keep=True))
    sim.parallel(one(mujoco.mj_forward, keep=False))
  else:
    sim.parallel(per_env)


def _warp_ground_window(c: TimedEnv, goal, steps: int) -> float:
  """One timing window of ``c`` with the obstacles' ground on Warp's rays, then back
  on the backend's static world; its rate is returned, not kept in ``c.rates``."""
  goal.cast_ground_on_warp(True)
  try:
    return c.window(steps)
  finally:
    c.rates.pop()
    goal.cast_ground_on_warp(False)


def bench_backend(cfg: BackendBenchConfig, progress=print) -> dict:
  from focusnav.tasks.nav import ORACLE_ROUGH

  result: dict = {"task": ORACLE_ROUGH, "device": "cpu"}
  steps = dict(zip(cfg.num_envs, cfg.steps, strict=False))
  for n in cfg.num_envs:
    k = steps.get(n, 4)
    progress(f"[bench backend] {n} envs ...")
    rows = cfg.terrain_rows
    warp = TimedEnv(ORACLE_ROUGH, n, "cpu", cfg.warmup, "warp", terrain_rows=rows)
    c = TimedEnv(ORACLE_ROUGH, n, "cpu", cfg.warmup, "mujoco-c", cfg.num_threads, rows)
    goal = None
    old: list[float] = []  # the same env's rates with the ground cast through Warp
    if cfg.warp_ground:
      from focusnav.tasks.nav.env_cfgs import GOAL

      goal = c.env.command_manager.get_term(GOAL)
      _warp_ground_window(c, goal, 1)  # warm-up of the Warp path
    decimation = c.env.cfg.decimation
    sim = c.env.sim
    rates: dict[str, list[float]] = {"physics": [], "lock": []}
    for _ in range(cfg.rounds):
      warp.window(k)
      c.window(4 * k)
      if goal is not None:
        old.append(_warp_ground_window(c, goal, 4 * k))
      rates["physics"].append(rate(lambda: physics_only(sim, decimation), n, 4 * k))  # noqa: B023
      rates["lock"].append(
        rate(lambda: physics_only(sim, decimation, lockstep=True), n, 4 * k)  # noqa: B023
      )
    med = {key: statistics.median(v) for key, v in rates.items()}
    med["warp"], med["c"] = warp.median, c.median
    result[str(n)] = {
      "warp_env_steps_per_s": round(med["warp"], 1),
      "c_env_steps_per_s": round(med["c"], 1),
      "c_physics_only_env_steps_per_s": round(med["physics"], 1),
      "speedup": round(med["c"] / med["warp"], 2),
      "fraction_of_physics_limit": round(med["c"] / med["physics"], 3),
      # Extra: physics alone in the order an env steps (all envs per sub-step).
      "c_physics_lockstep_env_steps_per_s": round(med["lock"], 1),
      "fraction_of_lockstep_limit": round(med["c"] / med["lock"], 3),
      "threads": sim.num_threads,
    }
    if old:
      old_median = statistics.median(old)
      result[str(n)].update(
        {
          "c_warp_ground_env_steps_per_s": round(old_median, 1),
          "cpu_ground_over_warp_ground": round(c.median / old_median, 3),
          "cpu_ground_window_ratios": window_ratios(c.rates, old),
        }
      )
    warp.close()
    c.close()
  return finish(result, cfg.json)
