"""Each sub-terrain has the geometry asked for, measured with MuJoCo's ray casts."""

import math

import mujoco
import numpy as np
import pytest
from mjlab.terrains import (
  BoxInvertedPyramidStairsTerrainCfg,
  BoxPyramidStairsTerrainCfg,
)
from mjlab.terrains.terrain_generator import TerrainGenerator, TerrainGeneratorCfg

from focusnav.geom_groups import PILLAR_GROUP
from focusnav.terrains.presets import (
  STAIR_HEIGHT_RANGE,
  TILE_SIZE,
  nav_terrain_cfg,
  unstructured_sub_terrains,
)
from focusnav.terrains.sub_terrains import (
  PillarForestTerrainCfg,
  PyramidSlopeTerrainCfg,
)


def build(sub, difficulty: float):
  """Compile one tile of ``sub`` at ``difficulty``; return (model, data, origin)."""
  cfg = TerrainGeneratorCfg(
    size=(TILE_SIZE, TILE_SIZE),
    num_rows=1,
    num_cols=1,
    sub_terrains={"t": sub},
    difficulty_range=(difficulty, difficulty),
    seed=3,
  )
  gen = TerrainGenerator(cfg)
  spec = mujoco.MjSpec()
  gen.compile(spec)
  model = spec.compile()
  data = mujoco.MjData(model)
  mujoco.mj_forward(model, data)
  return model, data, gen.terrain_origins[0, 0]


def heights_along_x(model, data, origin, xs, y=0.0, groups=(0,)):
  """Ground height under (origin.x + x, origin.y + y) by downward ``mujoco.mj_ray``."""
  geomgroup = np.zeros(6, dtype=np.uint8)
  geomgroup[list(groups)] = 1
  geomid = np.zeros(1, dtype=np.int32)
  heights = []
  for x in xs:
    pnt = np.array([origin[0] + x, origin[1] + y, 10.0])
    dist = mujoco.mj_ray(
      model, data, pnt, np.array([0.0, 0.0, -1.0]), geomgroup, 1, -1, geomid
    )
    heights.append(10.0 - dist if dist >= 0 else np.nan)
  return np.array(heights)


@pytest.mark.parametrize(
  "cls", [BoxPyramidStairsTerrainCfg, BoxInvertedPyramidStairsTerrainCfg]
)
def test_stair_rise(cls):
  name = "stairs_down" if cls is BoxPyramidStairsTerrainCfg else "stairs_up"
  sub = unstructured_sub_terrains(None)[name]
  assert isinstance(sub, cls)
  d = 0.8
  model, data, origin = build(sub, d)
  xs = np.arange(1.6, 4.4, 0.05)
  h = heights_along_x(model, data, origin, xs)
  steps = np.diff(h)
  rises = np.abs(steps[np.abs(steps) > 1e-3])
  expected = STAIR_HEIGHT_RANGE[0] + d * (STAIR_HEIGHT_RANGE[1] - STAIR_HEIGHT_RANGE[0])
  assert expected == pytest.approx(0.164)
  assert len(rises) >= 5
  assert rises == pytest.approx(np.full_like(rises, expected), abs=1e-4)


@pytest.mark.parametrize("inverted", [False, True])
def test_slope_angle(inverted):
  sub = PyramidSlopeTerrainCfg(slope_range_deg=(0.0, 22.0), inverted=inverted)
  model, data, origin = build(sub, 1.0)
  xs = np.linspace(1.5, 4.5, 13)
  h = heights_along_x(model, data, origin, xs, y=0.3)
  slope = np.polyfit(xs, h, 1)[0]
  angle = math.degrees(math.atan(abs(slope)))
  assert angle == pytest.approx(22.0, abs=0.01)
  assert (slope < 0) != inverted  # up-pyramid descends away from the platform


