"""The oracle task on a tiny known scene: maps, reachability, obstacles, time, NaN."""

import math

import mujoco
import numpy as np
import pytest
import torch
from conftest import (
  PILLAR_HALF,
  PILLAR_TOP,
  PILLAR_XY,
  STEP_HEIGHT,
  assert_nan_resets_only_that_env,
)
from mjlab.envs import ManagerBasedRlEnv

from focusnav.geom_groups import PILLAR_GROUP, TERRAIN_GROUP
from focusnav.grid import BevGridCfg
from focusnav.tasks.nav.env_cfgs import GOAL, ILLEGAL_CONTACT, OBSTACLE_CONTACT
from focusnav.tasks.nav.mdp import state_blow_up

pytestmark = pytest.mark.slow  # builds simulated worlds

GRID = BevGridCfg()


def zero_action(env):
  return torch.zeros(env.num_envs, env.action_manager.total_action_dim)


def cell(x: float, y: float) -> tuple[int, int]:
  """Map indices of the cell containing yaw-frame point (x, y)."""
  r = GRID.xy_resolution
  return int((x - GRID.x_range[0]) // r), int((y - GRID.y_range[0]) // r)


def maps(env):
  return env.observation_manager.compute()["maps"]


def test_maps_see_known_step_and_pillar(known_env):
  env = known_env
  env.reset()
  env.scene["obstacle_0"].park(torch.arange(env.num_envs))
  env.step(zero_action(env))
  m = maps(env)[0]
  base_z = float(env.scene["robot"].data.root_link_pos_w[0, 2])
  assert m.shape == (2, *GRID.map_shape)
  assert float(m[0][cell(0.45, 0.05)]) == pytest.approx(0.0 - base_z, abs=1e-3)
  assert float(m[0][cell(1.45, 0.05)]) == pytest.approx(STEP_HEIGHT - base_z, abs=1e-3)
  i, j = cell(*PILLAR_XY)
  assert float(m[1, i, j]) == 0.0
  assert float(m[0, i, j]) == pytest.approx(PILLAR_TOP - base_z, abs=1e-3)
  # Exactly the pillar's footprint is non-traversable: the cells whose centres lie in
  # it (up to the 0.05 m sampling of the surface cache at its edges).
  robot = env.scene["robot"].data
  q = robot.root_link_quat_w[0]
  yaw = torch.atan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2))
  c = GRID.cell_centers()
  rel = robot.root_link_pos_w[0, :2] - env.scene.env_origins[0, :2]
  x = rel[0] + yaw.cos() * c[..., 0] - yaw.sin() * c[..., 1] - PILLAR_XY[0]
  y = rel[1] + yaw.sin() * c[..., 0] + yaw.cos() * c[..., 1] - PILLAR_XY[1]
  edge = torch.maximum(x.abs(), y.abs()) - PILLAR_HALF  # < 0 inside the pillar
  blocked = m[1] == 0
  assert bool(blocked[edge < -0.04].all()) and not bool(blocked[edge > 0.04].any())
  assert int((edge < -0.04).sum()) >= 4
  assert float(m[1][cell(PILLAR_XY[0] + PILLAR_HALF + 0.1, PILLAR_XY[1])]) == 1.0


def test_supersampled_labels_block_every_cell_the_pillar_touches(known_env):
  """The same known pillar with labels on a 4 x 4 lattice per cell: every cell the
  centre rule blocks, and every cell whose square reaches into the pillar by more
  than an eighth of a cell (less the cache's 0.05 m sampling); nothing farther than
  half a cell's diagonal (plus that sampling) from it."""
  from focusnav.tasks.nav.mdp.observations import privileged_maps

  env = known_env
  env.reset()
  env.scene["obstacle_0"].park(torch.arange(env.num_envs))
  env.step(zero_action(env))
  term = privileged_maps(None, env)
  centre = term(env, obstacle_names=("obstacle_0",))[0, 1] == 0
  lattice = term(env, obstacle_names=("obstacle_0",), supersample=4)[0, 1] == 0
  robot = env.scene["robot"].data
  q = robot.root_link_quat_w[0]
  yaw = torch.atan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2))
  c = GRID.cell_centers()
  rel = robot.root_link_pos_w[0, :2] - env.scene.env_origins[0, :2]
  x = rel[0] + yaw.cos() * c[..., 0] - yaw.sin() * c[..., 1] - PILLAR_XY[0]
  y = rel[1] + yaw.sin() * c[..., 0] + yaw.cos() * c[..., 1] - PILLAR_XY[1]
  edge = torch.maximum(x.abs(), y.abs()) - PILLAR_HALF
  r = GRID.xy_resolution
  assert bool(lattice[centre].all())  # here the pillar's sides lie near cell edges
  assert bool(lattice[edge < 3 / 8 * r - 0.05].all())
  assert not bool(lattice[edge > r / 2 * math.sqrt(2) + 0.05].any())
  with pytest.raises(ValueError, match="cache"):
    term(env, source="rays", supersample=2)


