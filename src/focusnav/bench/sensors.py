"""Sensor benchmark: (a) rays/s of the LiDAR + depth casting path next to
``mujoco.mj_multiRay`` on the same scene, (b) student vs oracle env-steps/s, one run."""

from __future__ import annotations

import time
from dataclasses import dataclass

from focusnav.bench.common import TimedEnv, finish, window_ratios


@dataclass
class SensorBenchConfig:
  """Ray throughput and student/oracle env-steps/s at ``num_envs``."""

  num_envs: int = 16
  cast_repeats: int = 5
  """Timed casts of every LiDAR and depth ray of all envs."""
  steps: int = 20
  """Env steps per timing window."""
  rounds: int = 5
  """Alternating timing windows per task (median reported)."""
  warmup: int = 5
  device: str | None = None
  json: str | None = None
  """Write the result to this file."""


def _cast_rate(env, repeats: int) -> tuple[float, int]:
  """Rays/s of the full casting path (pose -> rays -> BVH cast -> ranges -> frames)."""
  import mujoco_warp as mjwarp
  import warp as wp

  from focusnav.tasks.nav.env_cfgs import DEPTH_SENSOR, LIDAR_SENSOR

  sim = env.sim
  sensors = [env.scene[LIDAR_SENSOR], env.scene[DEPTH_SENSOR]]
  rc = sim._sensor_context.render_context
  rays = sum(s.num_rays for s in sensors) * env.num_envs

  def cast():
    for s in sensors:
      s._pending[:] = True  # every env casts this time
      s.prepare_rays()
    with wp.ScopedDevice(sim.wp_device):
      mjwarp.refit_bvh(sim.wp_model, sim.wp_data, rc)
      for s in sensors:
        s.raycast_kernel(rc=rc)
    for s in sensors:
      s.postprocess_rays()
    wp.synchronize()

  cast()
  t = time.perf_counter()
  for _ in range(repeats):
    cast()
  return rays * repeats / (time.perf_counter() - t), rays


def _multiray_rate(env) -> float:
  """The same rays, env by env, through ``mujoco.mj_multiRay`` (one core)."""
  import mujoco
  import numpy as np

  from focusnav.tasks.nav.env_cfgs import DEPTH_SENSOR, LIDAR_SENSOR

  m = env.sim.mj_model
  d = mujoco.MjData(m)
  total, elapsed = 0, 0.0
  for name in (LIDAR_SENSOR, DEPTH_SENSOR):
    sensor = env.scene[name]
    groups = np.zeros(6, dtype=np.uint8)
    groups[list(sensor.cfg.include_geom_groups)] = 1
    body = sensor._body_id
    origins = sensor._cached_world_origins.double().cpu().numpy()
    dirs = sensor._cached_world_rays.double().cpu().numpy()
    n = dirs.shape[1]
    geomid = np.zeros(n, dtype=np.int32)
    dist = np.zeros(n)
    for i in range(env.num_envs):
      d.qpos[:] = env.sim.data.qpos[i].cpu().numpy()
      if m.nmocap:
        d.mocap_pos[:] = env.sim.data.mocap_pos[i].cpu().numpy()
        d.mocap_quat[:] = env.sim.data.mocap_quat[i].cpu().numpy()
      mujoco.mj_forward(m, d)
      vec = np.ascontiguousarray(dirs[i]).ravel()
      t = time.perf_counter()
      mujoco.mj_multiRay(
        m,
        d,
        origins[i, 0],
        vec,
        groups,
        1,
        body,
        geomid,
        dist,
        None,
        n,
        sensor.cfg.max_distance,
      )
      elapsed += time.perf_counter() - t
      total += n
  return total / elapsed


def bench_sensors(cfg: SensorBenchConfig) -> dict:
  from focusnav.tasks.nav import ORACLE_ROUGH, STUDENT_ROUGH
  from focusnav.workflows.common import default_device

  device = cfg.device or default_device()
  student = TimedEnv(STUDENT_ROUGH, cfg.num_envs, device, cfg.warmup)
  oracle = TimedEnv(ORACLE_ROUGH, cfg.num_envs, device, cfg.warmup)
  rays_per_s, rays = _cast_rate(student.env, cfg.cast_repeats)
  multiray = _multiray_rate(student.env)
  for _ in range(cfg.rounds):
    oracle.window(cfg.steps)
    student.window(cfg.steps)
  result = {
    "rays_per_s": round(rays_per_s),
    "mj_multiray_rays_per_s": round(multiray),
    "rays_per_cast": rays,
    "student_env_steps_per_s": round(student.median, 1),
    "oracle_env_steps_per_s": round(oracle.median, 1),
    "student_over_oracle": round(student.median / oracle.median, 3),
    "num_envs": cfg.num_envs,
    "device": device,
    "window_ratios": window_ratios(student.rates, oracle.rates),
  }
  student.close()
  oracle.close()
  return finish(result, cfg.json)
