"""The MuJoCo C backend against MuJoCo Warp: same state and actions, same physics."""

import pytest
import torch
from conftest import assert_nan_resets_only_that_env, known_scene_cfg
from mjlab.envs import ManagerBasedRlEnv

from focusnav.sim import MujocoCSimulation
from focusnav.tasks.nav.env_cfgs import MAP_SENSOR

pytestmark = pytest.mark.slow  # builds simulated worlds


def zero_action(env):
  return torch.zeros(env.num_envs, env.action_manager.total_action_dim)


def make(backend: str, num_envs: int = 2, map_source: str = "rays"):
  cfg = known_scene_cfg(num_envs=num_envs, num_obstacles=1, map_source=map_source)
  cfg.sim.backend = backend
  return ManagerBasedRlEnv(cfg, device="cpu")


@pytest.fixture(scope="module")
def pair():
  warp, c = make("warp"), make("mujoco-c")
  yield warp, c
  warp.close()
  c.close()


def same_start(warp, c):
  for env in (warp, c):
    env.reset()
    env.scene["obstacle_0"].park(torch.arange(env.num_envs))
  c.sim.data.qpos[:] = warp.sim.data.qpos
  c.sim.data.qvel[:] = warp.sim.data.qvel
  c.sim.forward()
  warp.sim.forward()


def step_both(warp, c, steps: int = 10):
  """Zero actions on both backends; their robots' joint positions after."""
  for _ in range(steps):
    warp.step(zero_action(warp))
    c.step(zero_action(c))
  return warp.scene["robot"].data.joint_pos, c.scene["robot"].data.joint_pos


def test_backend_is_chosen_by_config(pair):
  warp, c = pair
  assert isinstance(c.sim, MujocoCSimulation)
  assert not isinstance(warp.sim, MujocoCSimulation)
  assert c.sim.num_threads >= 1


def test_parity_joint_positions_contacts_and_rays(pair):
  warp, c = pair
  same_start(warp, c)
  jw, jc = step_both(warp, c)
  assert float((jw - jc).abs().max()) < 1e-3
  feet_w = warp.scene["feet_ground_contact"].data.found
  feet_c = c.scene["feet_ground_contact"].data.found
  assert torch.equal(feet_w > 0, feet_c > 0) and (feet_w > 0).any()
  rays_w = warp.scene[MAP_SENSOR].data.distances
  rays_c = c.scene[MAP_SENSOR].data.distances
  assert float((rays_w - rays_c).abs().max()) < 1e-3
  maps_w = warp.observation_manager.compute()["maps"]
  maps_c = c.observation_manager.compute()["maps"]
  assert float((maps_w - maps_c).abs().max()) < 1e-3


def test_nan_in_one_env_resets_only_that_env(pair):
  _, c = pair
  assert_nan_resets_only_that_env(c)


def test_per_env_randomised_model_fields_match_warp(pair):
  """A per-env model field (torso mass x3 in env 1 only) moves env 1 differently,
  the same way on both backends: each env is stepped with its own model row,
  whichever worker takes it."""
  warp, c = pair
  torso = c.sim.mj_model.body("robot/torso_link").id
  for env in (warp, c):
    if "body_mass" not in env.sim.expanded_fields:
      env.sim.expand_model_fields(("body_mass",))
    env.sim.model.body_mass[1, torso] = 3.0 * float(env.sim.mj_model.body_mass[torso])
  same_start(warp, c)
  jw, jc = step_both(warp, c)
  assert float((jw - jc).abs().max()) < 1e-3
  assert float((jc[0] - jc[1]).abs().max()) > 1e-2  # the heavy torso shows
  rows = c.sim._randomised.refresh(c.sim._wp_model, c.sim._expanded_fields)
  idx, values = rows["body_mass"]
  k = list(idx).index(torso)
  assert values[:, k].tolist() == pytest.approx(
    [
      float(c.sim.mj_model.body_mass[torso]),
      3.0 * float(c.sim.mj_model.body_mass[torso]),
    ]
  )
  for env in (warp, c):
    env.sim.model.body_mass[1, torso] = float(env.sim.mj_model.body_mass[torso])
  c.step(zero_action(c))  # no longer randomised: every worker model is restored
  original = float(c.sim.mj_model.body_mass[torso])
  assert [float(m.body_mass[torso]) for m in c.sim._models] == [original] * 2