def test_moving_obstacle_mapped_at_current_pose(known_env):
  env = known_env
  env.reset()
  obstacle = env.scene["obstacle_0"]
  origin = env.scene.env_origins
  ids = torch.arange(env.num_envs)
  start = origin[:, :2] + torch.tensor([0.5, 1.5])
  end = origin[:, :2] + torch.tensor([3.0, 1.5])
  obstacle.set_trajectory(ids, start, end, torch.full((2,), 1.2), origin[:, 2])
  env.step(zero_action(env))
  assert float(maps(env)[0, 1][cell(0.45, 1.45)]) == 0.0
  for _ in range(24):
    env.step(zero_action(env))
  t = 25 * env.step_dt
  x = float(obstacle.pos_w[0, 0] - origin[0, 0])
  assert x == pytest.approx(0.5 + 1.2 * t, abs=1e-4)
  m = maps(env)[0, 1]
  assert float(m[cell(x, 1.45)]) == 0.0
  assert float(m[cell(0.45, 1.45)]) == 1.0  # where it was is free again


def test_obstacles_stay_in_tile_at_sampled_speed(known_env):
  env = known_env
  env.reset()
  obstacle = env.scene["obstacle_0"]
  half = env.command_manager.get_term(GOAL).cfg.tile_half
  prev = obstacle.pos_w[:, :2].clone()
  ratios = []
  for _ in range(40):
    env.step(zero_action(env))
    pos = obstacle.pos_w[:, :2]
    assert ((pos - env.scene.env_origins[:, :2]).abs() <= half).all()
    ratios.append((pos - prev).norm(dim=-1) / (obstacle.speed * env.step_dt))
    prev = pos.clone()
  ratios = torch.stack(ratios)
  assert obstacle.speed.min() >= 0.3 and obstacle.speed.max() <= 1.2
  # Constant speed except in the step where it turns around.
  assert (ratios - 1.0).abs().lt(1e-3).float().mean() > 0.9


def test_time_remaining_counts_down(known_env):
  env = known_env
  env.reset()
  term = env.command_manager.get_term(GOAL)
  t0 = term.command[:, 3].clone()
  assert torch.allclose(t0, term.t_max)
  for _ in range(5):
    env.step(zero_action(env))
  assert torch.allclose(term.command[:, 3], t0 - 5 * env.step_dt, atol=1e-5)
  expected = (
    term.distance0 / torch.tensor(term.cfg.speed_range[1]) + term.cfg.time_slack
  )
  assert (term.t_max >= expected - 1e-5).all()


def test_reachability_projects_goal_off_the_pillar(known_env):
  env = known_env
  env.reset()
  term = env.command_manager.get_term(GOAL)
  ids = torch.arange(env.num_envs)
  start = env.scene.env_origins.clone()
  start[:, 2] = 0.8
  target = torch.tensor(PILLAR_XY)
  direction = (target / target.norm()).expand(env.num_envs, 2)
  dist = torch.full((env.num_envs,), float(target.norm()))
  goal_xy, goal_z, moved = term._reachable_goal(start, direction, dist, ids)
  assert moved.all()
  rel = goal_xy - start[:, :2]
  # On the robot-goal line, before the pillar with the 0.3 m clearance.
  cross = rel[:, 0] * direction[:, 1] - rel[:, 1] * direction[:, 0]
  assert cross.abs().max() < 1e-5
  along = rel.norm(dim=-1)
  entry = (PILLAR_XY[0] - PILLAR_HALF) / direction[
    0, 0
  ]  # where the line enters the box
  assert (along <= entry - term.cfg.clearance + 1e-5).all()
  assert (along >= entry - term.cfg.clearance - 2 * term.cfg.line_spacing).all()
  assert goal_z.tolist() == pytest.approx([STEP_HEIGHT] * 2, abs=1e-5)  # on the step
  # A goal short of the pillar is left alone.
  short = torch.full((env.num_envs,), 1.0)
  goal_xy, _, moved = term._reachable_goal(start, direction, short, ids)
  assert not moved.any()
  assert (goal_xy - start[:, :2]).norm(dim=-1).tolist() == pytest.approx([1.0, 1.0])


