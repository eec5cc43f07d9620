"""Pins the non-public mjlab / mujoco_warp names FocusNav relies on.

If an upgrade renames one of these, this test fails loudly instead of the task breaking
silently.
"""

import inspect

import mujoco_warp
import pytest
from conftest import known_scene_cfg
from mjlab.entity import Entity
from mjlab.managers.command_manager import CommandTerm
from mjlab.sim import Simulation


@pytest.fixture(scope="module")
def rays_env():
  from mjlab.envs import ManagerBasedRlEnv

  env = ManagerBasedRlEnv(known_scene_cfg(map_source="rays"), device="cpu")
  env.reset()
  yield env
  env.close()


def test_private_names_exist(rays_env):
  # focusnav.sensors.raycast reads the scene's BVH render context and its sensors.
  ctx = rays_env.sim._sensor_context
  assert ctx is not None
  assert hasattr(ctx, "render_context") and hasattr(ctx, "has_raycasts")
  assert ctx._raycast_geom_groups() == {0, 1, 4}  # foot scan + map rays
  assert isinstance(rays_env.sim, Simulation)
  params = inspect.signature(mujoco_warp.rays).parameters
  for name in (
    "m",
    "d",
    "pnt",
    "vec",
    "geomgroup",
    "flg_static",
    "bodyexclude",
    "dist",
    "geomid",
    "normal",
    "rc",
  ):
    assert name in params
  # Moving obstacles advance in Entity.update(dt), called after every physics sub-step.
  assert "dt" in inspect.signature(Entity.update).parameters
  # GoalCommand overrides compute() and uses the base class's time_left buffer.
  assert "time_left" in inspect.getsource(CommandTerm.__init__)


def test_map_sensor_reads_hit_geom_ids(rays_env):
  sensor = rays_env.scene["map_rays"]
  assert hasattr(sensor, "_ray_geomid")
  ids = sensor.geom_ids
  assert ids.shape == sensor.data.distances.shape
  assert ((ids >= 0) == (sensor.data.distances >= 0)).all()


def test_private_names_of_the_mujoco_c_backend():
  import mjlab.envs.manager_based_rl_env as rl_env

  import focusnav.tasks  # noqa: F401  (installs the backend switch)
  from focusnav.sim import BackendSimulation

  # The env builds its Simulation from this module-level name.
  assert rl_env.Simulation is BackendSimulation
  source = inspect.getsource(rl_env.ManagerBasedRlEnv.__init__)
  assert "self.sim = Simulation(" in source
  for name in (
    "_mj_model",
    "_wp_model",
    "_wp_data",
    "_expanded_fields",
    "nan_guard",
    "_sense_kernel",
    "_sensor_context",
  ):
    assert name in inspect.getsource(Simulation)
  # The C backend reads which geoms the scene BVH holds, and reset_data's fields.
  from mujoco_warp._src.types import RenderContext

  assert "enabled_geom_ids" in RenderContext.__annotations__
  reset_source = inspect.getsource(mujoco_warp.reset_data)
  for name in ("qpos0", "qacc_warmstart", "sensordata", "mocap_pos", "xfrc_applied"):
    assert name in reset_source