def test_gap_width_and_depth():
  sub = unstructured_sub_terrains(None)["gaps"]
  model, data, origin = build(sub, 1.0)
  xs = np.arange(0.0, 4.9, 0.002)
  h = heights_along_x(model, data, origin, xs, y=0.1)
  deep = h < -0.5
  edges = np.flatnonzero(np.diff(deep.astype(int)))
  edges = edges[: len(edges) // 2 * 2]
  widths = (edges[1::2] - edges[0::2]) * 0.002
  assert len(widths) >= 3
  assert widths == pytest.approx(np.full_like(widths, 0.30), abs=0.005)
  assert np.nanmin(h) == pytest.approx(-1.0, abs=1e-6)
  assert np.nanmax(h) == pytest.approx(0.0, abs=1e-6)


def test_forest_density_and_clearance():
  sub = PillarForestTerrainCfg(density_range=(0.02, 0.10))
  assert sub.num_pillars(1.0) == 10
  model, data, origin = build(sub, 1.0)
  pillar_geoms = [g for g in range(model.ngeom) if model.geom_group[g] == PILLAR_GROUP]
  assert len(pillar_geoms) == 10
  xy = model.geom_pos[pillar_geoms, :2] - origin[:2]
  assert (np.linalg.norm(xy, axis=1) > sub.clear_radius).all()
  assert (np.abs(xy) < TILE_SIZE / 2).all()
  top = model.geom_pos[pillar_geoms, 2] + np.where(
    model.geom_type[pillar_geoms] == mujoco.mjtGeom.mjGEOM_BOX,
    model.geom_size[pillar_geoms, 2],
    model.geom_size[pillar_geoms, 1],
  )
  assert top == pytest.approx(np.full(10, sub.height))


def test_rough_world_has_every_sub_terrain():
  cfg = nav_terrain_cfg("rough", num_rows=2)
  assert {
    "flat",
    "forest",
    "stairs_up",
    "stairs_down",
    "slope_up",
    "slope_down",
    "gaps",
    "rough",
  } <= set(cfg.sub_terrains)
  with pytest.raises(ValueError, match="unknown terrain kind"):
    nav_terrain_cfg("moon")


@pytest.mark.parametrize(
  "name", ["stairs_down", "stairs_up", "slope_down", "slope_up", "gaps", "rough"]
)
def test_every_unstructured_sub_terrain_has_obstacles_standing_on_its_surface(name):
  import mujoco

  from focusnav.terrains.presets import unstructured_sub_terrains
  from focusnav.terrains.sub_terrains import StaticObstaclesTerrainCfg

  cfg = unstructured_sub_terrains()[name]
  assert isinstance(cfg, StaticObstaclesTerrainCfg)
  cfg.size = (10.0, 10.0)
  spec = mujoco.MjSpec()
  spec.worldbody.add_body(name="terrain")
  out = cfg.function(1.0, spec, np.random.default_rng(3))
  model = spec.compile()
  data = mujoco.MjData(model)
  mujoco.mj_forward(model, data)
  ground_only = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8)  # terrain group 0
  geomid = np.zeros(1, dtype=np.int32)
  obstacles = [i for i in range(model.ngeom) if model.geom_group[i] == PILLAR_GROUP]
  assert len(obstacles) >= 0.5 * cfg.num_obstacles(1.0) > 0
  rim = [(0.0, 0.0)] + [(math.cos(a), math.sin(a)) for a in np.arange(8) * math.pi / 4]
  for i in obstacles:
    x, y, z = data.geom_xpos[i]
    size = model.geom_size[i]
    box = model.geom_type[i] == mujoco.mjtGeom.mjGEOM_BOX
    r, hz = size[0], size[2] if box else size[1]
    assert math.hypot(x - out.origin[0], y - out.origin[1]) > cfg.clear_radius
    below = []
    for dx, dy in rim:  # the ground alone (the terrain group), under the footprint
      d = mujoco.mj_ray(
        model,
        data,
        np.array([x + r * dx, y + r * dy, 50.0]),
        np.array([0, 0, -1.0]),
        ground_only,
        1,
        -1,
        geomid,
      )
      assert d >= 0
      below.append(50.0 - d)
    # Its bottom rests 5 cm into the highest ground under it; its top stands above.
    assert z - hz == pytest.approx(max(below) - 0.05, abs=1e-4)
    assert z + hz - max(below) >= cfg.height_range[0] - 1e-4


def _warp_and_mj_ray_heights(inverted: bool, fix: bool):
  """Vertical rays on a 100 x 100 grid over a 22 degree slope tile: MuJoCo Warp's
  scene-BVH rays (with or without ``fix_mesh_bounds``) and ``mujoco.mj_ray``."""
  import mujoco_warp as mjwarp
  import warp as wp

  from focusnav.sensors.raycast import geom_group_mask
  from focusnav.sim.bvh import fix_mesh_bounds

  sub = PyramidSlopeTerrainCfg(slope_range_deg=(22.0, 22.0), inverted=inverted)
  model, data, origin = build(sub, 1.0)
  g = np.linspace(0.05, 9.95, 100) - TILE_SIZE / 2
  xy = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2) + origin[:2]
  pnt = np.concatenate([xy, np.full((len(xy), 1), 10.0)], 1)
  down = np.array([0.0, 0.0, -1.0])
  geomid = np.zeros(1, dtype=np.int32)
  ref = np.array(
    [mujoco.mj_ray(model, data, p, down, None, 1, -1, geomid) for p in pnt]
  )
  m, d = mjwarp.put_model(model), mjwarp.put_data(model, data)
  rc = mjwarp.create_render_context(
    mjm=model,
    nworld=1,
    cam_res=None,
    render_rgb=None,
    render_depth=None,
    use_textures=False,
    use_shadows=False,
    enabled_geom_groups=[0],
    cam_active=[False] * model.ncam,
    use_precomputed_rays=False,
  )
  if fix:
    fix_mesh_bounds(rc, model)
  mjwarp.refit_bvh(m, d, rc)
  n = len(pnt)
  dist = wp.zeros((1, n), dtype=float)
  mjwarp.rays(
    m=m,
    d=d,
    pnt=wp.array(pnt[None].astype(np.float32), dtype=wp.vec3),
    vec=wp.array(np.tile(down, (1, n, 1)).astype(np.float32), dtype=wp.vec3),
    geomgroup=geom_group_mask((0,)),
    flg_static=True,
    bodyexclude=wp.array([-1] * n, dtype=int),
    dist=dist,
    geomid=wp.zeros((1, n), dtype=int),
    normal=wp.zeros((1, n), dtype=wp.vec3),
    rc=rc,
  )
  return dist.numpy()[0], ref


