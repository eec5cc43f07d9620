"""Sensor benchmark, per env count: (a) rays/s of the LiDAR + depth casting of the
chosen backend next to MuJoCo Warp's kernel and ``mujoco.mj_multiRay`` on the same
scene and rays, (b) student vs oracle env-steps/s in alternating windows of one
process (the student task whole, and as a distillation from the pilot steps it),
(c) where the student's env step goes."""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import dataclass

from focusnav.bench.common import TimedEnv, finish, rate, window_ratios


@dataclass
class SensorBenchConfig:
  """Ray throughput and student/oracle env-steps/s at each of ``num_envs``."""

  num_envs: tuple[int, ...] = (16,)
  backend: str = "warp"
  """Physics backend of both tasks: ``warp`` (the sensors cast on MuJoCo Warp) or
  ``mujoco-c`` (the student's LiDAR and depth cast on the backend's CPU workers)."""
  cast_repeats: int = 3
  """Timed casts of every LiDAR and depth ray of all envs, per path."""
  compare_warp_sensors: bool = True
  """On ``mujoco-c``, also time the student with its sensors on MuJoCo Warp."""
  multiray_envs: int = 4
  """Envs whose rays also go through ``mj_multiRay`` (one core, env by env)."""
  distillation_env: bool = True
  """Also time the student task as a distillation from the pilot with a frozen
  perception and waypoints builds it (``distillation_env_cfg``: no maps, no critic
  inputs, no planner labels, no I_t), in the same alternating windows."""
  steps: int = 20
  """Env steps per timing window."""
  rounds: int = 5
  """Alternating timing windows per task (median reported)."""
  warmup: int = 5
  device: str | None = None
  json: str | None = None
  """Write the result to this file."""


def _student_sensors(env):
  from focusnav.tasks.nav.env_cfgs import DEPTH_SENSOR, LIDAR_SENSOR

  return [env.scene[LIDAR_SENSOR], env.scene[DEPTH_SENSOR]]


def _prepare_all(sensors) -> None:
  for s in sensors:
    s._pending[:] = True  # every env casts this time
    s.prepare_rays()


def _warp_cast_rate(env, repeats: int) -> float:
  """Rays/s of MuJoCo Warp's path: pose -> rays -> BVH refit + cast -> frames."""
  import mujoco_warp as mjwarp
  import warp as wp

  sim, sensors = env.sim, _student_sensors(env)
  rc = sim._sensor_context.render_context
  rays = sum(s.num_rays for s in sensors) * env.num_envs

  def cast():
    _prepare_all(sensors)
    with wp.ScopedDevice(sim.wp_device):
      mjwarp.refit_bvh(sim.wp_model, sim.wp_data, rc)
      for s in sensors:
        s.raycast_kernel(rc=rc)
    for s in sensors:
      s.postprocess_rays()
    wp.synchronize()

  cast()  # warm-up
  return rate(cast, rays, repeats)


def _cpu_cast_rate(env, repeats: int) -> float | None:
  """Rays/s of the MuJoCo C backend's path (Embree + exact tests on the workers):
  pose -> rays -> cast -> frames; None if the sensors are not cast there."""
  casting = getattr(env.sim, "_casting", None)
  sensors = _student_sensors(env)
  if casting is None or not all(casting.takes(s) for s in sensors):
    return None
  rays = sum(s.num_rays for s in sensors) * env.num_envs

  def cast():
    _prepare_all(sensors)
    for s in sensors:
      casting.cast(s)
    for s in sensors:
      s.postprocess_rays()

  cast()  # warm-up
  return rate(cast, rays, repeats)


