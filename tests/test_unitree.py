"""The G1 adapter: the LowState / LowCmd mapping by hand, the simulated robot's motor
law, replayed sensor frames, and the controller driving the simulated G1 over DDS on
the loopback interface (each DDS test bounded in time, its processes stopped by id)."""

from __future__ import annotations

import math
import os
import signal
import time
from pathlib import Path

import mujoco
import numpy as np
import pytest

from focusnav.deploy.robot import DepthImage, LidarScan
from focusnav.deploy.unitree import (
  DAMPING_KD,
  G1_MOTORS,
  MOTOR_NAMES,
  MotorMap,
  RobotMismatchError,
  command_from_targets,
  damping_command,
  readings_from_lowstate,
  stand_targets,
)

pytestmark = pytest.mark.xdist_group("dds")
"""One worker runs these: the DDS tests share the loopback domain."""

SHUFFLED = tuple(MOTOR_NAMES[i] for i in np.random.default_rng(3).permutation(29))
"""A policy joint order unlike the motor order (as a trained student's is)."""


def test_motor_map_puts_each_joint_in_its_motor_slot_and_refuses_other_robots():
  mm = MotorMap(["robot/" + n for n in SHUFFLED])
  values = np.arange(29, dtype=float) + 100.0  # policy order
  motors = mm.to_motors(values)
  for k, name in enumerate(SHUFFLED):
    assert motors[MOTOR_NAMES.index(name)] == 100.0 + k
  np.testing.assert_array_equal(mm.to_policy(motors), values)
  # 35 slots as in the message: the ones past 28 are ignored.
  np.testing.assert_array_equal(mm.to_policy(np.r_[motors, np.ones(6)]), values)
  with pytest.raises(RobotMismatchError, match="no motor for: \\['left_hand_joint'\\]"):
    MotorMap([*SHUFFLED[:-1], "left_hand_joint"])
  small = [n for n in MOTOR_NAMES if "wrist_pitch" not in n and "wrist_yaw" not in n]
  with pytest.raises(RobotMismatchError, match="25 joints.*left_wrist_pitch_joint"):
    MotorMap(small)
  with pytest.raises(RobotMismatchError, match="twice"):
    MotorMap([*SHUFFLED[:-1], SHUFFLED[0]])


def test_a_lowstate_becomes_the_policy_readings_by_hand():
  from focusnav.deploy.controller import quat_rotate_inverse

  mm = MotorMap(SHUFFLED)
  q = 0.01 * np.arange(35)  # motor slot i holds 0.01 i rad
  dq = -0.1 * np.arange(35)
  roll = math.radians(30)
  quat = [math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0]  # (w, x, y, z)
  gyro = [0.1, -0.2, 0.3]
  joints, imu = readings_from_lowstate(q, dq, quat, gyro, mm, stamp=7.5)
  for k, name in enumerate(SHUFFLED):
    i = MOTOR_NAMES.index(name)
    assert joints.position[k] == pytest.approx(0.01 * i)
    assert joints.velocity[k] == pytest.approx(-0.1 * i)
  assert joints.stamp == imu.stamp == 7.5
  np.testing.assert_allclose(imu.angular_velocity, gyro)  # rad/s, pelvis frame
  # Rolled 30 deg about x: gravity in the pelvis frame is (0, -sin 30, -cos 30).
  g = quat_rotate_inverse(imu.orientation, np.array([0.0, 0.0, -1.0]))
  np.testing.assert_allclose(g, [0.0, -0.5, -math.sqrt(3) / 2], atol=1e-12)
  with pytest.raises(RobotMismatchError, match="not a rotation"):
    readings_from_lowstate(q, dq, [0, 0, 0, 0], gyro, mm, 0.0)


