"""The pilot's cost next to the oracle env step, and the prior's top speed (JSON).

In one process, per env count, on the MuJoCo C backend: alternating windows of the
oracle env stepped with zero actions and of the env stepped by the pilot (plan +
prior + the step). The pilot's cost is (pilot window time - env window time) / env
window time, per pair of windows (the spread shows the machine's drift); its parts,
the planner and the prior's inference, are timed on their own too. Then the prior
with a constant command of (1, 0, 0) on mjlab's G1 flat plane: the top speed the
time budgets must be compared with.
"""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass

from focusnav.bench.common import finish


@dataclass
class PilotBenchConfig:
  """The pilot's share of the oracle env step; the prior's top speed."""

  task: str = "FocusNav-Oracle-Rough-Unitree-G1"
  num_envs: tuple[int, ...] = (16, 256)
  windows: int = 3
  """Timing windows per side (alternating)."""
  steps: int = 20
  """Env steps per window."""
  terrain_rows: int = 4
  speed_envs: int = 8
  """Envs of the top-speed measurement (0: skip it)."""
  speed_seconds: float = 6.0
  """Measured after 2 s of acceleration [s]."""
  json: str | None = None


def _timed(fn, steps: int) -> float:
  t = time.perf_counter()
  for _ in range(steps):
    fn()
  return (time.perf_counter() - t) / steps


def _one(cfg: PilotBenchConfig, n: int) -> dict:
  import torch
  from mjlab.envs import ManagerBasedRlEnv
  from mjlab.rl import RslRlVecEnvWrapper
  from mjlab.tasks.registry import load_env_cfg

  import focusnav.tasks  # noqa: F401
  from focusnav.locomotion.env_pilot import PilotPolicy
  from focusnav.locomotion.pilot import PilotCfg

  env_cfg = load_env_cfg(cfg.task, play=True)
  env_cfg.scene.num_envs = n
  env_cfg.sim.backend = "mujoco-c"
  env_cfg.scene.terrain.terrain_generator.num_rows = cfg.terrain_rows
  env_cfg.scene.terrain.max_init_terrain_level = cfg.terrain_rows - 1
  env = RslRlVecEnvWrapper(ManagerBasedRlEnv(env_cfg, device="cpu"))
  try:
    obs = env.get_observations()
    pilot = PilotPolicy()
    pilot.bind(env)
    zero = torch.zeros(n, env.num_actions)
    state = {"obs": obs}

    def env_only():
      env.step(zero)

    def piloted():
      obs, _, dones, _ = env.step(pilot.act(state["obs"]))
      pilot.reset(dones)
      state["obs"] = obs

    for _ in range(5):
      piloted()
    bare, full = [], []
    for _ in range(cfg.windows):
      bare.append(_timed(env_only, cfg.steps))
      full.append(_timed(piloted, cfg.steps))
    plan = _timed(pilot.plan, cfg.steps)
    # The same planner without its space-time layer, on the same state.
    fan = PilotPolicy(PilotCfg(spacetime=None))
    fan.bind(env)
    plan_fan = _timed(fan.plan, cfg.steps)
    d = pilot.driver
    cmd = torch.zeros(n, 3)
    prior = _timed(lambda: d.actions(cmd), cfg.steps)
    shares = [round((f - b) / b, 3) for f, b in zip(full, bare, strict=True)]
    return {
      "num_envs": n,
      "env_step_ms": round(1e3 * statistics.median(bare), 2),
      "piloted_step_ms": round(1e3 * statistics.median(full), 2),
      "pilot_share_of_env_step": statistics.median(shares),
      "pilot_share_per_window": shares,
      "planner_ms": round(1e3 * plan, 2),
      "planner_fan_only_ms": round(1e3 * plan_fan, 2),
      "spacetime_share_of_planner": round((plan - plan_fan) / plan, 3),
      "prior_ms": round(1e3 * prior, 2),
    }
  finally:
    env.close()


RESPONSE_COMMANDS: tuple[tuple[float, float, float], ...] = (
  (1.0, 0.0, 0.0),
  (0.6, 0.0, 0.0),
  (0.3, 0.0, 0.0),
  (0.0, 0.25, 0.0),
  (0.0, 0.0, 1.0),
  (0.0, 0.0, 0.6),
  (0.15, 0.0, 1.0),
  (0.3, 0.0, 1.0),
  (0.3, 0.0, 0.85),
  (0.5, 0.0, 0.6),
  (0.5, 0.0, 0.75),
)
"""The commands of the command-response measurement (v_x, v_y, w_z)."""