def test_reset_matches_mujoco_warp_reset_data(pair):
  """``MujocoCSimulation.reset`` (torch) leaves the storage as MuJoCo Warp's
  ``reset_data`` kernel does, for the reset env only."""
  import mujoco_warp as mjwarp
  import warp as wp

  _, c = pair
  c.reset()
  c.scene["obstacle_0"].park(torch.arange(c.num_envs))
  for _ in range(3):
    c.step(zero_action(c))
  sim = c.sim
  names = [n for n in sim._views if sim._views[n].numel()]
  before = {n: sim._views[n].clone() for n in names}
  mask = wp.array([False, True], dtype=bool, device=sim.wp_device)
  mjwarp.reset_data(sim._wp_model, sim._wp_data, reset=mask)
  expected = {n: sim._views[n].clone() for n in names}
  for n in names:
    sim._views[n].copy_(before[n])
  sim.reset(torch.tensor([1]))
  for n in names:
    got = sim._views[n]
    assert torch.equal(got[0], before[n][0]), n  # env 0 untouched
    assert torch.equal(got[1], expected[n][1]), n
  assert float(sim._views["qpos"][1, 2]) == pytest.approx(float(sim.mj_model.qpos0[2]))
  c.step(zero_action(c))  # the reset env's state is copied in and stepped
  assert torch.isfinite(sim._views["qpos"]).all()


def test_an_env_state_swapped_into_a_used_data_steps_bitwise(pair):
  """One data per worker: an env's integration state set into a data that just
  stepped another env steps exactly as in a data of its own (G1, with contacts)."""
  import mujoco
  import numpy as np

  from focusnav.sim.mujoco_c.state import STATE_SPEC as _STATE_SPEC

  _, c = pair
  c.reset()
  for _ in range(3):
    c.step(zero_action(c))
  sim = c.sim
  m = sim._models[0]
  own, shared = mujoco.MjData(m), mujoco.MjData(m)
  mujoco.mj_setState(m, own, sim._state[0], _STATE_SPEC)
  mujoco.mj_setState(m, shared, sim._state[1], _STATE_SPEC)
  mujoco.mj_step(m, shared)  # the other env leaves its traces in the data
  mujoco.mj_setState(m, shared, sim._state[0], _STATE_SPEC)
  rng = np.random.default_rng(0)
  for _ in range(5):
    own.ctrl[:] = shared.ctrl[:] = rng.uniform(-0.3, 0.3, m.nu)
    mujoco.mj_step(m, own)
    mujoco.mj_step(m, shared)
  assert own.ncon > 0
  for field in ("qpos", "qvel", "qacc", "qacc_warmstart", "sensordata", "xpos"):
    assert np.array_equal(getattr(own, field), getattr(shared, field)), field


def test_state_layout_maps_storage_fields(pair):
  """The state-vector columns of each storage field hold that field (as checked by
  ``_StateLayout`` on construction), and the storage sees the state after a step."""
  import numpy as np

  _, c = pair
  c.step(zero_action(c))
  sim = c.sim
  lay = sim._layout
  for name in ("qpos", "qvel", "ctrl", "mocap_pos", "mocap_quat"):
    got = sim._state[:, lay.slices[name]].astype(np.float32)
    want = sim._np[name].reshape(c.num_envs, -1)
    assert np.allclose(got, want, atol=1e-6), name
  assert np.allclose(sim._state[:, lay.time], sim._np["time"], atol=1e-5)