def test_lowcmd_fields_from_an_action_by_hand():
  from focusnav.deploy.g1 import write_command

  mm = MotorMap(SHUFFLED)
  rng = np.random.default_rng(0)
  action = rng.normal(size=29)
  scale, offset = 0.25, rng.normal(size=29)  # target = action x scale + offset
  kp, kd = rng.uniform(10, 100, 29), rng.uniform(1, 5, 29)
  cmd = command_from_targets(action * scale + offset, kp, kd, mm)
  for k, name in enumerate(SHUFFLED):
    i = MOTOR_NAMES.index(name)
    assert cmd.q[i] == pytest.approx(action[k] * 0.25 + offset[k])
    assert (cmd.kp[i], cmd.kd[i]) == (pytest.approx(kp[k]), pytest.approx(kd[k]))
  assert not cmd.dq.any() and not cmd.tau.any() and not cmd.damping

  class Sdk:  # what the SDK's MotorCommand receives
    def create_zero_command(self):
      return type("Cmd", (), {})()

    def write_low_command(self, c):
      self.sent = c

  sdk = Sdk()
  write_command(sdk, cmd)
  assert sdk.sent.q_target == cmd.q.tolist() and sdk.sent.kd == cmd.kd.tolist()
  assert len(sdk.sent.kp) == 29 and sdk.sent.tau_ff == [0.0] * 29
  damp = damping_command(np.arange(35) * 0.1)
  assert damp.damping and (damp.kd == DAMPING_KD).all()
  np.testing.assert_allclose(damp.q, np.arange(29) * 0.1)  # held where they are
  with pytest.raises(ValueError, match="non-finite"):
    command_from_targets(np.full(29, np.nan), kp, kd, mm)
  np.testing.assert_allclose(stand_targets([0.0], [1.0], 0.5, 2.0), [0.25])
  np.testing.assert_allclose(stand_targets([0.0], [1.0], 3.0, 2.0), [1.0])


@pytest.fixture(scope="module")
def g1_model(tmp_path_factory):
  """The G1 on flat ground, compiled once, and as a binary file (fast to load in the
  simulated robot's process)."""
  from focusnav.robots.g1 import flat_ground_model

  model = flat_ground_model()
  path = tmp_path_factory.mktemp("g1") / "g1_flat.mjb"
  mujoco.mj_saveModel(model, str(path), None)
  return model, str(path)


def test_the_motor_table_is_the_training_models(g1_model):
  model, _ = g1_model
  for spec in G1_MOTORS:
    j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, spec.name)
    a = int(np.flatnonzero(model.actuator_trnid[:, 0] == j)[0])
    assert model.jnt_range[j] == pytest.approx([spec.lower, spec.upper], abs=1e-4)
    assert model.actuator_forcerange[a, 1] == pytest.approx(spec.effort)


def test_the_plant_runs_the_motor_law_and_the_gantry_holds_the_base(g1_model):
  from focusnav.deploy.sim_g1 import MotorPlant
  from focusnav.deploy.unitree import MotorCommandArrays

  plant = MotorPlant(g1_model[0])
  q = plant.joint_positions()
  z = np.zeros(29)
  dq = plant.data.qvel[plant.dadr].copy()
  plant.set_command(MotorCommandArrays(q + 0.1, z, np.full(29, 10.0), np.ones(29), z))
  np.testing.assert_allclose(plant.torques(), 10 * 0.1 - dq)  # kp dq_err + kd (0 - dq)
  stiff = MotorCommandArrays(q + 0.1, z, np.full(29, 1e4), z, z + 1.0)
  plant.set_command(stiff)  # clipped to each motor's torque limit
  np.testing.assert_allclose(plant.torques(), [m.effort for m in G1_MOTORS])
  plant.reset()
  plant.hold(True)
  start = plant.base_pose()[0]
  for _ in range(100):  # limp on the gantry: the base stays, the joints fall
    plant.step()
  np.testing.assert_allclose(plant.base_pose()[0], start)
  assert np.abs(plant.joint_positions() - q).max() > 0.01
  plant.hold(False)
  for _ in range(100):
    plant.step()
  assert plant.base_pose()[0][2] < start[2] - 0.05


