"""``focusnav deploy`` and ``focusnav sim-robot``: a policy on a G1 over DDS, and the
simulated G1 it can run against.

``run_deploy`` builds the controller (an exported student, or the locomotion prior
at a fixed command), connects ``G1Robot`` (``--robot g1 --interface eth0`` after a
typed confirmation; ``--robot sim-dds`` starts ``focusnav sim-robot`` on ``lo`` as a
child process and stops it by its pid at the end), stands the robot up, runs the
real-time loop with the safety monitor armed and hands the robot over in damping
mode. It writes ``deploy.json`` (the loop's result, the LowCmds written by kind) and,
for ``sim-dds``, the simulated robot's log.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from focusnav.io import write_json

ROBOTS = ("sim-dds", "g1")


@dataclass
class DeployConfig:
  onnx: str | None = None
  """An exported student (``focusnav export``); or leave it out and give ``--prior``."""
  prior: str | None = None
  """Run the locomotion prior (``fastsac`` or ``ppo``) at ``--command`` instead."""
  command: tuple[float, float, float] = (0.0, 0.0, 0.0)
  """The prior's (v_x, v_y, w_z) [m/s, rad/s]; zeros stand. Three numbers."""
  goal: tuple[float, float] = (3.0, 0.0)
  """A student's goal (x, y) in the odometry frame [m]."""
  t_max: float = 20.0
  """A student's time budget [s]."""
  robot: str = "sim-dds"
  """``sim-dds`` (the simulated G1 on ``lo``) or ``g1`` (a robot on ``--interface``)."""
  interface: str = ""
  """The G1's network interface (``eth0``); ``sim-dds`` always uses ``lo``."""
  duration_s: float = 10.0
  """How long the policy runs [s] (a safety stop ends it sooner)."""
  stand_s: float = 2.0
  """The stand-up ramp to the policy's default pose [s]."""
  settle_s: float = 0.2
  """Hold the default pose this long after the ramp [s]. Keep it short: a held pose
  is not balanced (on the simulated G1, off its gantry at the end of the ramp, a
  1 s hold tipped it over, 0.5 s did not); the policy balances."""
  lidar_replay: str | None = None
  """A LiDAR frames file (``focusnav.deploy.sources``) for a student."""
  depth_replay: str | None = None
  """A depth frames file for a student."""
  sim_model: str | None = None
  """``sim-dds``: the simulated robot's model file (``focusnav sim-robot --model``)."""
  yes: bool = False
  """Skip the confirmation prompt of ``--robot g1``."""
  connect_timeout_s: float = 30.0
  """Wait this long for the robot's first LowStates [s]."""
  out: str = "runs/deploy"


@dataclass
class SimRobotConfig:
  duration_s: float = 120.0
  """Run this long [s]."""
  gantry_s: float = 2.5
  """Stay on the gantry until this long after the first stiff command [s]."""
  model: str | None = None
  """A compiled MuJoCo model (.mjb or .xml) of the G1; default: the G1 on flat
  ground (``focusnav.robots.g1.flat_ground_model``)."""
  message_type: str = "hg"
  """``hg``; ``go2`` poses as a robot with other messages (tests)."""
  motors: int = 29
  """Motors reported (fewer poses as a smaller robot; tests)."""
  log: str | None = None
  """JSON lines of the base's state every 0.1 s."""


def run_sim_robot(cfg: SimRobotConfig) -> dict:
  """The simulated G1 on ``lo`` (``focusnav.deploy.dds_bridge.run_bridge``)."""
  import mujoco

  from focusnav.deploy.dds_bridge import BridgeConfig, run_bridge

  model = None
  if cfg.model:
    path = Path(cfg.model)
    if not path.is_file():
      raise FileNotFoundError(f"no model file {path}")
    model = (
      mujoco.MjModel.from_binary_path(str(path))
      if path.suffix == ".mjb"
      else mujoco.MjModel.from_xml_path(str(path))
    )
  bridge = BridgeConfig(
    duration_s=cfg.duration_s, gantry_s=cfg.gantry_s, message_type=cfg.message_type,
    motors=cfg.motors, log=cfg.log,
  )  # fmt: skip
  return run_bridge(bridge, model)