def test_obstacle_contact_flags_the_touching_env_only(known_env):
  env = known_env
  env.reset()
  sensor = env.scene[OBSTACLE_CONTACT]
  obstacle = env.scene["obstacle_0"]
  ids = torch.arange(env.num_envs)
  obstacle.park(ids)
  env.step(zero_action(env))
  assert sensor.data.found.tolist() == [[False], [False]]
  # Env 0: a person-sized obstacle standing where the robot is (still).
  robot_xy = env.scene["robot"].data.root_link_pos_w[:1, :2].clone()
  obstacle.set_trajectory(
    ids[:1], robot_xy, robot_xy, torch.zeros(1), env.scene.env_origins[:1, 2]
  )
  # Env 1: the robot's pelvis put against the box pillar's -x face.
  pose = env.scene["robot"].data.root_link_pose_w[1:].clone()
  pose[:, :2] = env.scene.env_origins[1:, :2] + torch.tensor(
    [PILLAR_XY[0] - PILLAR_HALF - 0.05, PILLAR_XY[1]]
  )
  env.scene["robot"].write_root_link_pose_to_sim(pose, ids[1:])
  env.step(zero_action(env))
  assert sensor.data.found.tolist() == [[True], [True]]
  reward = env.reward_manager.get_term_cfg("obstacle_collision")
  assert reward.func(env, **reward.params).tolist() == [1.0, 1.0]


def test_illegal_contact_when_the_pelvis_touches_the_ground(known_env):
  env = known_env
  env.reset()
  env.scene["obstacle_0"].park(torch.arange(env.num_envs))
  env.step(zero_action(env))
  sensor = env.scene[ILLEGAL_CONTACT]
  assert sensor.data.found.tolist() == [[False], [False]]
  pose = env.scene["robot"].data.root_link_pose_w[1:].clone()
  pose[:, 2] = env.scene.env_origins[1:, 2] + 0.05  # pelvis on the floor
  env.scene["robot"].write_root_link_pose_to_sim(pose, torch.tensor([1]))
  env.sim.forward()
  sensor.update(0.0)
  assert sensor.data.found.tolist() == [[False], [True]]
  term = env.termination_manager.get_term_cfg("illegal_contact")
  assert term.func(env, **term.params).tolist() == [False, True]


def test_nan_in_one_env_resets_only_that_env(known_env):
  env = known_env
  log = assert_nan_resets_only_that_env(env, warmup_steps=3)
  assert log["Episode_Termination/nan_detection"] > 0
  # A finite blow-up is a failure too (large enough values turn into NaN, caught above).
  env.sim.data.qvel[0, 0] = 5.0e3
  assert state_blow_up(env).tolist() == [True, False]
  assert env.termination_manager.get_term_cfg("state_blow_up").time_out is False


def test_episode_metrics_of_a_finished_episode(known_env):
  env = known_env
  env.reset()
  term = env.command_manager.get_term(GOAL)
  n_log = len(term.episode_log)
  steps = 0
  for _ in range(400):
    steps += 1
    _, _, terminated, timed_out, _ = env.step(zero_action(env))
    if terminated[0] or timed_out[0]:
      break
  done = term.episode_log[n_log:]
  ep = next(e for e in done if abs(e["duration_s"] - steps * env.step_dt) < 1e-5)
  assert ep["failed"] == float(bool(terminated[0]))
  assert 0.0 < ep["stability"] < 1.0  # a standing-then-falling robot wobbles
  assert 0.0 <= ep["traverse_rate"] <= 1.0
  assert ep["success"] == 0.0