def test_replayed_frames_come_on_the_adapters_clock(tmp_path):
  from focusnav.deploy.sources import ReplayDepth, ReplayLidar, write_frames

  eye = np.eye(3)
  scans = [LidarScan(np.full((k + 1, 3), float(k)), 10.0 + 0.1 * k, np.ones(3) * k, eye)
           for k in range(3)]  # fmt: skip
  path = write_frames(tmp_path / "lidar.npz", scans)
  replay = ReplayLidar(path)
  first = replay.latest(now=100.0)  # the replay starts at the first call
  assert first.stamp == 100.0 and first.points.shape == (1, 3)
  mid = replay.latest(now=100.15)
  assert mid.stamp == pytest.approx(100.1) and (mid.points == 1.0).all()
  np.testing.assert_array_equal(mid.sensor_pos, [1.0, 1.0, 1.0])
  last = replay.latest(now=105.0)  # stays on the last frame, which goes stale
  assert last.stamp == pytest.approx(100.2) and last.points.shape == (3, 3)
  images = [DepthImage(np.full((2, 3), 1.5), 0.0, np.zeros(3), eye)]
  depth_path = write_frames(tmp_path / "depth.npz", images)
  assert ReplayDepth(depth_path).latest(3.0).depth.shape == (2, 3)
  with pytest.raises(ValueError, match="holds depth frames, not lidar"):
    ReplayLidar(depth_path)
  (tmp_path / "bad.npz").write_bytes(b"not a zip")
  with pytest.raises(ValueError, match="not a frames file"):
    ReplayLidar(tmp_path / "bad.npz")


# -- over DDS on lo --------------------------------------------------------------


def _wait_for_log(path: Path, proc, timeout: float = 60.0) -> None:
  """Until the simulated robot has written its first log line (it is publishing)."""
  end = time.monotonic() + timeout
  while time.monotonic() < end:
    if path.is_file() and path.read_text().strip():
      return
    assert proc.poll() is None, "the simulated robot exited"
    time.sleep(0.1)
  raise TimeoutError("the simulated robot did not start")


@pytest.mark.slow  # two processes talking DDS for about 15 s
def test_the_prior_walks_the_simulated_g1_over_dds_and_a_dead_robot_stops_the_loop(
  g1_model, tmp_path
):
  from focusnav.deploy.dds_bridge import read_log
  from focusnav.deploy.g1 import G1Robot
  from focusnav.deploy.loop import run_control_loop
  from focusnav.deploy.prior_controller import PriorController
  from focusnav.deploy.unitree import loopback_dds_config
  from focusnav.workflows.deploy import SimRobotConfig, start_sim_robot, stop_process

  log = tmp_path / "robot.jsonl"
  proc = start_sim_robot(SimRobotConfig(60.0, 1.5, model=g1_model[1], log=str(log)))
  try:
    pc = PriorController(command=(0.4, 0.0, 0.0))
    robot = G1Robot(pc.joint_names, pc.kp, pc.kd, "lo", loopback_dds_config())
    robot.connect(timeout=60.0)
    assert robot.written == [(robot.written[0][0], "damping")]
    robot.stand_up(pc.default_pose, 1.5, hold_s=0.5)
    x0 = robot.odometry().position[0]
    walk = run_control_loop(robot, pc, pc.control_dt, 5.0, hand_over=False)
    assert walk.stop_reason is None and walk.steps == 250
    x1 = robot.odometry().position[0]
    rows = [r for r in read_log(log) if not r["gantry"]]
    assert len(rows) >= 50
    assert min(r["z"] for r in rows) > 0.6  # it stays up
    assert max(r["tilt_deg"] for r in rows) < 20
    assert x1 - x0 > 1.0  # 0.4 m/s for 5 s
    # Kill the robot mid-walk: the watchdog stops the loop within its limit.
    killed = {}

    def kill(step):
      if step == 25:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        killed["t"] = robot.now()

    dead = run_control_loop(robot, pc, pc.control_dt, 5.0, on_step=kill)
    assert "stale joints reading" in dead.stop_reason
    limit = pc.safety.max_age["joints"]
    assert dead.stop_time - killed["t"] <= limit + 2 * pc.control_dt
    assert dead.handover == "robot not heard: nothing written"
    assert max(t for t, _ in robot.written) < dead.stop_time  # nothing after the stop
    with pytest.raises(RuntimeError, match="writes nothing more"):
      robot.write_joint_targets(pc.default_pose)
    robot.close()
  finally:
    stop_process(proc)


