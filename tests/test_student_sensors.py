"""Simulated LiDAR and depth camera on the known scene: analytic geometry, mj_multiRay,
moving obstacles, own geoms, update rates, mounts, the fused cloud and the student task."""

import math
from dataclasses import replace

import mujoco
import numpy as np
import pytest
import torch
from conftest import PILLAR_HALF, PILLAR_TOP, PILLAR_XY, STEP_HEIGHT, STEP_X
from mjlab.envs import ManagerBasedRlEnv
from mjlab.tasks.registry import load_env_cfg

from focusnav.cloud_layout import VALID
from focusnav.geom_groups import OBSTACLE_GROUPS, TERRAIN_GROUP
from focusnav.sensors.lidar_pattern import Mid360PatternCfg
from focusnav.sensors.noise import exact
from focusnav.sensors.pinhole import OPTICAL_TO_LINK, ray_directions
from focusnav.sensors.student_sensors import LidarSensorCfg
from focusnav.tasks.nav.env_cfgs import DEPTH_SENSOR, LIDAR_SENSOR, PROPRIO_TERMS

pytestmark = [
  pytest.mark.slow,  # builds simulated worlds
  # One worker, in file order: the module's env (and its sensors' frame clock)
  # carries over from test to test, and the latency test has been seen to fail in
  # another order (a frame captured in the step of a reset delivered late).
  pytest.mark.xdist_group("student_sensors"),
]

TILE_HALF = 5.0


def zero_action(env):
  return torch.zeros(env.num_envs, env.action_manager.total_action_dim)


@pytest.fixture(scope="module", params=["warp", "mujoco-c"])
def sensor_env(request):
  """The known scene on each backend: MuJoCo Warp casts the sensors on one, the CPU
  caster (``focusnav.sim.mujoco_c.sensing``) on the other."""
  from conftest import known_scene_cfg

  cfg = known_scene_cfg(num_envs=2, num_obstacles=1, student=True)
  cfg.sim.backend = request.param
  cfg.scene.sensors = (
    *cfg.scene.sensors,
    LidarSensorCfg(
      name="lidar_self",
      self_occlusion=True,
      noise=exact(),
      pattern=Mid360PatternCfg(rays_per_frame=4000),
    ),
    LidarSensorCfg(
      name="lidar_late",
      noise=replace(exact(), enabled=True, latency_frames=1),
      pattern=Mid360PatternCfg(rays_per_frame=2000),
    ),
    LidarSensorCfg(
      name="lidar_twin", noise=exact(), pattern=Mid360PatternCfg(rays_per_frame=2000)
    ),
  )
  env = ManagerBasedRlEnv(cfg, device="cpu")
  env.reset()
  casting = getattr(env.sim, "_casting", None)
  on_cpu = [
    n for n in (LIDAR_SENSOR, DEPTH_SENSOR) if casting and casting.takes(env.scene[n])
  ]
  assert on_cpu == ([] if request.param == "warp" else [LIDAR_SENSOR, DEPTH_SENSOR])
  yield env
  env.close()


def fresh(env):
  """Reset, park the moving obstacle; returns after the reset's sensor frame."""
  env.reset()
  env.scene["obstacle_0"].park(torch.arange(env.num_envs))
  env.sim.forward()
  env.scene["lidar"].reset()
  env.scene["depth"].reset()
  env.sim.sense()


def boxes(origin):
  """Known scene boxes (centre, half size), world frame."""
  o = np.asarray(origin, dtype=np.float64)
  ground = (o + [0, 0, -0.5], np.array([TILE_HALF, TILE_HALF, 0.5]))
  half_x = (TILE_HALF - STEP_X) / 2
  step = (
    o + [STEP_X + half_x, 0, STEP_HEIGHT - 0.5],
    np.array([half_x, TILE_HALF, 0.5]),
  )
  hz = (PILLAR_TOP + 0.5) / 2
  pillar = (
    o + [PILLAR_XY[0], PILLAR_XY[1], PILLAR_TOP - hz],
    np.array([PILLAR_HALF, PILLAR_HALF, hz]),
  )
  return [ground, step, pillar]