def test_cached_maps_agree_with_per_step_rays_on_the_rough_world():
  """The same seeded run twice, maps from per-step rays and from the static cache."""
  from focusnav.tasks.nav.env_cfgs import oracle_env_cfg

  runs = {}
  for source in ("rays", "cache"):
    cfg = oracle_env_cfg(
      "rough", num_obstacles=2, play=True, num_rows=1, map_source=source
    )
    cfg.scene.num_envs = 9
    cfg.scene.terrain.max_init_terrain_level = 0
    cfg.seed = 0
    env = ManagerBasedRlEnv(cfg, device="cpu")
    env.reset()
    runs[source] = []
    for _ in range(3):
      runs[source].append(maps(env).clone())
      env.step(zero_action(env))
    env.close()
  for a, b in zip(runs["rays"], runs["cache"], strict=True):
    # Nearest samples of a 0.05 m grid: cells whose centre is within 3.5 cm of an
    # edge (gap rims, pillar faces) or on bumpy ground may differ, nothing else.
    close = ((a[:, 0] - b[:, 0]).abs() < 0.02).float()
    same = (a[:, 1] == b[:, 1]).float()
    assert close.mean() > 0.98 and close.mean((1, 2)).min() > 0.95
    assert same.mean() > 0.98 and same.mean((1, 2)).min() > 0.97


def test_cached_maps_need_no_per_step_rays(known_env):
  """With the cache no map rays are cast per step (the scene's BVH keeps only the
  foot-height scan's terrain group); the cache build and the reachability rays cast
  through a BVH of their own, built for terrain and pillars."""
  from focusnav.sensors import raycast

  assert "map_rays" not in known_env.scene.sensors
  groups, _, _ = raycast._OWN_CONTEXTS[known_env.sim]
  assert {TERRAIN_GROUP, PILLAR_GROUP} <= groups
  known_env.step(zero_action(known_env))
  assert torch.isfinite(maps(known_env)).all()


@pytest.mark.parametrize("radius", [0, 1, 3])
def test_window_max_is_stride_one_max_pool(radius):
  import torch.nn.functional as F

  from focusnav.tasks.nav.mdp.observations import window_max

  x = torch.randn(3, 40, 37)
  x[0, 5, 5] = -1e3  # void / obstacle cells enter as -1e3
  pooled = F.max_pool2d(x.unsqueeze(1), 2 * radius + 1, stride=1, padding=radius)
  assert torch.equal(window_max(x, radius), pooled.squeeze(1))


def test_overlapping_obstacles_draw_the_highest_top():
  """Two moving obstacles over the same cells (one over a void cell): the windowed
  drawing equals drawing them one after the other over the whole map."""
  import math
  from types import SimpleNamespace

  from focusnav.tasks.nav.mdp.observations import privileged_maps

  grid = BevGridCfg()
  h, w = grid.map_shape
  centres = grid.cell_centers()
  pos = torch.tensor([[0.3, -0.2, 0.8]])
  yaw = 0.4
  c, s = torch.full((1, 1, 1), math.cos(yaw)), torch.full((1, 1, 1), math.sin(yaw))
  xy = torch.stack(
    [
      pos[:, None, None, 0] + c * centres[..., 0] - s * centres[..., 1],
      pos[:, None, None, 1] + s * centres[..., 0] + c * centres[..., 1],
    ],
    dim=-1,
  )
  top = torch.full((1, h, w), 0.1)
  top[0, 20, 20] = math.nan  # a void cell under both
  top[0, 21, 20] = 0.7  # ground higher than the box top
  obstacle = torch.zeros(1, h, w, dtype=torch.bool)

  def ob(shape, size, at):
    cfg = SimpleNamespace(shape=shape, size=size)
    return SimpleNamespace(cfg=cfg, pos_w=torch.tensor([at]))

  cx, cy = (float(v) for v in xy[0, 20, 20])
  scene = {
    "a": ob("cylinder", (0.25, 0.85), (cx + 0.05, cy, 0.0)),  # top 1.7
    "b": ob("box", (0.35, 0.25, 0.3), (cx - 0.1, cy + 0.05, 0.0)),  # top 0.6
  }
  ref_top, ref_obs = top.clone(), obstacle.clone()
  for o in scene.values():  # sequential, whole map
    rel = xy - o.pos_w[:, None, None, :2]
    if o.cfg.shape == "cylinder":
      inside = rel.square().sum(-1) <= o.cfg.size[0] ** 2
    else:
      inside = (rel[..., 0].abs() <= o.cfg.size[0]) & (
        rel[..., 1].abs() <= o.cfg.size[1]
      )
    o_top = o.pos_w[0, 2] + 2 * o.cfg.size[-1]
    above = inside & ((o_top > ref_top) | torch.isnan(ref_top))
    ref_top = torch.where(above, o_top, ref_top)
    ref_obs |= above
  term = privileged_maps.__new__(privileged_maps)
  term._shapes = None
  env = SimpleNamespace(scene=scene)
  got_top, got_obs = term._draw_obstacles(
    env, ("a", "b"), grid, xy, top.clone(), obstacle.clone(), pos, c, s
  )
  assert torch.equal(got_obs, ref_obs) and int(ref_obs.sum()) > 20
  assert torch.equal(
    torch.nan_to_num(got_top, nan=-9), torch.nan_to_num(ref_top, nan=-9)
  )
  assert float(got_top[0, 20, 20]) == pytest.approx(1.7)  # void -> highest top


