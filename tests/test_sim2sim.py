"""The sim2sim runtime against the training simulator: the same physics from the same
state and actions, the same cloud and observations at the same pose, the ONNX policy
in the controller loop equal to torch, the loop's safety stops, and the episode
metrics on scripted episodes."""

from __future__ import annotations

import json
import math
import shutil

import mujoco
import numpy as np
import pytest
import torch

from focusnav.deploy.controller import Controller, Goal, command_from_goal
from focusnav.deploy.episode_metrics import EpisodeMeter
from focusnav.deploy.metadata import metadata_from_env, write_metadata
from focusnav.deploy.safety import SafetyStop, tilt_deg
from focusnav.deploy.scene import load_scene, read_scene_info, write_scene
from focusnav.deploy.sim2sim import SimRobot
from focusnav.planning import geodesic_distance
from tests.conftest import known_scene_cfg

TASK = "FocusNav-Student-Rough-Unitree-G1"


@pytest.fixture(scope="module")
def world(tmp_path_factory, focusnav_onnx):
  """The known scene as a student env (exact sensors, one moving obstacle, C
  backend), its exported scene and the session's student with this env's metadata."""
  from focusnav.workflows.common import build_env
  from focusnav.workflows.sim2sim import model_bytes, record_episode, scene_info

  cfg = known_scene_cfg(num_envs=1, num_obstacles=1, student=True)
  cfg.sim.backend = "mujoco-c"
  env = build_env(cfg, "cpu")
  base = env.unwrapped
  folder = tmp_path_factory.mktemp("sim2sim")
  onnx_path = folder / "s.onnx"
  shutil.copy(focusnav_onnx[2], onnx_path)
  with torch.inference_mode():
    env.reset()
    write_metadata(onnx_path, metadata_from_env(base, TASK))
    ep, field = record_episode(base, 0, 0, (0, 0))
  info = scene_info(base, "known", 0, [ep])
  scene = write_scene(folder / "scene", model_bytes(base.sim), info, [field])
  yield env, scene, onnx_path
  env.close()


def _fresh(env):
  """Reset the env with its LiDAR schedule restarted (frame 0 at the reset)."""
  from focusnav.workflows.sim2sim import record_episode

  base = env.unwrapped
  for name in ("lidar", "depth"):
    base.scene[name].reseed(0)
  obs, _ = env.reset()
  ep, _ = record_episode(base, 0, 0, (0, 0))
  return obs, ep


def _robot(scene, onnx_path, ep):
  from focusnav.deploy.metadata import read_metadata

  model, info, fields = load_scene(scene)
  info.episodes = [ep]
  robot = SimRobot(model, info, read_metadata(onnx_path), {0: fields[0]})
  robot.start_episode(ep)
  return robot


def _controller_on_a_fresh_episode(world):
  """(training observation, episode, runtime robot, controller) at a fresh reset."""
  env, scene, onnx_path = world
  with torch.inference_mode():
    obs, ep = _fresh(env)
  robot = _robot(scene, onnx_path, ep)
  controller = Controller(onnx_path)
  controller.reset(Goal(np.asarray(ep.goal), ep.t_max))
  return obs, ep, robot, controller


def _ten_steps(env, robot, ep) -> float:
  """The same 10 random actions in the training env and the runtime (from the same
  state); the largest joint-position difference [rad] over the steps."""
  base = env.unwrapped
  np.testing.assert_allclose(robot.data.qpos, base.sim.data.qpos[0].numpy(), atol=1e-6)
  term = base.action_manager.get_term("joint_pos")
  ids = term.target_ids
  scale, offset = term.scale.reshape(-1).numpy(), term.offset.reshape(-1).numpy()
  gen = torch.Generator().manual_seed(3)
  worst = 0.0
  for _ in range(10):
    a = 0.5 * torch.randn(1, 29, generator=gen)
    env.step(a)
    robot.write_joint_targets(a[0].numpy() * scale + offset)
    robot.step()
    train = base.scene["robot"].data.joint_pos[0, ids].numpy()
    worst = max(worst, float(np.abs(robot.joint_state().position - train).max()))
  # The robot moved: the comparison is not of two standing robots.
  assert np.abs(robot.joint_state().position - ep.qpos[7:36]).max() > 0.05
  return worst


@pytest.mark.slow  # builds the student's world
def test_sim2sim_reproduces_the_training_physics_for_ten_steps(world):
  env, scene, onnx_path = world
  with torch.inference_mode():
    _, ep = _fresh(env)
    robot = _robot(scene, onnx_path, ep)
    assert _ten_steps(env, robot, ep) < 1e-3


