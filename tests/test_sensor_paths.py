"""The student's LiDAR and depth on the MuJoCo C backend's CPU casting path against
MuJoCo Warp's kernel and ``mujoco.mj_multiRay``, on the rough world: flat, forest,
stairs, slopes (meshes), gaps, heightfield rough ground, moving obstacles, own geoms.
The CPU path casts the static pillars as prisms within ``CURVED_TOLERANCE`` of their
surface: rays that meet one first are held to that (``tessellation_check``), every
other ray to 1e-4 m."""

from dataclasses import replace

import mujoco
import mujoco_warp as mjwarp
import numpy as np
import pytest
import torch
import warp as wp
from mjlab.envs import ManagerBasedRlEnv
from mjlab.tasks.registry import load_env_cfg
from tessellation_check import check_tessellated_cast

from focusnav.sensors.lidar_pattern import Mid360PatternCfg
from focusnav.sensors.noise import exact
from focusnav.sensors.student_sensors import LidarSensorCfg
from focusnav.sim.cpu_raycast import CURVED_TOLERANCE
from focusnav.sim.mujoco_c.sensing import embree_available
from focusnav.tasks.nav import STUDENT_ROUGH
from focusnav.tasks.nav.env_cfgs import DEPTH_SENSOR, LIDAR_SENSOR

pytestmark = pytest.mark.slow  # builds simulated worlds

SENSORS = (LIDAR_SENSOR, DEPTH_SENSOR, "lidar_self")


@pytest.fixture(scope="module")
def rough_c():
  assert embree_available(), "the embreex package is a dependency of focusnav"
  cfg = load_env_cfg(STUDENT_ROUGH, play=True)
  gen = cfg.scene.terrain.terrain_generator
  gen.num_rows = 2
  gen.curriculum = True  # one column per sub-terrain, row 1 the harder
  cfg.scene.num_envs = len(gen.sub_terrains)
  cfg.sim.backend = "mujoco-c"
  sensors = []
  for s in cfg.scene.sensors:
    if s.name in (LIDAR_SENSOR, DEPTH_SENSOR):
      s = replace(s, noise=exact())
    sensors.append(s)
  sensors.append(
    LidarSensorCfg(
      name="lidar_self",
      self_occlusion=True,
      noise=exact(),
      pattern=Mid360PatternCfg(rays_per_frame=4000),
      grid=cfg.grid,
    )
  )
  cfg.scene.sensors = tuple(sensors)
  env = ManagerBasedRlEnv(cfg, device="cpu")
  terrain = env.scene.terrain
  terrain.env_origins[:] = terrain.terrain_origins[1]  # env i on sub-terrain i
  # One scene whatever ran before in this worker (the reset's poses, goals and
  # obstacle tracks draw from torch's global generator).
  torch.manual_seed(0)
  env.reset()
  yield env
  env.close()


def cast_both(env, moving_in_view: bool = False):
  """Every env casts: the C path's raw ranges, then MuJoCo Warp's on the same rays."""
  if moving_in_view:
    # Put each env's first moving obstacle 1.5 m ahead of its robot.
    robot = env.scene["robot"].data
    ahead = robot.root_link_pos_w[:, :2] + 1.5 * torch.stack(
      [robot.heading_w.cos(), robot.heading_w.sin()], dim=-1
    )
    ids = torch.arange(env.num_envs)
    ob = env.scene["obstacle_0"]
    ground = env.scene.env_origins[:, 2]
    ob.set_trajectory(ids, ahead, ahead, torch.zeros(env.num_envs), ground)
    env.scene.write_data_to_sim()
  env.sim.forward()
  sensors = [env.scene[n] for n in SENSORS]
  for s in sensors:
    s._pending[:] = True
  env.sim.sense()
  ours = {s.cfg.name: wp.to_torch(s._ray_dist).clone() for s in sensors}
  geoms = {s.cfg.name: wp.to_torch(s._ray_geomid).clone() for s in sensors}
  rc = env.sim._sensor_context.render_context
  with wp.ScopedDevice(env.sim.wp_device):
    mjwarp.refit_bvh(env.sim.wp_model, env.sim.wp_data, rc)
    for s in sensors:
      s.raycast_kernel(rc=rc)
  theirs = {}
  for s in sensors:
    d = wp.to_torch(s._ray_dist).clone()
    d[d > s.cfg.max_distance] = -1.0
    theirs[s.cfg.name] = d
  return ours, theirs, geoms