@pytest.mark.parametrize("backend", ["warp", "mujoco-c"])
def test_moving_obstacles_stand_on_the_ground_of_every_sub_terrain(backend):
  """On slopes, stairs and gaps the obstacles' bottoms follow the highest ground under
  their footprints (the centre and eight rim points) as they move: within 3 cm of the
  terrain found by plain MuJoCo's ``mj_ray`` at those points, at every env step, on
  every tile (the obstacles cast MuJoCo Warp's rays, or on the C backend Embree's,
  different code paths)."""
  from focusnav.obstacles.moving import footprint_samples
  from focusnav.tasks.nav.env_cfgs import oracle_env_cfg
  from focusnav.terrains.presets import unstructured_sub_terrains

  kinds = ("slope_down", "slope_up", "stairs_down", "stairs_up", "gaps")
  cfg = oracle_env_cfg("unstructured", num_obstacles=2, play=True, num_rows=1)
  gen = cfg.scene.terrain.terrain_generator
  bare = unstructured_sub_terrains(None)  # no static obstacles to stand on
  gen.sub_terrains = {k: v for k, v in bare.items() if k in kinds}
  gen.num_cols = len(gen.sub_terrains)
  gen.curriculum = True  # one column per sub-terrain, in order
  gen.difficulty_range = (1.0, 1.0)
  cfg.scene.num_envs = 10
  cfg.sim.backend = backend
  env = ManagerBasedRlEnv(cfg, device="cpu")
  try:
    env.reset()
    term = env.command_manager.get_term(GOAL)
    assert (term._cpu_ground() is not None) == (backend == "mujoco-c")
    model = env.sim.mj_model
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)  # the terrain is static: any world's poses do
    terrain = np.zeros(6, dtype=np.uint8)
    terrain[TERRAIN_GROUP] = 1
    geomid = np.zeros(1, dtype=np.int32)
    down = np.array([0.0, 0.0, -1.0])

    def ground_under(points: np.ndarray) -> float:
      tops = []
      for x, y in points:
        d = mujoco.mj_ray(
          model, data, np.array([x, y, 20.0]), down, terrain, 1, -1, geomid
        )
        tops.append(20.0 - d if d >= 0 else -np.inf)
      return max(tops)

    names = ("obstacle_0", "obstacle_1")
    rims = {n: footprint_samples(env.scene[n].cfg).numpy() for n in names}
    col = env.scene.terrain.terrain_types.cpu()
    seen = {list(gen.sub_terrains)[int(c)] for c in col}
    errors, heights = [], []
    for _ in range(25):
      env.step(zero_action(env))
      for n in names:
        pos = env.scene[n].pos_w.cpu().numpy()
        for e in range(env.num_envs):
          errors.append(abs(pos[e, 2] - ground_under(pos[e, :2] + rims[n])))
        heights.append(pos[:, 2].copy())
    assert seen == set(kinds)
    assert max(errors) < 0.03
    z = np.stack(heights)
    assert float((z.max(0) - z.min(0)).max()) > 0.1  # they ride up and down
  finally:
    env.close()