def start_sim_robot(cfg: SimRobotConfig) -> subprocess.Popen:
  """``focusnav sim-robot`` as a child process in its own process group."""
  args = [sys.executable, "-m", "focusnav.cli", "sim-robot",
          "--duration-s", str(cfg.duration_s), "--gantry-s", str(cfg.gantry_s),
          "--message-type", cfg.message_type, "--motors", str(cfg.motors)]  # fmt: skip
  if cfg.model:
    args += ["--model", cfg.model]
  if cfg.log:
    args += ["--log", cfg.log]
  return subprocess.Popen(args, start_new_session=True)


def stop_process(proc: subprocess.Popen, timeout: float = 5.0) -> None:
  """Stop a child started by ``start_sim_robot`` (by its process group id)."""
  if proc.poll() is not None:
    return
  for sig in (signal.SIGTERM, signal.SIGKILL):
    try:
      os.killpg(proc.pid, sig)
    except ProcessLookupError:
      return
    try:
      proc.wait(timeout=timeout)
      return
    except subprocess.TimeoutExpired:
      continue


def _controller(cfg: DeployConfig):
  """(controller, joint names, kp, kd, default pose, period) for the config."""
  if (cfg.onnx is None) == (cfg.prior is None):
    raise ValueError("give exactly one of --onnx (a student) or --prior (fastsac, ppo)")
  if cfg.prior is not None:
    from focusnav.deploy.prior_controller import PriorController

    c = PriorController(command=cfg.command, prior=cfg.prior)
    return c, c.joint_names, c.kp, c.kd, c.default_pose, c.control_dt
  from focusnav.deploy.controller import Controller, Goal

  if not Path(cfg.onnx).is_file():
    raise FileNotFoundError(f"no ONNX file {cfg.onnx}")
  c = Controller(cfg.onnx)
  goal = np.array([cfg.goal[0], cfg.goal[1], 0.0])
  c.reset(Goal(goal, cfg.t_max))
  m = c.meta
  return c, m.joint_names, m.kp, m.kd, m.default_joint_pos, m.control_dt


def _sources(cfg: DeployConfig):
  from focusnav.deploy.sources import ReplayDepth, ReplayLidar

  lidar = ReplayLidar(cfg.lidar_replay) if cfg.lidar_replay else None
  depth = ReplayDepth(cfg.depth_replay) if cfg.depth_replay else None
  if cfg.onnx is not None and (lidar is None or depth is None):
    raise ValueError(
      "a student needs LiDAR and depth frames: give --lidar-replay and "
      "--depth-replay (or plug a driver into G1Robot)"
    )
  return lidar, depth


def _confirm(cfg: DeployConfig, ask: Callable[[str], str]) -> None:
  if cfg.yes:
    return
  what = cfg.onnx or f"the {cfg.prior} prior at command {tuple(cfg.command)}"
  answer = ask(
    f"About to run {what} on the G1 on {cfg.interface} for {cfg.duration_s} s.\n"
    "The robot hangs on its gantry in damping mode, the e-stop is in reach, "
    "the area is clear.\nType 'yes' to go on: "
  )
  if answer.strip().lower() != "yes":
    raise RuntimeError("not confirmed: nothing was sent to the robot")