def _tessellation_rates(env, repeats: int) -> dict | None:
  """The CPU path's rays/s with the static cylinders tessellated (the default) and
  exact (through the proxies), in alternating windows of ``repeats`` casts; None if
  the sensors are not cast on the CPU."""
  import statistics

  casting = getattr(env.sim, "_casting", None)
  if casting is None or not all(casting.takes(s) for s in _student_sensors(env)):
    return None
  tolerance = casting.curved_tolerance
  rates: dict[str, list[float]] = {"tessellated": [], "exact": []}
  try:
    for _ in range(3):
      for way, tol in (("tessellated", tolerance), ("exact", None)):
        casting.curved_tolerance = tol
        casting._casters.clear()  # rebuilt for this tolerance (worlds are kept)
        rates[way].append(_cpu_cast_rate(env, repeats))
  finally:
    casting.curved_tolerance = tolerance
    casting._casters.clear()
  tess, exact = (statistics.median(rates[k]) for k in ("tessellated", "exact"))
  return {
    "curved_tolerance_m": tolerance,
    "tessellated_rays_per_s": round(tess),
    "exact_rays_per_s": round(exact),
    "tessellated_over_exact": round(tess / exact, 3),
  }


def _multiray_rate(env, num_envs: int) -> float:
  """The same rays, env by env, through ``mujoco.mj_multiRay`` (one core)."""
  import mujoco
  import numpy as np

  _prepare_all(_student_sensors(env))
  m = env.sim.mj_model
  d = mujoco.MjData(m)
  total, elapsed = 0, 0.0
  for sensor in _student_sensors(env):
    groups = np.zeros(6, dtype=np.uint8)
    groups[list(sensor.cfg.include_geom_groups)] = 1
    body = sensor._body_id
    origins = sensor._cached_world_origins.double().cpu().numpy()
    dirs = sensor._cached_world_rays.double().cpu().numpy()
    n = dirs.shape[1]
    geomid = np.zeros(n, dtype=np.int32)
    dist = np.zeros(n)
    for i in range(min(num_envs, env.num_envs)):
      d.qpos[:] = env.sim.data.qpos[i].cpu().numpy()
      if m.nmocap:
        d.mocap_pos[:] = env.sim.data.mocap_pos[i].cpu().numpy()
        d.mocap_quat[:] = env.sim.data.mocap_quat[i].cpu().numpy()
      mujoco.mj_forward(m, d)
      vec = np.ascontiguousarray(dirs[i]).ravel()
      t = time.perf_counter()
      mujoco.mj_multiRay(
        m, d, origins[i, 0], vec, groups, 1, body, geomid, dist, None, n,
        sensor.cfg.max_distance,
      )  # fmt: skip
      elapsed += time.perf_counter() - t
      total += n
  return total / elapsed


class _StepClock:
  """Wall time per part of the env step, by wrapping the env's own methods."""

  PARTS = {
    "physics": ("sim", "step"),
    "forward": ("sim", "forward"),
    "sensing": ("sim", "sense"),
    "observations": ("observation_manager", "compute"),
    "rewards": ("reward_manager", "compute"),
    "terminations": ("termination_manager", "compute"),
    "commands": ("command_manager", "compute"),
    "resets": (None, "_reset_idx"),
  }

  def __init__(self, env) -> None:
    self.env = env
    self.seconds: dict[str, float] = defaultdict(float)
    self._undo = []
    for part, (owner_name, method) in self.PARTS.items():
      owner = env if owner_name is None else getattr(env, owner_name)
      original = getattr(owner, method)
      setattr(owner, method, self._timed(part, original))
      self._undo.append((owner, method))

  def _timed(self, part, fn):
    def wrapper(*args, **kwargs):
      t = time.perf_counter()
      try:
        return fn(*args, **kwargs)
      finally:
        self.seconds[part] += time.perf_counter() - t

    return wrapper

  def remove(self) -> None:
    for owner, method in self._undo:
      delattr(owner, method)  # back to the class attribute


def _breakdown(timed: TimedEnv, steps: int) -> dict:
  """Milliseconds per env step (all envs) of each part, and what is left."""
  clock = _StepClock(timed.env)
  t = time.perf_counter()
  for _ in range(steps):
    timed.env.step(timed.action)
  total = time.perf_counter() - t
  clock.remove()
  out = {k: round(1e3 * v / steps, 2) for k, v in sorted(clock.seconds.items())}
  out["other"] = round(1e3 * total / steps - sum(out.values()), 2)
  out["total"] = round(1e3 * total / steps, 2)
  return out