@pytest.mark.slow  # builds the known scene on MuJoCo Warp
def test_sim2sim_reproduces_mujoco_warp_for_ten_steps(tmp_path):
  """The training simulator of a GPU run (MuJoCo Warp, here on the CPU)."""
  from focusnav.workflows.common import build_env
  from focusnav.workflows.sim2sim import model_bytes, record_episode, scene_info

  cfg = known_scene_cfg(num_envs=1, num_obstacles=1, student=True)
  cfg.sim.backend = "warp"
  env = build_env(cfg, "cpu")
  try:
    base = env.unwrapped
    with torch.inference_mode():
      env.reset()
      meta = metadata_from_env(base, TASK)
      ep, field = record_episode(base, 0, 0, (0, 0))
      info = scene_info(base, "known", 0, [ep])
      path = write_scene(tmp_path / "scene", model_bytes(base.sim), info, [field])
      model, info, fields = load_scene(path)
      robot = SimRobot(model, info, meta, fields)
      robot.start_episode(ep)
      assert _ten_steps(env, robot, ep) < 1e-3
  finally:
    env.close()


@pytest.mark.slow  # builds the student's world
def test_runtime_cloud_and_inputs_equal_the_training_observation(world):
  from focusnav.cloud_layout import unpack_cloud
  from focusnav.tasks.nav.env_cfgs import PROPRIO_TERMS

  obs, _, robot, controller = _controller_on_a_fresh_episode(world)
  got = controller.inputs(robot)
  student = obs["student"]
  points, mask, source = (t[0].numpy() for t in unpack_cloud(student["cloud"]))
  proprio = torch.cat([student[k] for k in PROPRIO_TERMS], dim=-1)[0].numpy()
  np.testing.assert_allclose(got["proprio"][0], proprio, atol=1e-4)
  np.testing.assert_allclose(
    got["command"][0], student["command"][0].numpy(), atol=1e-4
  )
  # Depth pixels keep their order: compare them one by one.
  n_l = controller.lidar_max_points
  d_mask, d_got = mask[n_l:], got["mask"][0, n_l:]
  assert d_mask.sum() > 100 and (d_mask == d_got).mean() > 0.999
  both = d_mask & d_got
  np.testing.assert_allclose(
    got["points"][0, n_l:][both], points[n_l:][both], atol=1e-4
  )
  # LiDAR voxels: the same set of centroids (a return on a voxel boundary may go
  # either way in float32).
  ours = got["points"][0, :n_l][got["mask"][0, :n_l]]
  theirs = points[:n_l][mask[:n_l]]
  assert len(theirs) > 100 and abs(len(ours) - len(theirs)) <= 0.01 * len(theirs)
  gap = np.linalg.norm(ours[:, None] - theirs[None], axis=-1).min(axis=1)
  assert (gap < 1e-4).mean() > 0.99
  assert (got["source"][0] == source).all()
  # The scene's pillar and step are in the cloud: it sees more than flat ground.
  assert (ours[:, 2] > -0.3).sum() > 20


@pytest.mark.slow  # builds the student's world
def test_onnx_in_the_loop_equals_torch_and_the_loop_stops_safely(world, focusnav_onnx):
  from focusnav.models.checkpoint import load_student
  from focusnav.models.policy import StudentInput

  _, _, robot, controller = _controller_on_a_fresh_episode(world)
  policy = load_student(focusnav_onnx[1]).eval()  # the same weights, not the object
  hidden = None
  worst = 0.0
  for _ in range(6):
    targets = controller.step(robot)
    f = controller.last_inputs
    with torch.no_grad():
      inp = StudentInput(*(torch.as_tensor(f[k]) for k in
                           ("points", "mask", "source", "proprio", "command")))  # fmt: skip
      out = policy(inp, hidden)
    hidden = out.hidden
    worst = max(
      worst,
      float(np.abs(controller.last_outputs["actions"] - out.actions.numpy()).max()),
    )
    np.testing.assert_allclose(controller.hidden, out.hidden.numpy(), atol=1e-4)
    assert (targets >= robot.joint_lower - 1e-9).all()
    robot.step()
  assert worst <= 1e-4
  # A stale LiDAR frame, then a fallen robot, stop the loop before anything is written.
  ctrl_before = robot.data.ctrl.copy()
  robot._lidar_scan.stamp -= 1.0
  with pytest.raises(SafetyStop, match="stale lidar"):
    controller.step(robot)
  robot.sense(force=True)
  q = robot._free_q
  robot.data.qpos[q + 3 : q + 7] = (math.cos(math.pi / 4), math.sin(math.pi / 4), 0, 0)
  with pytest.raises(SafetyStop, match="fall"):
    controller.step(robot)
  np.testing.assert_array_equal(robot.data.ctrl, ctrl_before)