def test_surface_cache_sees_no_void_on_stairs():
  """Abutting boxes share edges on 5 cm multiples, where a vertical MuJoCo Warp ray
  hits neither; the cache's grid sits half a cell off them, so a stairs tile (boxes
  only, no gaps) has ground under every cache point."""
  from focusnav.tasks.nav.env_cfgs import scenario_env_cfg
  from focusnav.tasks.nav.mdp.observations import _surface_cache

  cfg = scenario_env_cfg("stairs-16cm", num_envs=1, num_rows=1)
  cfg.sim.backend = "mujoco-c"
  env = ManagerBasedRlEnv(cfg, device="cpu")
  try:
    env.reset()
    cache = _surface_cache(env.sim, 0.05)
    g = torch.arange(-4.5, 4.5, 0.05)
    gx, gy = torch.meshgrid(g, g, indexing="ij")
    top, _ = cache.sample(torch.stack([gx, gy], -1) + env.scene.env_origins[0, :2])
    assert int(torch.isnan(top).sum()) == 0
    assert float(top.max() - top.min()) > 0.5  # the stairs are there
  finally:
    env.close()


def test_a_rebuilt_world_takes_its_static_surface_from_the_first_cast(monkeypatch):
  """``StaticSurfaceCache.of``: a second env of the same world gets the first one's
  surface (equal tensors, copies) without casting it again; another resolution or a
  changed static geom is another world."""
  from focusnav.sensors import static_map
  from focusnav.tasks.nav.env_cfgs import scenario_env_cfg
  from focusnav.tasks.nav.mdp.observations import _surface_cache

  Cache = static_map.StaticSurfaceCache
  casts = []
  init = Cache.__init__
  monkeypatch.setattr(
    Cache, "__init__", lambda self, *a, **k: casts.append(1) or init(self, *a, **k)
  )
  monkeypatch.setattr(static_map, "_MEMO", static_map.OrderedDict())
  key = static_map.static_world_key
  groups = ((TERRAIN_GROUP,), (PILLAR_GROUP,))
  surfaces = []
  for _ in range(2):
    cfg = scenario_env_cfg("flat-static", num_envs=1, num_rows=1)
    cfg.sim.backend = "mujoco-c"
    env = ManagerBasedRlEnv(cfg, device="cpu")
    try:
      env.reset()
      surfaces.append(_surface_cache(env.sim, 0.05))
      assert len(casts) == 1  # the first env cast it, the second did not
      k0 = key(env.sim, 0.05, *groups)
      assert key(env.sim, 0.1, *groups) != k0
      m = env.sim.mj_model
      pillar = int(np.nonzero(m.geom_group == PILLAR_GROUP)[0][0])
      m.geom_size[pillar, 0] += 0.01
      assert key(env.sim, 0.05, *groups) != k0
      m.geom_size[pillar, 0] -= 0.01
    finally:
      env.close()
  first, second = surfaces
  assert first is not second
  torch.testing.assert_close(first.top, second.top, rtol=0, atol=0, equal_nan=True)
  assert torch.equal(first.obstacle, second.obstacle) and bool(first.obstacle.any())
  assert torch.equal(first.origin, second.origin) and first.shape == second.shape
  second.top.fill_(0.0)  # a copy: what the next env of this world gets is unchanged
  (stored,) = static_map._MEMO.values()
  torch.testing.assert_close(stored["top"], first.top, rtol=0, atol=0, equal_nan=True)


def test_a_failure_costs_the_fall_penalty(known_env):
  """Per-step reward rates (weight x value, before dt) of the fall penalty: env 1's
  pelvis on the floor terminates it (illegal contact), env 0 stands; there is no
  survival term."""
  from focusnav.tasks.nav.env_cfgs import FALL_WEIGHT

  env = known_env
  env.reset()
  env.scene["obstacle_0"].park(torch.arange(env.num_envs))
  env.step(zero_action(env))
  pose = env.scene["robot"].data.root_link_pose_w[1:].clone()
  pose[:, 2] = env.scene.env_origins[1:, 2] + 0.05
  env.scene["robot"].write_root_link_pose_to_sim(pose, torch.tensor([1]))
  env.sim.forward()
  _, _, terminated, timed_out, _ = env.step(zero_action(env))
  assert terminated.tolist() == [False, True] and not timed_out.any()
  names = env.reward_manager.active_terms
  rates = env.reward_manager._step_reward
  assert "alive" not in names
  assert rates[:, names.index("fall")].tolist() == [0.0, FALL_WEIGHT]