def _distillation_cfg(env_cfg):
  """What a distillation from the pilot with a frozen perception and waypoints
  steps (the ``students-cpu`` preset's env)."""
  from focusnav.tasks.nav.env_cfgs import distillation_env_cfg

  return distillation_env_cfg(
    env_cfg, pilot_teacher=True, waypoint_labels=False, traversability_labels=False
  )


def _one_count(cfg: SensorBenchConfig, n: int, device: str) -> dict:
  from focusnav.tasks.nav import ORACLE_ROUGH, STUDENT_ROUGH

  student = TimedEnv(STUDENT_ROUGH, n, device, cfg.warmup, backend=cfg.backend)
  oracle = TimedEnv(ORACLE_ROUGH, n, device, cfg.warmup, backend=cfg.backend)
  lean = None
  if cfg.distillation_env:
    lean = TimedEnv(
      STUDENT_ROUGH, n, device, cfg.warmup, backend=cfg.backend, edit=_distillation_cfg
    )
  # On the C backend, the same student with its sensors on MuJoCo Warp: the baseline
  # of the CPU casting path, timed in the same alternating windows.
  casting = getattr(student.env.sim, "_casting", None)
  on_warp = None
  if casting is not None and cfg.compare_warp_sensors:
    on_warp = TimedEnv(STUDENT_ROUGH, n, device, 0, backend=cfg.backend)
    on_warp.env.sim._casting.enabled = False
    for _ in range(cfg.warmup):
      on_warp.env.step(on_warp.action)
  warp_rays = _warp_cast_rate(student.env, cfg.cast_repeats)
  cpu_rays = _cpu_cast_rate(student.env, cfg.cast_repeats)
  tessellation = _tessellation_rates(student.env, cfg.cast_repeats)
  multiray = _multiray_rate(student.env, cfg.multiray_envs)
  rays = sum(s.num_rays for s in _student_sensors(student.env)) * n
  for _ in range(cfg.rounds):
    oracle.window(cfg.steps)
    student.window(cfg.steps)
    if lean is not None:
      lean.window(cfg.steps)
    if on_warp is not None:
      on_warp.window(cfg.steps)
  out = {
    "rays_per_s": round(cpu_rays if cpu_rays is not None else warp_rays),
    "sensor_path": "cpu-workers" if cpu_rays is not None else "warp",
    "warp_rays_per_s": round(warp_rays),
    "cpu_rays_per_s": None if cpu_rays is None else round(cpu_rays),
    "cpu_pillars": tessellation,
    "mj_multiray_rays_per_s": round(multiray),
    "rays_per_cast": rays,
    "student_env_steps_per_s": round(student.median, 1),
    "oracle_env_steps_per_s": round(oracle.median, 1),
    "student_over_oracle": round(student.median / oracle.median, 3),
    "window_ratios": window_ratios(student.rates, oracle.rates),
    "student_step_ms": _breakdown(student, cfg.steps),
    "oracle_step_ms": _breakdown(oracle, cfg.steps),
  }
  if lean is not None:
    out["distillation_env_steps_per_s"] = round(lean.median, 1)
    out["distillation_over_oracle"] = round(lean.median / oracle.median, 3)
    out["distillation_window_ratios"] = window_ratios(lean.rates, oracle.rates)
    out["distillation_step_ms"] = _breakdown(lean, cfg.steps)
    lean.close()
  if on_warp is not None:
    out["student_warp_sensors_env_steps_per_s"] = round(on_warp.median, 1)
    out["cpu_over_warp_sensors"] = round(student.median / on_warp.median, 3)
    out["student_warp_sensors_step_ms"] = _breakdown(on_warp, cfg.steps)
    on_warp.close()
  student.close()
  oracle.close()
  return out


def bench_sensors(cfg: SensorBenchConfig) -> dict:
  from focusnav.workflows.common import default_device

  device = cfg.device or default_device()
  result: dict = {"backend": cfg.backend, "device": device}
  for n in cfg.num_envs:
    result[str(n)] = _one_count(cfg, n, device)
  return finish(result, cfg.json)