def test_field_block_takes_every_data(pair):
  import numpy as np

  from focusnav.sim.mujoco_c.fields import FieldBlock as _FieldBlock

  _, c = pair
  datas = c.sim._datas
  block = _FieldBlock(datas, ("qpos", "geom_xpos"), {"geom_xpos": np.array([0, 2])})
  for k, d in enumerate(datas):
    row = np.empty(block.index.shape[1])
    block.take(k, row)
    assert np.array_equal(row[block.slices["qpos"]], d.qpos)
    assert np.array_equal(
      row[block.slices["geom_xpos"]], d.geom_xpos[[0, 2]].reshape(-1)
    )


def test_static_bvh_is_fit_once_and_rays_still_agree():
  """With cached maps the scene's BVH holds terrain only (foot-height scan): the C
  backend fits it once instead of every step, and the scan still matches warp."""
  warp, c = make("warp", map_source="cache"), make("mujoco-c", map_source="cache")
  rc = c.sim._sensor_context.render_context
  assert c.sim._sees_static_only(rc, c.sim._sensor_context.raycast_sensors)
  same_start(warp, c)
  step_both(warp, c)
  assert c.sim._bvh_fit is rc
  scan_w = warp.scene["foot_height_scan"].data.distances
  scan_c = c.scene["foot_height_scan"].data.distances
  assert (scan_w > 0).all()
  assert float((scan_w - scan_c).abs().max()) < 1e-3
  warp.close()
  c.close()


def test_poses_after_the_last_substep_match_warp(pair):
  """Terminations and rewards run between mjlab's last sub-step and forward() and
  read poses (root pose = xpos / xquat): stale by one sub-step on both backends."""
  warp, c = pair
  for env in (warp, c):
    env.step(zero_action(env))  # the C backend learns the sub-steps per env step
  same_start(warp, c)
  for env in (warp, c):
    for _ in range(env.cfg.decimation):
      env.sim.step()
  for name in ("body_link_pos_w", "body_link_quat_w", "root_link_vel_w"):
    a = getattr(warp.scene["robot"].data, name)
    b = getattr(c.scene["robot"].data, name)
    assert float((a - b).abs().max()) < 1e-3, name
  rw = warp.scene["robot"].data.root_link_pos_w
  rc = c.scene["robot"].data.root_link_pos_w
  q = c.sim.data.qpos[:, :3]
  assert float((rw - rc).abs().max()) < 1e-4
  assert float((rc - q).abs().max()) > 1e-6  # one sub-step behind the state


def test_backend_benchmark_writes_every_key(tmp_path):
  """A tiny run of ``focusnav bench backend`` (2 envs, one window): all JSON keys,
  positive rates, ratios consistent with them."""
  import json

  from focusnav.bench.backend import BackendBenchConfig, bench_backend

  path = tmp_path / "backend.json"
  cfg = BackendBenchConfig(
    num_envs=(2,), steps=(1,), rounds=1, terrain_rows=1, warmup=1, json=str(path)
  )
  result = bench_backend(cfg, progress=lambda _: None)
  row = json.loads(path.read_text())["2"]
  assert row == result["2"]
  for key in (
    "warp_env_steps_per_s",
    "c_env_steps_per_s",
    "c_physics_only_env_steps_per_s",
    "c_physics_lockstep_env_steps_per_s",
  ):
    assert row[key] > 0, key
  assert row["speedup"] == pytest.approx(
    row["c_env_steps_per_s"] / row["warp_env_steps_per_s"], rel=0.02
  )
  assert row["fraction_of_physics_limit"] == pytest.approx(
    row["c_env_steps_per_s"] / row["c_physics_only_env_steps_per_s"], rel=0.02
  )
  assert row["c_warp_ground_env_steps_per_s"] > 0
  assert row["cpu_ground_over_warp_ground"] == pytest.approx(
    row["c_env_steps_per_s"] / row["c_warp_ground_env_steps_per_s"], rel=0.02
  )
  assert len(row["cpu_ground_window_ratios"]) == 1