def test_shaping_terms_on_the_env_read_the_step_state(known_env):
  """Gallant's terms through mjlab's reward manager, by hand: both robots pushed at
  0.5 m/s along +x, env 0's goal 3 m ahead (velocity direction ~1, no stall), env
  1's 3 m behind (~-1, no stall: 0.5 m/s is in the band); a second step with the
  goals moved on top of the robots pays 1 in both and no stall."""
  from focusnav.tasks.nav.mdp import no_moving_termination

  env = known_env
  ids = torch.arange(env.num_envs)
  env.reset()
  env.scene["obstacle_0"].park(ids)
  robot = env.scene["robot"]
  term = env.command_manager.get_term(GOAL)
  here = robot.data.root_link_pos_w[:, :2].clone()
  term.set_goal(ids, here + torch.tensor([[3.0, 0.0], [-3.0, 0.0]]))
  vel = torch.zeros(env.num_envs, 6)
  vel[:, 0] = 0.5
  robot.write_root_link_velocity_to_sim(vel, env_ids=ids)
  env.step(zero_action(env))
  v = robot.data.root_link_lin_vel_w[:, :2]
  r = _rates(env, ("velocity_direction", "stall"))
  speed = v.norm(dim=-1)
  to_goal = term.goal_w[:, :2] - robot.data.root_link_pos_w[:, :2]
  cos = (v * to_goal).sum(-1) / speed.clamp(min=0.2) / to_goal.norm(dim=-1)
  torch.testing.assert_close(r["velocity_direction"], 2.0 * cos)
  assert (
    float(r["velocity_direction"][0]) > 1.0 and float(r["velocity_direction"][1]) < -1.0
  )
  band = ((speed < 0.4) | (speed > 0.8)).float()
  torch.testing.assert_close(r["stall"], -1.0 * band)
  # Not moving: 4 s on the clock (time_left spent), still at the start.
  term.time_left[:] = term.t_max - 4.5
  term.start_w[:, :2] = robot.data.root_link_pos_w[:, :2]
  term.start_w[1, 0] -= 1.5  # env 1 started 1.5 m back: it moved
  term.reached[:] = False
  term.turn_time[:] = 0.0
  assert no_moving_termination(env, GOAL).tolist() == [True, False]
  term.turn_time[0] = 1.0  # env 0 was granted 1 s to turn: not yet
  assert no_moving_termination(env, GOAL).tolist() == [False, False]


def _rates(env, names):
  active = env.reward_manager.active_terms
  rates = env.reward_manager._step_reward
  return {n: rates[:, active.index(n)] for n in names}


def test_gait_rewards_act_while_the_goal_is_far_and_stand_at_it(known_env):
  """mjlab's gait terms on the goal command: a sliding robot (feet in contact,
  moving) pays foot slip and clearance while its goal is far (env 0) and not once
  it stands at its goal (env 1); the posture term holds it to its standing pose
  there (tighter std, lower value for the same bent pose)."""
  env = known_env
  ids = torch.arange(env.num_envs)
  env.reset()
  env.scene["obstacle_0"].park(ids)
  robot = env.scene["robot"]
  here = robot.data.root_link_pos_w[:, :2].clone()
  term = env.command_manager.get_term(GOAL)
  term.set_goal(ids, here + torch.tensor([[3.0, 0.0], [0.1, 0.0]]))
  gait = env.command_manager.get_command("gait")
  assert float(gait[0, 0]) > 0.05 and float(gait[1, 0]) == 0.0
  joints = robot.data.default_joint_pos.clone() + 0.2
  robot.write_joint_state_to_sim(joints, torch.zeros_like(joints), env_ids=ids)
  vel = torch.zeros(env.num_envs, 6)
  vel[:, 0] = 1.0
  robot.write_root_link_velocity_to_sim(vel, env_ids=ids)
  env.step(zero_action(env))
  r = _rates(env, ("foot_slip", "foot_clearance", "pose"))
  assert float(r["foot_slip"][0]) < 0.0 and float(r["foot_slip"][1]) == 0.0
  assert float(r["foot_clearance"][0]) < 0.0 and float(r["foot_clearance"][1]) == 0.0
  assert float(r["pose"][1]) < float(r["pose"][0])