@pytest.mark.parametrize("inverted", [False, True])
def test_warp_rays_meet_the_slope_ramps_where_mj_ray_does(inverted):
  """With complete mesh bounds in the scene BVH (``focusnav.sim.bvh``) MuJoCo Warp's
  rays hit the ramps' meshes exactly where plain MuJoCo's do, next to the platform
  included (``tests/test_mjlab_api.py`` pins the upstream bounds it corrects)."""
  got, ref = _warp_and_mj_ray_heights(inverted, fix=True)
  assert (ref > 0).all()
  np.testing.assert_allclose(got, ref, atol=1e-3)


def test_upstream_mesh_bounds_leave_out_part_of_the_bowl_ramps():
  """Pin: MuJoCo Warp's own mesh bounds (half-extents centred on the geom origin, not
  on the mesh's box) make rays miss the inverted slope's ramps near the platform. When
  this fails upstream has fixed it and ``focusnav.sim.bvh`` can go."""
  got, ref = _warp_and_mj_ray_heights(True, fix=False)
  assert int((np.abs(got - ref) > 1e-3).sum()) > 100


def _geom_kinds_per_tile(cfg) -> dict[tuple[int, int], set[str]]:
  """The geom types of the generated terrain body on each tile (row, col)."""
  spec = mujoco.MjSpec()
  TerrainGenerator(cfg, device="cpu").compile(spec)
  size, rows, cols = cfg.size[0], cfg.num_rows, cfg.num_cols
  out: dict[tuple[int, int], set[str]] = {}
  for geom in spec.worldbody.find_child("terrain").geoms:
    r = int(np.floor((geom.pos[0] + rows * size / 2) / size))
    c = int(np.floor((geom.pos[1] + cols * size / 2) / size))
    if 0 <= r < rows and 0 <= c < cols:  # the border's geoms lie outside
      out.setdefault((r, c), set()).add(str(geom.type).rsplit(".", 1)[-1])
  return out


def test_the_tile_layout_names_each_tiles_sub_terrain():
  """A curriculum grid: one column per sub-terrain, difficulty rising with the row
  (the known answer). A random grid, as the evaluation worlds are: every tile named
  rough ground holds a heightfield, every slope a mesh and nothing else does, with
  the same layout on every generation of the same seed."""
  from focusnav.terrains.layout import tile_layout, tile_names
  from focusnav.terrains.presets import scenario_terrain_cfg

  cfg = nav_terrain_cfg("unstructured", num_rows=3, curriculum=True, seed=0)
  layout = tile_layout(cfg)
  names = list(cfg.sub_terrains)
  lo, hi = cfg.difficulty_range
  for r, row in enumerate(layout):
    assert [t.sub_terrain for t in row] == names
    assert all(t.difficulty == pytest.approx(lo + (hi - lo) * r / 2) for t in row)

  cfg = scenario_terrain_cfg("unstructured-static")
  names = tile_names(cfg)
  assert names == tile_names(scenario_terrain_cfg("unstructured-static"))
  assert len({n for row in names for n in row}) >= 5  # a mixed world
  geoms = _geom_kinds_per_tile(cfg)
  for (r, c), kinds in geoms.items():
    name = names[r][c]
    assert ("mjGEOM_HFIELD" in kinds) == (name in ("rough", "forest_rough")), (r, c)
    assert ("mjGEOM_MESH" in kinds) == name.startswith("slope"), (r, c)
  assert len(geoms) == cfg.num_rows * cfg.num_cols

  assert tile_names(scenario_terrain_cfg("crowd")) is None  # a world of one kind
  cfg.seed = None
  with pytest.raises(ValueError, match="without a seed"):
    tile_names(cfg)