def test_command_from_a_goal_in_the_odometry_frame():
  # Base at (1, 1) facing +y (yaw 90 deg); goal at (1, 3): 2 m straight ahead.
  quat = np.array([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)])
  c = command_from_goal(np.array([1.0, 3.0, 0.0]), np.array([1.0, 1.0, 0.8]), quat, 4.0)
  np.testing.assert_allclose(c, [2.0, 0.0, 0.0, 4.0], atol=1e-6)
  # Goal to the robot's right (world (3, 1)): p_y = -2, bearing -90 deg; time clipped.
  c = command_from_goal(np.array([3.0, 1.0, 0.0]), np.array([1.0, 1.0, 0.8]), quat, -1)
  np.testing.assert_allclose(c, [0.0, -2.0, -math.pi / 2, 0.0], atol=1e-6)


def _open_tile_meter(goal=(2.0, 0.0)):
  """A 10 m tile without obstacles, 0.1 m cells, the goal 2 m ahead of the centre."""
  m = 100
  blocked = torch.zeros(1, m, m, dtype=torch.bool)
  g = torch.tensor([[int((goal[0] + 5) / 0.1), int((goal[1] + 5) / 0.1)]])
  field = geodesic_distance(blocked, g, 0.1)[0].numpy()
  return EpisodeMeter(goal, (0.0, 0.0), field, 2.0, 0.02, 0.3, 5.0, 0.1, 0.3)


def test_episode_metrics_of_scripted_episodes():
  upright, still = np.array([0.0, 0.0, -1.0]), np.zeros(3)
  # Walks half way, then the episode times out: traverse 0.5, no success.
  meter = _open_tile_meter()
  for x in np.linspace(0.0, 1.0, 50):
    meter.add((x, 0.0), upright, still, False)
  r = meter.finish(failed=False)
  assert r["success"] == 0 and r["traverse_rate"] == pytest.approx(0.5, abs=0.03)
  # 50 states added, the time-out's last one among them: 50 steps.
  assert r["stability"] == pytest.approx(1.0) and r["duration_s"] == pytest.approx(1.0)
  # Reaches the goal at the 4th step, touching an obstacle twice (two onsets), then
  # touches again after arrival (ignored: final at arrival): success, traverse 1,
  # collision frequency 100 * 2 / (4 * 0.02 s) = 2500 (the arrival step was seen).
  meter = _open_tile_meter()
  for x, touch in ((0.5, True), (1.0, True), (1.5, False), (1.9, True), (2.0, False)):
    meter.add((x, 0.0), upright, still, touch)
  meter.add((2.0, 0.0), upright, still, True)
  r = meter.finish(failed=True)  # a fall after arrival is still a success
  assert r["success"] == 1 and r["traverse_rate"] == 1.0
  assert r["success_collision_free"] == 0
  assert r["collisions"] == 2
  assert r["duration_s"] == pytest.approx(4 * 0.02)
  assert r["collision_frequency"] == pytest.approx(2500.0)
  # A fall 0.4 m short of the goal is no success; S_m of a 15 deg tilt is 0.5.
  meter = _open_tile_meter()
  tilt = math.radians(15.0)
  meter.add((1.6, 0.0), np.array([math.sin(tilt), 0.0, -math.cos(tilt)]), still, False)
  r = meter.finish(failed=True)
  assert r["success"] == 0 and r["failed"] == 1.0
  assert r["traverse_rate"] == pytest.approx(0.8, abs=0.03)
  assert r["stability"] == pytest.approx(0.5, abs=1e-4)
  # A fall's last state at the goal counts for the position, not as an arrival; the
  # duration is the steps run (a NaN's step ran but added no state).
  meter = _open_tile_meter()
  meter.add((1.0, 0.0), upright, still, False)
  meter.add((2.0, 0.0), upright, still, False, can_arrive=False)
  r = meter.finish(failed=True, steps_run=3)
  assert (
    r["success"] == 0
    and r["failed"] == 1.0
    and r["traverse_rate"] == pytest.approx(1.0, abs=0.05)
  )
  assert r["duration_s"] == pytest.approx(3 * 0.02)


def test_scene_files_round_trip_and_refuse_other_formats(tmp_path):
  from focusnav.deploy.scene import INFO_FILE, ObstacleTrack, SceneEpisode, SceneInfo

  model = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
  buf = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
  mujoco.mj_saveModel(model, None, buf)
  track = ObstacleTrack("o/body", [0, 0], [1, 0], 0.5, 0.0, 0.0, [[0, 0]])
  ep = SceneEpisode(3, 7, [0, 1], [0, 0, 0], [0.0], [], [1, 2, 0], 5.0, 2.2, 2.5,
                    obstacles=[track])  # fmt: skip
  info = SceneInfo(
    "t", "flat-static", 0, 0.02, 0.3, 1.0, 0.1, 5.0, 0.3, ["pelvis"], [ep]
  )
  path = write_scene(tmp_path / "scene", buf.tobytes(), info, [np.ones((4, 4))])
  _, back, fields = load_scene(path)
  assert back == info and fields[3].shape == (4, 4)
  (path / INFO_FILE).write_text(
    (path / INFO_FILE).read_text().replace('"format": 1', '"format": 9')
  )
  with pytest.raises(ValueError, match="scene format 9"):
    read_scene_info(path)
  with pytest.raises(FileNotFoundError, match="no scene"):
    read_scene_info(tmp_path / "nothing")