def test_c_path_is_taken_for_both_student_sensors(rough_c):
  casting = rough_c.sim._casting
  for name in SENSORS:
    assert casting.takes(rough_c.scene[name]), name
  assert not casting.takes(rough_c.scene["foot_height_scan"])


def multiray(env, sensor, i: int, full: bool = False):
  """Env ``i``'s prepared rays of ``sensor`` through ``mujoco.mj_multiRay`` on a plain
  MuJoCo copy of its state: distances [N], -1 on a miss or beyond the range (with
  ``full``: also the geoms [N], the data, the origin [3] and the directions [N, 3])."""
  m = env.sim.mj_model
  d = mujoco.MjData(m)
  d.qpos[:] = env.sim.data.qpos[i].numpy()
  d.mocap_pos[:] = env.sim.data.mocap_pos[i].numpy()
  d.mocap_quat[:] = env.sim.data.mocap_quat[i].numpy()
  mujoco.mj_forward(m, d)
  b, n = env.num_envs, sensor._num_rays
  pnt = wp.to_torch(sensor._ray_pnt).view(b, n, 3)[i, 0].double().numpy()
  vec = wp.to_torch(sensor._ray_vec).view(b, n, 3)[i].double().numpy()
  groups = np.zeros(6, dtype=np.uint8)
  groups[list(sensor.cfg.include_geom_groups)] = 1
  geomid = np.zeros(n, dtype=np.int32)
  dist = np.zeros(n)
  mujoco.mj_multiRay(
    m, d, pnt, vec.ravel(), groups, 1, int(sensor._ray_bodyexclude.numpy()[0]),
    geomid, dist, None, n, sensor.cfg.max_distance,
  )  # fmt: skip
  # mj_multiRay's cutoff drops geoms beyond it, not hits: mask as the sensors do.
  miss = (geomid < 0) | (dist > sensor.cfg.max_distance)
  dist[miss] = -1.0
  geomid[miss] = -1
  return (dist, geomid, d, pnt, vec) if full else dist


def on_static_cylinders(env, geomid: np.ndarray) -> np.ndarray:
  """[N] bool: the ray's exact first hit is a static cylinder (a pillar)."""
  m = env.sim.mj_model
  body = m.geom_bodyid
  static = (m.body_weldid[body] == 0) & (m.body_mocapid[body] < 0)
  cyl = static & (m.geom_type == mujoco.mjtGeom.mjGEOM_CYLINDER)
  return (geomid >= 0) & cyl[np.maximum(geomid, 0)]


@pytest.mark.parametrize("moving_in_view", [False, True])
def test_ranges_equal_mj_multiray_on_every_sub_terrain(rough_c, moving_in_view):
  """Every ray of every env against ``mj_multiRay`` (flat, forest, stairs, slopes,
  gaps, rough heightfield; with a moving obstacle in front of each robot; the
  robot's own geoms for lidar_self): the same hit or miss and the same range to
  1e-4 m, the pillars within the tessellation's tolerance."""
  env = rough_c
  ours, _, geoms = cast_both(env, moving_in_view)
  m = env.sim.mj_model
  pillar_rays = missed = 0
  for name in SENSORS:
    s = env.scene[name]
    for i in range(env.num_envs):
      ref, ref_geom, d, pnt, vec = multiray(env, s, i, full=True)
      mine = ours[name][i].double().numpy()
      mine_geom = geoms[name][i].numpy()
      assert (ref >= 0).mean() > 0.3, (name, i)
      n, k = check_tessellated_cast(
        m, d, pnt, vec, mine, mine_geom, ref, ref_geom, CURVED_TOLERANCE
      )
      pillar_rays, missed = pillar_rays + n, missed + k
  assert pillar_rays > 1000 and missed <= 0.01 * pillar_rays
  hit_types = set(m.geom_type[geoms[LIDAR_SENSOR][geoms[LIDAR_SENSOR] >= 0]].tolist())
  T = mujoco.mjtGeom
  assert {T.mjGEOM_BOX, T.mjGEOM_MESH, T.mjGEOM_HFIELD, T.mjGEOM_CYLINDER} <= hit_types
  own = geoms["lidar_self"][geoms["lidar_self"] >= 0]
  assert (m.geom_group[own.numpy()] == 3).any()  # the robot's own geoms
  if moving_in_view:
    lidar = geoms[LIDAR_SENSOR].numpy()
    per_env = ((m.geom_group[np.maximum(lidar, 0)] == 4) & (lidar >= 0)).sum(axis=1)
    assert (per_env > 20).all()