@pytest.mark.slow  # two simulated robots of the wrong kind, a few seconds each
@pytest.mark.parametrize(
  ("kind", "motors", "message"),
  [("go2", 12, "no unitree_hg LowState"), ("hg", 23, "right_shoulder_roll_joint")],
)
def test_another_robot_is_refused_by_name(g1_model, tmp_path, kind, motors, message):
  from focusnav.deploy.g1 import G1Robot
  from focusnav.deploy.unitree import loopback_dds_config
  from focusnav.workflows.deploy import SimRobotConfig, start_sim_robot, stop_process

  log = tmp_path / "robot.jsonl"
  cfg = SimRobotConfig(30.0, model=g1_model[1], message_type=kind, motors=motors,
                       log=str(log))  # fmt: skip
  proc = start_sim_robot(cfg)
  try:
    _wait_for_log(log, proc)
    robot = G1Robot(MOTOR_NAMES, np.ones(29), np.ones(29), "lo", loopback_dds_config())
    with pytest.raises(RobotMismatchError, match=message):
      robot.connect(timeout=1.5)
    assert robot.written == []  # nothing was sent to it
    robot.close()
  finally:
    stop_process(proc)


@pytest.mark.slow  # the deploy verb against the simulated G1, about 10 s
def test_deploy_runs_the_prior_on_the_simulated_g1(g1_model, tmp_path, capsys):
  from focusnav.cli import main

  out = tmp_path / "deploy"
  main(["deploy", "--prior", "fastsac", "--command", "0.3", "0", "0", "--robot",
        "sim-dds", "--duration-s", "2", "--stand-s", "1.5", "--settle-s", "0.5",
        "--sim-model", g1_model[1], "--out", str(out)])  # fmt: skip
  text = capsys.readouterr().out
  assert "100 steps" in text and "duration reached" in text, text
  import json

  record = json.loads((out / "deploy.json").read_text())
  assert record["loop"]["stop_reason"] is None
  assert record["written"]["policy"] == 100 and record["written"]["damping"] >= 1
  assert record["loop"]["handover"] == "damping mode"
  with pytest.raises(SystemExit):
    main(["deploy", "--prior", "fastsac", "--robot", "g1"])  # no interface
  assert "needs --interface" in capsys.readouterr().out