def test_eq3_reads_e_yaw_and_the_yaw_rate_at_one_step(known_env):
  """The orientation reward reads e_yaw at the state the step led to, as omega_yaw:
  a robot spun in place at 3 rad/s with its goal to its left (the command's e_yaw,
  a step older, is 0.06 rad off)."""
  from focusnav.tasks.nav.mdp.commands import goal_in_yaw_frame, heading_error

  env = known_env
  ids = torch.arange(env.num_envs)
  env.reset()
  env.scene["obstacle_0"].park(ids)
  robot = env.scene["robot"]
  term = env.command_manager.get_term(GOAL)
  here = robot.data.root_link_pos_w[:, :2].clone()
  term.set_goal(ids, here + torch.tensor([0.0, 2.0]))
  vel = torch.zeros(env.num_envs, 6)
  vel[:, 5] = 3.0  # yaw rate [rad/s]
  robot.write_root_link_velocity_to_sim(vel, env_ids=ids)
  old_e = term.command[:, 2].clone()
  env.step(zero_action(env))
  data = robot.data
  p_now = goal_in_yaw_frame(term.goal_w, data.root_link_pos_w, data.root_link_quat_w)
  w = data.root_link_ang_vel_b[:, 2]
  got = -torch.log(_rates(env, ("orientation",))["orientation"] / 0.5)  # |e - w|
  now = (heading_error(p_now) - w).abs()
  stale = (old_e - w).abs()
  assert (got - now).abs().max() < 0.02
  assert (stale - now).abs().min() > 0.04


def test_a_goal_projected_onto_its_start_is_drawn_again(known_env, monkeypatch):
  """A goal that the reachability projection leaves within 1 m of the start would
  succeed at once: it is drawn again (here the first draw is forced onto the start)."""
  env = known_env
  env.reset()
  term = env.command_manager.get_term(GOAL)
  real = term._reachable_goal
  calls = []

  def first_onto_the_start(start, direction, dist, env_ids):
    calls.append(len(env_ids))
    xy, z, moved = real(start, direction, dist, env_ids)
    if len(calls) == 1:
      xy = start[:, :2].clone()
    return xy, z, moved

  monkeypatch.setattr(term, "_reachable_goal", first_onto_the_start)
  ids = torch.arange(env.num_envs)
  term._resample_command(ids)
  assert calls[0] == env.num_envs and len(calls) >= 2
  assert calls[1] == env.num_envs  # every env's first goal fell on its start
  away = (term.goal_w[:, :2] - term.start_w[:, :2]).norm(dim=-1)
  assert bool((away >= term.cfg.min_goal_distance).all()), away


def test_every_goal_has_a_path_in_the_pillar_forests():
  """Protocol v2: a goal the static world gives no path to (walled in by the dilated
  pillars) is drawn again, so every episode is one a policy can finish."""
  from focusnav.tasks.nav.env_cfgs import scenario_env_cfg
  from focusnav.workflows.common import build_env

  cfg = scenario_env_cfg("flat-static", num_envs=32, num_rows=5)
  cfg.sim.backend = "mujoco-c"
  env = build_env(cfg, "cpu")
  try:
    from focusnav.evaluation.harness import _place_on_tile, num_tiles
    from focusnav.planning.geodesic import distance_from_field

    base = env.unwrapped
    term = base.command_manager.get_term(GOAL)
    ids = torch.arange(32)
    tiles = num_tiles(env)
    for r in range(8):  # every tile, several goals each
      for e in range(32):
        _place_on_tile(base, e, (r * 32 + e) % tiles)
      env.reset()
      centre = term.tile_center_w
      geo = distance_from_field(
        term.geodesic_field(ids), term.start_w[:, :2] - centre,
        term.goal_w[:, :2] - centre, term.cfg.tile_half, term.cfg.metric_cell,
        term.cfg.clearance, fallback=False,
      )  # fmt: skip
      assert torch.isfinite(geo).all(), geo
      assert torch.allclose(term.geodesic0, geo)
  finally:
    env.close()