def plot_robot_log(log: str | Path, png: str | Path, title: str = "") -> Path:
  """The simulated robot's log as a picture: base position, height and tilt over
  time, the gantry and the damping phases shaded."""
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  from focusnav.deploy.dds_bridge import read_log

  rows = read_log(log)
  if not rows:
    raise ValueError(f"{log} holds no samples")
  t = np.array([r["t"] for r in rows])
  fig, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
  axes[0].plot(t, [r["x"] for r in rows], label="x")
  axes[0].plot(t, [r["y"] for r in rows], label="y")
  axes[0].set_ylabel("base position [m]")
  axes[0].legend(loc="upper left")
  axes[1].plot(t, [r["z"] for r in rows], color="C2")
  axes[1].set_ylabel("base height [m]")
  axes[2].plot(t, [r["tilt_deg"] for r in rows], color="C3")
  axes[2].set_ylabel("tilt [deg]")
  axes[2].set_xlabel("simulated time [s]")
  for ax in axes:
    for key, colour, label in (("gantry", "0.85", "on the gantry"),
                               ("damp", "#f4c7c3", "damping mode")):  # fmt: skip
      on = np.array([r["gantry"] if key == "gantry" else r["kp_sum"] == 0
                     for r in rows])  # fmt: skip
      ax.fill_between(t, 0, 1, where=on, color=colour, transform=ax.get_xaxis_transform(),
                      label=label if ax is axes[1] else None, step="mid")  # fmt: skip
  axes[1].legend(loc="lower left")
  fig.suptitle(title or "simulated G1 behind DDS")
  fig.tight_layout()
  png = Path(png)
  png.parent.mkdir(parents=True, exist_ok=True)
  fig.savefig(png, dpi=110)
  plt.close(fig)
  return png


def run_deploy(cfg: DeployConfig, ask: Callable[[str], str] = input) -> dict:
  """Run the policy on the robot (module docstring). Returns the run's record."""
  from focusnav.deploy.g1 import G1Robot
  from focusnav.deploy.loop import run_control_loop
  from focusnav.deploy.unitree import loopback_dds_config

  if cfg.robot not in ROBOTS:
    raise ValueError(f"unknown robot {cfg.robot!r}; valid: {', '.join(ROBOTS)}")
  if cfg.robot == "g1" and not cfg.interface:
    raise ValueError("--robot g1 needs --interface (the robot's network, e.g. eth0)")
  if cfg.robot == "g1" and cfg.interface == "lo":
    raise ValueError("--robot g1 on lo: use --robot sim-dds for the simulated G1")
  controller, names, kp, kd, default, period = _controller(cfg)
  lidar, depth = _sources(cfg)
  out = Path(cfg.out)
  out.mkdir(parents=True, exist_ok=True)
  bridge = None
  if cfg.robot == "sim-dds":
    total = cfg.stand_s + cfg.settle_s + cfg.duration_s + cfg.connect_timeout_s + 5
    log = out / "sim_robot.jsonl"
    log.unlink(missing_ok=True)
    sim = SimRobotConfig(duration_s=total, gantry_s=cfg.stand_s, model=cfg.sim_model,
                         log=str(log))  # fmt: skip
    bridge = start_sim_robot(sim)
    interface, dds = "lo", loopback_dds_config()
  else:
    _confirm(cfg, ask)
    interface, dds = cfg.interface, None
  robot = None
  try:
    robot = G1Robot(names, kp, kd, interface, dds_config=dds, lidar=lidar, depth=depth)
    robot.connect(timeout=cfg.connect_timeout_s)
    print(f"[deploy] connected to the G1 on {interface}; standing up", flush=True)
    robot.stand_up(default, cfg.stand_s, hold_s=cfg.settle_s, period=period)
    print(f"[deploy] running the policy for {cfg.duration_s} s", flush=True)
    result = run_control_loop(robot, controller, period, cfg.duration_s)
  finally:
    if robot is not None:
      robot.stop()
    if bridge is not None:  # the sim first: no LowState arrives while the SDK goes
      stop_process(bridge)
    if robot is not None:
      robot.close()
  record = {
    "config": asdict(cfg),
    "loop": asdict(result),
    "written": dict(Counter(kind for _, kind in robot.written)),
  }
  if bridge is not None:
    what = f"the {cfg.prior} prior at {tuple(cfg.command)}" if cfg.prior else cfg.onnx
    record["figure"] = str(plot_robot_log(log, out / "sim_robot.png", str(what)))
  write_json(record, out / "deploy.json")
  return record