@pytest.mark.slow  # builds the student's world
def test_sim2sim_cli_prints_the_metrics_and_writes_records_and_a_video(
  world, tmp_path, capsys
):
  from focusnav.cli import main

  _, scene, onnx_path = world
  out = tmp_path / "run"
  main(["sim2sim", "--onnx", str(onnx_path), "--scene", str(scene), "--episodes", "1",
        "--max-steps", "4", "--out", str(out), "--video", str(out / "v.mp4")])  # fmt: skip
  text = capsys.readouterr().out
  assert "| traverse_rate |" in text and "real-time factor" in text
  (record,) = [json.loads(x) for x in (out / "episodes.jsonl").open()]
  assert record["steps"] == 4 and record["end"] == "max_steps"
  assert 0.0 < record["stability"] <= 1.0
  summary = json.loads((out / "summary.json").read_text())
  assert summary["sim2sim"]["stability"] == record["stability"]
  assert (out / "v.mp4").stat().st_size > 1000  # two frames
  with pytest.raises(SystemExit) as exc:
    main(["sim2sim", "--onnx", str(tmp_path / "none.onnx")])
  assert exc.value.code == 1


@pytest.mark.slow  # exports a scenario and runs it in both simulators
def test_compare_with_the_training_simulator_on_one_env_agrees(world, focusnav_onnx):
  """One episode with one env on each side, where the sensor frames also fall on
  the same steps: the exported scene and the runtime give the training simulator's
  metrics (the clip off, as training has none)."""
  from focusnav.workflows.sim2sim import Sim2SimConfig, run_sim2sim

  _, scene, onnx_path = world
  out = scene.parent / "compare"
  summary = run_sim2sim(
    Sim2SimConfig(
      onnx=str(onnx_path),
      scenario="flat-static",
      episodes=1,
      num_rows=1,
      goal_distance=(1.0, 1.2),
      out=str(out),
      compare=str(focusnav_onnx[1]),
      clip_targets=False,
    )
  )
  (episode,) = summary["episodes"]
  assert episode["training"]["duration_s"] == pytest.approx(
    episode["sim2sim"]["duration_s"]
  )
  assert episode["sim2sim"]["duration_s"] > 0.5  # a trajectory worth comparing
  for metric, gap in summary["gap"].items():
    assert abs(gap) < 1e-4, (metric, summary)
  assert summary["training"]["stability"] > 0.1
  assert (out / "scene" / "scene.mjb").is_file()


def test_the_locomotion_prior_runs_in_the_plain_mujoco_runtime(world):
  """``LocoPrior`` (no mjlab) on ``SimRobot``: standing, then turning in place at
  0.8 rad/s for 3 s, the robot stays up and turns (the observation's frames, joint
  order and units are the runtime's)."""
  from focusnav.deploy.controller import quat_rotate_inverse
  from focusnav.locomotion.env_pilot import yaw_of
  from focusnav.locomotion.prior import LocoPrior

  _, scene, onnx_path = world
  _, info, _ = load_scene(scene)
  robot = _robot(scene, onnx_path, info.episodes[0])
  prior = LocoPrior(1)
  yaw0 = float(yaw_of(torch.as_tensor(robot.imu().orientation)[None])[0])
  turned = 0.0
  for k in range(200):
    cmd = torch.tensor([[0.0, 0.0, 0.0 if k < 50 else 0.8]])
    js, imu = robot.joint_state(), robot.imu()
    gravity = quat_rotate_inverse(imu.orientation, np.array([0.0, 0.0, -1.0]))
    target = prior.act(
      cmd,
      torch.as_tensor(imu.angular_velocity, dtype=torch.float32)[None],
      torch.as_tensor(gravity, dtype=torch.float32)[None],
      torch.as_tensor(js.position, dtype=torch.float32)[None],
      torch.as_tensor(js.velocity, dtype=torch.float32)[None],
    )
    robot.write_joint_targets(target[0].numpy().astype(np.float64))
    robot.step()
    assert tilt_deg(robot.imu().orientation) < 30.0, k
    yaw = float(yaw_of(torch.as_tensor(robot.imu().orientation)[None])[0])
    turned += math.remainder(yaw - yaw0, 2 * math.pi)
    yaw0 = yaw
  assert turned > 1.2  # about 0.8 rad/s x 3 s, less the spin-up