def test_ranges_equal_warp_where_warp_agrees_with_mj_multiray(rough_c):
  """Off the pillars (which the CPU path tessellates, tested above), the two paths
  agree on all but a few rays in ten thousand; on each ray where they differ,
  ``mj_multiRay`` sides with the CPU path."""
  env = rough_c
  ours, theirs, _ = cast_both(env, moving_in_view=True)
  for name in SENSORS:
    s = env.scene[name]
    a, b = ours[name], theirs[name]
    refs = [multiray(env, s, i, full=True) for i in range(env.num_envs)]
    pillar = torch.from_numpy(np.stack([on_static_cylinders(env, r[1]) for r in refs]))
    differ = (((a >= 0) != (b >= 0)) | ((a - b).abs() > 1e-4)) & ~pillar
    assert float(differ.float().mean()) < 1e-3, name
    for i in torch.unique(differ.nonzero()[:, 0]).tolist():
      ref = torch.from_numpy(refs[i][0]).float()
      rows = differ[i]
      assert torch.allclose(a[i][rows], ref[rows], atol=1e-4), (name, i)


def test_clouds_and_depth_equal_warp_for_the_same_rays(rough_c):
  """The sensors' post-processing on the two paths' ranges: the voxel cloud and the
  depth image agree. The rays whose exact first hit is a pillar, which the CPU path
  meets on its tessellation (held to the tolerance above), are left out of both."""
  env = rough_c
  ours, theirs, _ = cast_both(env)
  pillar = {}
  for name in (LIDAR_SENSOR, DEPTH_SENSOR):
    s = env.scene[name]
    rows = [on_static_cylinders(env, multiray(env, s, i, full=True)[1])
            for i in range(env.num_envs)]  # fmt: skip
    pillar[name] = torch.from_numpy(np.stack(rows))
  assert pillar[LIDAR_SENSOR].any()
  out = {}
  for label, ranges in (("c", ours), ("warp", theirs)):
    for name in (LIDAR_SENSOR, DEPTH_SENSOR):
      s = env.scene[name]
      s._due[:] = True
      kept = ranges[name].masked_fill(pillar[name], -1.0)
      wp.to_torch(s._ray_dist).copy_(kept)
      s.postprocess_rays()
    lidar = env.scene[LIDAR_SENSOR].data
    out[label] = (
      lidar.cloud_w.clone(),
      lidar.cloud_valid.clone(),
      env.scene[DEPTH_SENSOR].data.depth.clone(),
    )
  (cloud_c, ok_c, depth_c), (cloud_w, ok_w, depth_w) = out["c"], out["warp"]
  # Voxels are kept nearest first, so one voxel more on a path shifts the order:
  # compare the clouds as sets, each centroid against the other path's nearest.
  assert (ok_c.sum(1) - ok_w.sum(1)).abs().max() <= 0.002 * ok_w.sum(1).min()
  for i in range(env.num_envs):
    a, b = cloud_c[i][ok_c[i]], cloud_w[i][ok_w[i]]
    nearest = (
      torch.cdist(a, b, compute_mode="donot_use_mm_for_euclid_dist").min(dim=1).values
    )  # the matmul form loses ~1e-2 m at 40 m coordinates
    # A ray that differs (see above) moves a centroid, and one voxel more or less
    # near the robot moves the far end of the nearest-first budget by one.
    assert float((nearest < 1e-4).float().mean()) > 0.99, i
  seen = (depth_c > 0) & (depth_w > 0)
  assert float(((depth_c > 0) == (depth_w > 0)).float().mean()) > 0.999
  assert float((depth_c - depth_w).abs()[seen].quantile(0.999)) < 1e-4
