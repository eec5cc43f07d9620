"""Pins, by behaviour, the non-public mjlab / mujoco_warp names FocusNav relies on.

Each test uses a private name the way the package does and checks the result against
something known, so an upgrade that renames or changes one fails here, loudly, rather
than breaking a task silently.
"""

import mujoco
import mujoco_warp
import pytest
import torch
import warp as wp
from conftest import PILLAR_TOP, PILLAR_XY, known_scene_cfg

from focusnav.geom_groups import OBSTACLE_GROUPS, PILLAR_GROUP, TERRAIN_GROUP
from focusnav.sensors.raycast import BatchRaycaster

pytestmark = pytest.mark.slow  # builds simulated worlds


@pytest.fixture(scope="module")
def rays_env():
  from mjlab.envs import ManagerBasedRlEnv

  env = ManagerBasedRlEnv(known_scene_cfg(map_source="rays"), device="cpu")
  env.reset()
  yield env
  env.close()


@pytest.fixture(scope="module")
def student_env():
  from mjlab.envs import ManagerBasedRlEnv

  env = ManagerBasedRlEnv(known_scene_cfg(student=True), device="cpu")
  env.reset()
  yield env
  env.close()


def test_simulation_private_fields_hold_the_models_and_data(rays_env):
  sim = rays_env.sim
  assert isinstance(sim._mj_model, mujoco.MjModel)
  assert sim._mj_model.ngeom == sim.mj_model.ngeom
  assert isinstance(sim._wp_model, mujoco_warp.Model)
  assert isinstance(sim._wp_data, mujoco_warp.Data)
  # The torch views mjlab hands out share the MuJoCo Warp data's memory.
  qpos = wp.to_torch(sim._wp_data.qpos)
  assert qpos.data_ptr() == sim.data.qpos.data_ptr()
  # nan_guard.watch is a context manager around the physics step.
  with sim.nan_guard.watch(sim.data):
    pass
  # _expanded_fields lists the model fields domain randomisation made per-env.
  assert isinstance(sim._expanded_fields, (set, frozenset, list, tuple))


def test_sense_runs_the_sense_kernel_once(rays_env, monkeypatch):
  sim = rays_env.sim
  calls = []
  kernel = sim._sense_kernel
  monkeypatch.setattr(sim, "_sense_kernel", lambda: calls.append(1) or kernel())
  sim.sense()
  assert calls == [1]


def test_sensor_context_reports_the_cast_groups_and_its_bvh(rays_env):
  ctx = rays_env.sim._sensor_context
  assert ctx is not None and ctx.has_raycasts
  # Foot-height scan (terrain) + map rays (terrain and obstacles).
  assert ctx._raycast_geom_groups() == {TERRAIN_GROUP, *OBSTACLE_GROUPS}
  m = rays_env.sim.mj_model
  want = {i for i in range(m.ngeom) if m.geom_group[i] in ctx._raycast_geom_groups()}
  assert set(ctx.render_context.enabled_geom_ids.numpy().tolist()) == want


def test_mujoco_warp_rays_through_the_scene_bvh(rays_env):
  """``BatchRaycaster`` calls ``mujoco_warp.rays`` with the scene's render context:
  a ray down onto the known pillar stops at its top."""
  env = rays_env
  caster = BatchRaycaster(env.sim, 2, (TERRAIN_GROUP, PILLAR_GROUP), 10.0)
  origin = env.scene.env_origins[:, :2]
  xy = torch.stack([origin + torch.tensor(PILLAR_XY), origin + 0.3], dim=1)
  dist, geom = caster.cast_down(torch.arange(env.num_envs), xy, torch.full((2, 1), 5.0))
  assert torch.allclose(dist[:, 0], torch.full((2,), 5.0 - PILLAR_TOP), atol=1e-4)
  assert torch.allclose(dist[:, 1], torch.full((2,), 5.0), atol=1e-4)
  groups = env.sim.mj_model.geom_group
  assert all(groups[int(g)] == PILLAR_GROUP for g in geom[:, 0])


def test_map_sensor_reads_hit_geom_ids(rays_env):
  sensor = rays_env.scene["map_rays"]
  ids = sensor.geom_ids  # from RayCastSensor._ray_geomid
  assert ids.shape == sensor.data.distances.shape
  assert ((ids >= 0) == (sensor.data.distances >= 0)).all()


def test_raycast_sensor_buffers_the_student_sensors_write_and_read(student_env):
  """The LiDAR writes its rays into ``_ray_pnt`` / ``_ray_vec``, MuJoCo Warp fills
  ``_ray_dist``, and the mount body is ``_frame_infos[0][2]`` posed by ``_data``."""
  env = student_env
  lidar = env.scene["lidar"]
  b, n = env.num_envs, lidar._num_rays
  assert n == lidar.cfg.pattern.rays_per_frame
  body = lidar._frame_infos[0][2]
  assert env.sim.mj_model.body(body).name.endswith("torso_link")
  torch.testing.assert_close(lidar._data.xpos[:, body], env.sim.data.xpos[:, body])
  pnt = wp.to_torch(lidar._ray_pnt).view(b, n, 3)
  vec = wp.to_torch(lidar._ray_vec).view(b, n, 3)
  origin = env.scene.env_origins
  pnt[:] = origin[:, None, :] + torch.tensor([PILLAR_XY[0], PILLAR_XY[1], 4.0])
  vec[:] = torch.tensor([0.0, 0.0, -1.0])
  ctx = env.sim._sensor_context
  mujoco_warp.refit_bvh(env.sim.wp_model, env.sim.wp_data, ctx.render_context)
  lidar.raycast_kernel(rc=ctx.render_context)
  dist = wp.to_torch(lidar._ray_dist).view(b, n)
  assert torch.allclose(dist, torch.full_like(dist, 4.0 - PILLAR_TOP), atol=1e-4)


def test_the_env_builds_its_simulation_through_the_backend_switch():
  import mjlab.envs.manager_based_rl_env as rl_env
  from mjlab.envs import ManagerBasedRlEnv

  from focusnav.sim import BackendSimulation, MujocoCSimulation

  assert rl_env.Simulation is BackendSimulation
  cfg = known_scene_cfg(num_envs=1, num_obstacles=0)
  cfg.sim.backend = "mujoco-c"
  env = ManagerBasedRlEnv(cfg, device="cpu")
  try:
    assert isinstance(env.sim, MujocoCSimulation)
  finally:
    env.close()