def analytic_range(origin, dirs, scene_boxes):
  """Nearest ray-box (slab) intersection per ray, inf on a miss."""
  best = np.full(len(dirs), np.inf)
  with np.errstate(divide="ignore", invalid="ignore"):
    for c, h in scene_boxes:
      t1 = (c - h - origin) / dirs
      t2 = (c + h - origin) / dirs
      tmin = np.nanmax(np.minimum(t1, t2), axis=1)
      tmax = np.nanmin(np.maximum(t1, t2), axis=1)
      hit = (tmax >= tmin) & (tmin > 0)
      best = np.where(hit & (tmin < best), tmin, best)
  return best


def multiray(env, origin, dirs, groups, exclude_body, cutoff):
  """The same rays through ``mujoco.mj_multiRay`` on a plain MuJoCo copy (env 0)."""
  m = env.sim.mj_model
  d = mujoco.MjData(m)
  d.qpos[:] = env.sim.data.qpos[0].numpy()
  if m.nmocap:
    d.mocap_pos[:] = env.sim.data.mocap_pos[0].numpy()
    d.mocap_quat[:] = env.sim.data.mocap_quat[0].numpy()
  mujoco.mj_forward(m, d)
  n = len(dirs)
  geomid = np.zeros(n, dtype=np.int32)
  dist = np.zeros(n)
  mask = np.zeros(6, dtype=np.uint8)
  mask[list(groups)] = 1
  mujoco.mj_multiRay(
    m,
    d,
    origin.astype(np.float64),
    dirs.astype(np.float64).ravel(),
    mask,
    1,
    exclude_body,
    geomid,
    dist,
    None,
    n,
    cutoff,
  )
  return np.where(geomid >= 0, dist, np.inf)


def lidar_rays(env, name="lidar"):
  sensor = env.scene[name]
  data = sensor.data
  dirs_s = sensor.pattern.directions(int(data.frame[0]))
  rot = data.sensor_rot_w[0]
  dirs_w = (dirs_s @ rot.T).double().numpy()
  return data, data.sensor_pos_w[0].double().numpy(), dirs_w


def test_lidar_ranges_equal_analytic_geometry_and_mj_multiray(sensor_env):
  env = sensor_env
  fresh(env)
  data, origin, dirs = lidar_rays(env)
  measured = data.distances[0].double().numpy()
  expected = analytic_range(origin, dirs, boxes(env.scene.env_origins[0].numpy()))
  hit_xy = (
    origin[:2] + dirs[:, :2] * np.where(np.isfinite(expected), expected, 0)[:, None]
  )
  inside = (
    np.abs(hit_xy - env.scene.env_origins[0, :2].numpy()) < TILE_HALF - 0.1
  ).all(1)
  use = np.isfinite(expected) & inside & (expected < 15)
  assert use.sum() > 5000
  np.testing.assert_allclose(measured[use], expected[use], atol=1e-4)
  torso = env.sim.mj_model.body("robot/torso_link").id
  mj = multiray(env, origin, dirs, (TERRAIN_GROUP, *OBSTACLE_GROUPS), torso, 40.0)
  both = np.isfinite(mj) & (measured >= 0)
  assert both.sum() > 0.9 * (measured >= 0).sum()
  np.testing.assert_allclose(measured[both], mj[both], atol=1e-4)
  # The pillar is seen, from the side it shows the robot.
  on_pillar = (
    np.abs(
      data.hit_pos_w[0, :, :2].numpy()
      - env.scene.env_origins[0, :2].numpy()
      - PILLAR_XY
    )
    < PILLAR_HALF + 1e-3
  ).all(1) & (data.valid[0].numpy())
  assert on_pillar.sum() > 20