@pytest.mark.slow  # builds the student env once for its deploy metadata, then DDS
def test_a_student_runs_over_dds_on_replayed_frames(g1_model, tmp_path, focusnav_onnx):
  """The student's path through the adapter: LowState and odometry over DDS, LiDAR
  and depth from replayed frames, LowCmds back; the robot hangs on its gantry (an
  untrained student does not balance)."""
  import shutil

  import torch

  from focusnav.deploy.controller import Controller, Goal
  from focusnav.deploy.dds_bridge import read_log
  from focusnav.deploy.g1 import G1Robot
  from focusnav.deploy.loop import run_control_loop
  from focusnav.deploy.metadata import metadata_from_env, write_metadata
  from focusnav.deploy.sources import ReplayDepth, ReplayLidar, write_frames
  from focusnav.deploy.unitree import loopback_dds_config
  from focusnav.workflows.common import build_env
  from focusnav.workflows.deploy import SimRobotConfig, start_sim_robot, stop_process
  from tests.conftest import known_scene_cfg

  cfg = known_scene_cfg(num_envs=1, num_obstacles=1, student=True)
  cfg.sim.backend = "mujoco-c"
  env = build_env(cfg, "cpu")
  onnx_path = tmp_path / "s.onnx"
  shutil.copy(focusnav_onnx[2], onnx_path)
  with torch.inference_mode():
    env.reset()
    meta = metadata_from_env(env.unwrapped, "FocusNav-Student-Rough-Unitree-G1")
  env.close()
  write_metadata(onnx_path, meta)
  rng = np.random.default_rng(0)
  eye, up = np.eye(3), np.array([0.0, 0.0, 1.2])
  scans = [LidarScan(rng.uniform(-3, 3, (400, 3)), 0.1 * k, up, eye) for k in range(40)]
  h, w = meta.depth["height"], meta.depth["width"]
  image = np.zeros((h, w))
  image[h // 2 :, :] = 2.0  # the lower half sees something 2 m away
  images = [DepthImage(image, k / 30, up, eye) for k in range(120)]
  lidar = ReplayLidar(write_frames(tmp_path / "lidar.npz", scans))
  depth = ReplayDepth(write_frames(tmp_path / "depth.npz", images))
  log = tmp_path / "robot.jsonl"
  proc = start_sim_robot(SimRobotConfig(60.0, 60.0, model=g1_model[1], log=str(log)))
  try:
    # The watchdog's limits x4: this checks the student's data path, and the suite's
    # other worker can delay a 50 Hz reading past 50 ms on a 2-core machine (the
    # watchdog itself is tested on a dead robot above).
    from focusnav.deploy.safety import _DEFAULT_AGE, SafetyCfg

    relaxed = SafetyCfg(max_age_s={k: 4 * v for k, v in _DEFAULT_AGE.items()})
    controller = Controller(onnx_path, safety=relaxed, threads=1)
    controller.reset(Goal(np.array([3.0, 4.0, 0.0]), 20.0))
    robot = G1Robot(meta.joint_names, meta.kp, meta.kd, "lo", loopback_dds_config(),
                    lidar=lidar, depth=depth)  # fmt: skip
    robot.connect(timeout=60.0)
    result = run_control_loop(robot, controller, meta.control_dt, 1.0)
    assert result.stop_reason is None and result.steps == 50
    assert sum(kind == "policy" for _, kind in robot.written) == 50
    # c_t from the odometry over DDS: the base hangs at the origin facing +x.
    feeds = controller.last_inputs
    t_left = 20.0 - 49 * meta.control_dt
    want = controller._term("command", [3.0, 4.0, math.atan2(4.0, 3.0), t_left])
    np.testing.assert_allclose(feeds["command"][0], want, atol=2e-3)
    kept = feeds["mask"][0]
    assert set(np.unique(feeds["source"][0][kept])) == {0, 1}  # LiDAR and depth
    rows = read_log(log)
    assert all(r["gantry"] for r in rows)
    assert any(r["kp_sum"] > 0 for r in rows)  # the policy's gains arrived
    assert rows[-1]["kp_sum"] == 0  # and then the damping hand-over
  finally:
    stop_process(proc)  # the sim first: no LowState arrives while the SDK goes
    if "robot" in locals():
      robot.close()


def test_deploy_to_a_robot_asks_first_and_sends_nothing_unless_told_yes(tmp_path):
  from focusnav.workflows.deploy import DeployConfig, run_deploy

  asked = []

  def ask(prompt):
    asked.append(prompt)
    return "no"

  cfg = DeployConfig(prior="fastsac", robot="g1", interface="eth0", out=str(tmp_path))
  with pytest.raises(RuntimeError, match="not confirmed: nothing was sent"):
    run_deploy(cfg, ask=ask)
  assert "eth0" in asked[0] and "e-stop" in asked[0]
  with pytest.raises(ValueError, match="use --robot sim-dds"):
    run_deploy(DeployConfig(prior="fastsac", robot="g1", interface="lo"), ask=ask)
  with pytest.raises(ValueError, match="exactly one of --onnx"):
    run_deploy(DeployConfig(robot="sim-dds"), ask=ask)
  with pytest.raises(ValueError, match="outside the prior's range"):
    run_deploy(DeployConfig(prior="fastsac", command=(9.0, 0.0, 0.0)), ask=ask)
  with pytest.raises(ValueError, match="unknown robot 'h1'"):
    run_deploy(DeployConfig(prior="fastsac", robot="h1"), ask=ask)


def test_non_finite_readings_from_the_robot_are_a_safety_stop():
  from types import SimpleNamespace

  from focusnav.deploy.g1 import G1Robot
  from focusnav.deploy.safety import SafetyStop
  from focusnav.deploy.unitree import loopback_dds_config

  robot = G1Robot(MOTOR_NAMES, np.ones(29), np.ones(29), "lo", loopback_dds_config())
  state = SimpleNamespace(
    tick=0,
    motor=SimpleNamespace(q=[math.nan] * 29, dq=[0.0] * 29, tau_est=[0.0] * 29),
    imu=SimpleNamespace(quat=[1.0, 0, 0, 0], omega=[0.0] * 3, accel=[0.0] * 3),
  )
  robot.sdk = SimpleNamespace(read_low_state=lambda: state)
  with pytest.raises(SafetyStop, match="non-finite"):
    robot.joint_state()
  robot.close()