def command_response(
  commands: tuple[tuple[float, float, float], ...],
  envs_per_command: int,
  seconds: float,
  warm: float = 2.0,
) -> list[dict]:
  """How the prior tracks constant commands on mjlab's G1 flat plane (feet at
  protocol v2's friction): per command, from standing, the achieved forward and
  lateral speed (yaw frame) and yaw rate over ``seconds`` after ``warm`` seconds,
  their ratios to the command, the lag (time until the speed along the command's
  main axis first reaches 63 % of its steady value) [s], and the falls. Means over
  the envs that did not fall."""
  import math

  import torch
  from mjlab.envs import ManagerBasedRlEnv
  from mjlab.tasks.velocity.config.g1.env_cfgs import unitree_g1_flat_env_cfg

  from focusnav.locomotion.env_pilot import PriorDriver, yaw_frame_velocity
  from focusnav.protocol import FOOT_FRICTION_RANGE
  from focusnav.tasks.nav.mdp.observations import base_yaw

  k = envs_per_command
  n = k * len(commands)
  cfg = unitree_g1_flat_env_cfg(play=True)
  cfg.scene.num_envs = n
  cfg.sim.backend = "mujoco-c"
  cfg.events["foot_friction"].params["ranges"] = FOOT_FRICTION_RANGE
  env = ManagerBasedRlEnv(cfg, device="cpu")
  try:
    env.reset()
    driver = PriorDriver(env)
    robot = env.scene["robot"]
    cmd = torch.tensor(commands, dtype=torch.float32).repeat_interleave(k, dim=0)
    fell = torch.zeros(n, dtype=torch.bool)
    n_warm = int(round(warm / env.step_dt))
    n_meas = int(round(seconds / env.step_dt))
    body = []  # per step: [B, 3] (v_x, v_y yaw frame, w_z)
    yaw_prev = base_yaw(robot.data.root_link_quat_w).clone()
    yaw_sum = torch.zeros(n)
    for step in range(n_warm + n_meas):
      if step == n_warm:
        start = robot.data.root_link_pos_w[:, :2].clone()
        yaw0 = yaw_sum.clone()
      _, _, terminated, _, _ = env.step(driver.actions(cmd))
      fell |= terminated.cpu()
      d = robot.data
      yaw = base_yaw(d.root_link_quat_w)
      yaw_sum += torch.remainder(yaw - yaw_prev + math.pi, 2 * math.pi) - math.pi
      yaw_prev = yaw.clone()
      body.append(yaw_frame_velocity(d, yaw).cpu())
    hist = torch.stack(body)  # [T, B, 3]
    moved = robot.data.root_link_pos_w[:, :2].cpu() - start.cpu()
    yaw_rate = (yaw_sum - yaw0) / seconds
    steady = hist[n_warm:].mean(dim=0)  # [B, 3]
    rows = []
    for i, command in enumerate(commands):
      ids = torch.arange(i * k, (i + 1) * k)
      up = ids[~fell[ids]]
      axis = max(range(3), key=lambda a: abs(command[a]))
      row = {"command": list(command), "falls": int(fell[ids].sum()), "envs": k}
      if len(up):
        vx, vy = steady[up, 0].mean(), steady[up, 1].mean()
        wz = yaw_rate[up].mean()
        target = 0.63 * steady[up, axis].mean()
        sign = 1.0 if command[axis] >= 0 else -1.0
        reach = (sign * hist[:, up, axis].mean(dim=1) >= sign * target).nonzero()
        achieved = (float(vx), float(vy), float(wz))
        row.update(
          achieved=[round(a, 3) for a in achieved],
          ratio=[
            round(a / c, 3) if abs(c) > 1e-6 else None
            for a, c in zip(achieved, command, strict=True)
          ],
          lag_s=round(float(reach[0, 0]) * env.step_dt, 2) if len(reach) else None,
          planar_speed=round(float(moved[up].norm(dim=-1).mean() / seconds), 3),
        )
      rows.append(row)
    return rows
  finally:
    env.close()


def prior_top_speed(num_envs: int, seconds: float) -> dict:
  """Mean planar speed [m/s] of the prior at (1, 0, 0) on mjlab's G1 flat plane
  (``command_response``), and the falls."""
  row = command_response(((1.0, 0.0, 0.0),), num_envs, seconds)[0]
  return {
    "command": row["command"],
    "mean_m_per_s": row.get("planar_speed"),
    "over": "the envs that did not fall",
    "falls": row["falls"],
    "envs": num_envs,
    "seconds": seconds,
  }


def bench_pilot(cfg: PilotBenchConfig, progress=print) -> dict:
  import torch

  threads = torch.get_num_threads()
  rows = []
  for n in cfg.num_envs:
    progress(f"[bench pilot] {n} envs")
    rows.append(_one(cfg, n))
  result = {
    "task": cfg.task,
    "backend": "mujoco-c",
    "torch_threads": threads,
    "rows": rows,
    "target_share": 0.25,
  }
  if cfg.speed_envs > 0:
    progress("[bench pilot] the prior's response to constant commands")
    rows = command_response(RESPONSE_COMMANDS, cfg.speed_envs, cfg.speed_seconds)
    result["command_response"] = rows
    top = rows[0]
    result["prior_top_speed"] = {
      "command": top["command"],
      "mean_m_per_s": top.get("planar_speed"),
      "falls": top["falls"],
      "envs": cfg.speed_envs,
      "seconds": cfg.speed_seconds,
    }
  return finish(result, cfg.json)