def test_depth_equals_analytic_geometry_and_mj_multiray(sensor_env):
  env = sensor_env
  fresh(env)
  data = env.scene[DEPTH_SENSOR].data
  cam = env.scene[DEPTH_SENSOR].cfg.pattern
  dirs_link, scale = ray_directions(cam)
  rot = data.cam_rot_w[0]
  dirs = (dirs_link @ rot.T).double().numpy()
  origin = data.cam_pos_w[0].double().numpy()
  rng = analytic_range(origin, dirs, boxes(env.scene.env_origins[0].numpy()))
  expected = rng * scale.double().numpy()
  expected = np.where((expected >= 0.3) & (expected <= 6.0), expected, 0.0)
  measured = data.depth[0].double().numpy().ravel()
  assert (measured > 0).sum() > 1000
  np.testing.assert_allclose(measured, expected, atol=1e-4)
  torso = env.sim.mj_model.body("robot/torso_link").id
  mj = multiray(env, origin, dirs, (TERRAIN_GROUP, *OBSTACLE_GROUPS), torso, 12.0)
  mj_depth = mj * scale.double().numpy()
  ok = measured > 0
  np.testing.assert_allclose(measured[ok], mj_depth[ok], atol=1e-4)
  # The optical axis is pitched down: the image centre looks at the ground ahead.
  centre = data.depth[0, cam.height // 2, cam.width // 2]
  axis = rot @ OPTICAL_TO_LINK @ torch.tensor([0.0, 0.0, 1.0])
  assert float(axis[2]) < -0.5 and 0.3 < float(centre) < 3.0


def test_mounts_lidar_sees_ground_ahead_camera_sees_ground_at_the_feet(sensor_env):
  env = sensor_env
  fresh(env)
  origin = env.scene.env_origins[0].numpy()
  lidar = env.scene[LIDAR_SENSOR].data
  hits = lidar.hit_pos_w[0][lidar.valid[0]].numpy() - origin
  ground = hits[np.abs(hits[:, 2]) < 1e-3]
  ahead = ground[(ground[:, 0] > 0.3) & (ground[:, 0] < STEP_X)]
  assert len(ahead) > 50
  from focusnav.sensors.student_sensors import depth_points_w

  pts, ok = depth_points_w(env.scene[DEPTH_SENSOR].data)
  cam = pts[0][ok[0]].numpy() - origin
  cam_ground = cam[np.abs(cam[:, 2]) < 1e-3]
  feet = np.hypot(cam_ground[:, 0], cam_ground[:, 1])
  lidar_feet = np.hypot(ground[:, 0], ground[:, 1])
  # Fig. 5a: the camera covers the ground right in front of the feet, inside the
  # LiDAR's blind ring.
  assert feet.min() < 0.6
  assert lidar_feet.min() > feet.min() + 0.2
  assert (cam_ground[:, 0] > 0).all()


def test_moving_obstacle_is_hit_where_it_is_now(sensor_env):
  env = sensor_env
  fresh(env)
  obstacle = env.scene["obstacle_0"]
  ids = torch.arange(env.num_envs)
  origin = env.scene.env_origins
  here = origin[:, :2] + torch.tensor([1.5, 1.0])
  obstacle.set_trajectory(ids, here, here, torch.zeros(2), origin[:, 2])
  radius = obstacle.cfg.size[0]

  def hits_near(centre_xy):
    data = env.scene[LIDAR_SENSOR].data
    pts = data.hit_pos_w[0][data.valid[0]]
    r = (pts[:, :2] - centre_xy).norm(dim=-1)
    above = pts[:, 2] - origin[0, 2] > STEP_HEIGHT + 0.05  # its side, not the step
    return int((((r - radius).abs() < 1e-3) & above).sum())

  for _ in range(5):  # up to the next 10 Hz frame
    env.step(zero_action(env))
  assert hits_near(here[0]) > 30
  there = origin[:, :2] + torch.tensor([1.5, -0.2])
  obstacle.set_trajectory(ids, there, there, torch.zeros(2), origin[:, 2])
  for _ in range(5):
    env.step(zero_action(env))
  assert hits_near(there[0]) > 30
  assert hits_near(here[0]) == 0


def test_own_geoms_are_skipped_unless_self_occlusion(sensor_env):
  env = sensor_env
  fresh(env)
  env.scene["lidar_self"].reset()
  env.sim.sense()
  plain = env.scene[LIDAR_SENSOR].data
  occluded = env.scene["lidar_self"].data
  near_plain = (plain.distances[0] >= 0) & (plain.distances[0] < 0.8)
  near_self = (occluded.distances[0] >= 0) & (occluded.distances[0] < 0.8)
  assert int(near_plain.sum()) == 0  # sensor ~1.2 m up: only the robot is nearer
  assert int(near_self.sum()) > 5


def test_sensors_cast_on_their_own_frames_and_hold_in_between(sensor_env):
  env = sensor_env
  fresh(env)
  lidar, depth = env.scene[LIDAR_SENSOR], env.scene[DEPTH_SENSOR]
  lid_frames = [int(lidar.data.frame[0])]
  dep_frames = [int(depth.data.frame[0])]
  lid_data = [lidar.data.distances[0].clone()]
  for _ in range(10):
    env.step(zero_action(env))
    lid_frames.append(int(lidar.data.frame[0]))
    dep_frames.append(int(depth.data.frame[0]))
    lid_data.append(lidar.data.distances[0].clone())
  # 10 Hz on a 50 Hz policy: a new LiDAR frame every 5th step.
  changes = [i for i in range(1, 11) if lid_frames[i] != lid_frames[i - 1]]
  assert len(changes) == 2 and changes[1] - changes[0] == 5
  for i in range(1, 11):
    if i not in changes:
      assert torch.equal(lid_data[i], lid_data[i - 1])  # held, bit for bit
  # 30 Hz: 6 new depth frames in 10 policy steps (0.2 s).
  assert len({*dep_frames}) == 7 and dep_frames == sorted(dep_frames)


def test_full_dropout_gives_an_empty_masked_cloud():
  from conftest import known_scene_cfg

  cfg = known_scene_cfg(num_envs=1, num_obstacles=0, student=True)
  lost = replace(exact(), enabled=True, dropout=1.0)
  for s in cfg.scene.sensors:
    if s.name in (LIDAR_SENSOR, DEPTH_SENSOR):
      s.noise = lost
  env = ManagerBasedRlEnv(cfg, device="cpu")
  obs, _ = env.reset()
  obs, *_ = env.step(zero_action(env))
  cloud = obs["student"]["cloud"]
  assert cloud.shape[1] == 1536 + 64 * 40
  assert float(cloud[..., VALID].sum()) == 0.0
  assert torch.isfinite(cloud).all()
  env.close()


def test_student_task_observation_groups(monkeypatch):
  from focusnav.tasks.nav.mdp.observations import privileged_maps

  cfg = load_env_cfg("FocusNav-Student-Rough-Unitree-G1")
  cfg.scene.num_envs = 2
  cfg.scene.terrain.terrain_generator.num_rows = 1
  cfg.scene.terrain.max_init_terrain_level = 0
  env = ManagerBasedRlEnv(cfg, device="cpu")
  obs, _ = env.reset()
  for _ in range(3):
    obs, rew, *_ = env.step(zero_action(env))
  student = obs["student"]
  assert set(student) == {*PROPRIO_TERMS, "command", "cloud"}
  sp = sum(student[k].shape[-1] for k in PROPRIO_TERMS)
  assert sp == 93 and student["command"].shape == (2, 4)
  assert student["cloud"].shape == (2, 1536 + 64 * 40, 5)
  assert student["cloud"][..., VALID].sum() > 100
  assert obs["teacher"].shape == (
    2,
    env.observation_manager.group_obs_dim["teacher"][0],
  )
  assert obs["maps"].shape == (2, 2, *cfg.grid.map_shape)
  gt = obs["ground_truth"]
  assert gt["traversability"].shape == (2, *cfg.grid.map_shape)
  # I_t (3 x 3 per cell) blocks every cell the oracle's centre rule blocks (the
  # lattice holds the centre), and a few more: the obstacles' edges.
  centre = obs["maps"][:, 1]
  assert ((gt["traversability"] == 0) | (centre == 1)).all()
  more = (gt["traversability"] != centre).float().mean()
  assert 0.0 < float(more) < 0.05
  assert gt["stability"].shape == (2, 1) and (gt["stability"] <= 1).all()
  assert torch.isfinite(rew).all()
  # One computation per state for each rule: the teacher's centre maps, and the
  # 3 x 3 lattice that I_t and q_k share.
  calls = []
  surface = privileged_maps._surface_from_cache
  monkeypatch.setattr(
    privileged_maps,
    "_surface_from_cache",
    lambda self, *a: calls.append(1) or surface(self, *a),
  )
  env.step(zero_action(env))
  assert calls == [1, 1]
  env.observation_manager.compute()
  assert calls == [1, 1]  # same state: nothing recomputed
  env.close()


def test_latency_delivers_the_previous_frame(sensor_env):
  env = sensor_env
  fresh(env)
  late, twin = env.scene["lidar_late"], env.scene["lidar_twin"]
  late.reset()
  twin.reset()
  env.sim.sense()
  assert late.data.frame.tolist() == [-1, -1] and not late.data.valid.any()
  history = {int(twin.data.frame[0]): twin.data.distances[0].clone()}
  checked = 0
  for _ in range(30):
    env.step(zero_action(env))
    if int(env.episode_length_buf[0]) <= 1:  # env 0 was reset: both start over
      history = {int(twin.data.frame[0]): twin.data.distances[0].clone()}
      continue
    now = int(twin.data.frame[0])
    history[now] = twin.data.distances[0].clone()
    delivered = int(late.data.frame[0])
    if delivered < 0:
      continue  # nothing captured before the last capture yet
    assert delivered == now - 1  # one frame late
    assert torch.equal(late.data.distances[0], history[delivered])
    checked += 1
  assert checked >= 5


def test_student_observation_drives_the_student_policy(sensor_env):
  from focusnav.models import StudentInput, StudentModelCfg, StudentPolicy

  env = sensor_env
  fresh(env)
  obs, *_ = env.step(zero_action(env))
  inp = StudentInput.from_observation(obs["student"], PROPRIO_TERMS)
  assert inp.mask.sum() > 1000 and set(inp.source.unique().tolist()) == {0, 1}
  policy = StudentPolicy(StudentModelCfg(proprio_dim=inp.proprio.shape[-1])).eval()
  with torch.no_grad():
    out = policy(inp)
  assert out.actions.shape == (2, env.action_manager.total_action_dim)
  assert torch.isfinite(out.actions).all()


def test_ground_truth_waypoints_feed_the_waypoint_loss(sensor_env):
  """``ground_truth/waypoints`` of the student task: on the known scene, the path to a
  goal behind the pillar goes around it, and the labels train L_p of a student."""
  from focusnav.models import StudentInput, StudentModelCfg, StudentPolicy
  from focusnav.planning.waypoints import cell_of
  from focusnav.tasks.nav.env_cfgs import GOAL

  env = sensor_env
  fresh(env)
  term = env.command_manager.get_term(GOAL)
  origin = env.scene.env_origins[:, :2]
  ids = torch.arange(env.num_envs)
  term.set_goal(ids, origin + torch.tensor([PILLAR_XY[0] + 0.8, PILLAR_XY[1]]))
  obs = env.observation_manager.compute()
  q = obs["ground_truth"]["waypoints"]
  assert q.shape == (env.num_envs, 5, 2)
  grid = env.cfg.grid
  it = obs["ground_truth"]["traversability"]
  cells = cell_of(q, grid)
  rows = torch.arange(env.num_envs)[:, None]
  assert bool(
    (it[rows, cells[..., 0], cells[..., 1]] > 0.5).all()
  )  # never on the pillar
  # q_1 nearest the robot, spaced along the path towards the goal.
  assert bool((q.norm(dim=-1).diff(dim=1) > 0).all())

  cfg = StudentModelCfg(method="focusnav", grid=grid)
  policy = StudentPolicy(cfg)
  inp = StudentInput.from_observation(obs["student"], PROPRIO_TERMS)
  gt = obs["ground_truth"]
  optim = torch.optim.Adam(policy.parameters(), lr=3e-3)
  losses = []
  for _ in range(15):
    out = policy(inp, teacher_waypoints=gt["waypoints"])
    aux = policy.auxiliary_losses(
      out, gt["traversability"], gt["waypoints"], gt["stability"][:, 0]
    )
    optim.zero_grad()
    aux.total.backward()
    optim.step()
    losses.append(float(aux.waypoints.detach()))
  assert losses[-1] < 0.5 * losses[0]


def test_a_reset_env_casts_on_its_next_step(sensor_env):
  """On a step without a frame, an env whose sensors were reset casts from where it
  is now, and the other env holds its frame bit for bit (both casting paths)."""
  env = sensor_env
  fresh(env)
  lidar = env.scene[LIDAR_SENSOR]
  per = lidar.cfg.rate_hz * lidar.cfg.policy_dt

  def next_is_frame() -> bool:
    k = lidar._sense_calls + 1
    return math.floor(k * per + 1e-9) > math.floor((k - 1) * per + 1e-9)

  while next_is_frame():
    env.step(zero_action(env))
  held = lidar.data.distances[0].clone()
  before = lidar.data.sensor_pos_w[1].clone()
  robot = env.scene["robot"]
  pose = robot.data.root_link_pose_w[1:].clone()
  pose[:, 1] += 0.5
  robot.write_root_link_pose_to_sim(pose, torch.tensor([1]))
  env.sim.forward()
  lidar.reset(torch.tensor([1]))
  env.sim.sense()
  assert torch.equal(lidar.data.distances[0], held)
  moved = lidar.data.sensor_pos_w[1] - before
  assert abs(float(moved[1]) - 0.5) < 0.05 and abs(float(moved[0])) < 0.05
  assert int((lidar.data.distances[1] >= 0).sum()) > 1000
