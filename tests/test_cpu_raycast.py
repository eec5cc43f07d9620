"""The CPU ray caster against analytic geometry and against ``mujoco.mj_multiRay``."""

import math

import mujoco
import numpy as np
import pytest
from tessellation_check import check_tessellated_cast

from focusnav.sim import ray_primitives as rp
from focusnav.sim.cpu_raycast import (
  CpuRayCaster,
  StaticWorld,
  cylinder_sides,
  cylinder_triangles,
  hfield_triangles,
)

SCENE = """
<mujoco>
  <asset>
    <hfield name="bumps" nrow="12" ncol="15" size="1.5 1.2 0.3 0.2"/>
    <mesh name="wedge" vertex="0 0 0  1 0 0  0 1 0  0 0 1  1 0 0.5  0 1 0.5"/>
  </asset>
  <worldbody>
    <geom name="floor" type="box" size="6 6 0.05" pos="0 0 -0.05"/>
    <geom name="rough" type="hfield" hfield="bumps" pos="3 0 0"/>
    <geom name="ramp" type="mesh" mesh="wedge" pos="-3 1 0" euler="0 0 30"/>
    <geom name="pillar" type="cylinder" size="0.3 0.8" pos="0 2.5 0.8"/>
    <geom name="twin" type="cylinder" size="0.25 0.6" pos="0.5 2.6 0.6"/>
    <geom name="tilted" type="cylinder" size="0.2 0.5" pos="-2 -2 0.6" euler="40 10 0"/>
    <geom name="ball" type="sphere" size="0.4" pos="1.5 -2.5 0.4"/>
    <geom name="post" type="capsule" size="0.15 0.6" pos="-1 -3 0.75"/>
    <geom name="crate" type="box" size="0.3 0.4 0.5" pos="2 2 0.5" euler="0 0 25"/>
    <geom name="ghost" type="box" size="0.5 0.5 0.5" pos="0 -1.5 0.5" rgba="1 1 1 0"/>
    <geom name="hidden" type="box" size="0.5 0.5 0.5" pos="-2 0.5 0.5" group="2"/>
    <body name="person" mocap="true" pos="1 0.5 0.85">
      <geom name="person" type="cylinder" size="0.25 0.85" group="4"/>
    </body>
    <body name="cart" mocap="true" pos="-1 1 0.3" euler="0 0 15">
      <geom name="cart" type="box" size="0.35 0.25 0.3" group="4"/>
    </body>
    <body name="robot" pos="0 0 1.0">
      <freejoint/>
      <geom name="torso" type="capsule" size="0.1 0.2" group="3"/>
      <body name="arm" pos="0.25 0 0">
        <joint type="hinge" axis="0 1 0"/>
        <geom name="arm" type="capsule" size="0.05 0.2" fromto="0 0 0 0.4 0 -0.2"
              group="3"/>
        <geom name="hand" type="sphere" size="0.07" pos="0.4 0 -0.2" group="3"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

GROUPS = (0, 4)
GROUPS_SELF = (0, 3, 4)


@pytest.fixture(scope="module")
def scene():
  m = mujoco.MjModel.from_xml_string(SCENE)
  adr = m.hfield_adr[0]
  rng = np.random.default_rng(3)
  n = m.hfield_nrow[0] * m.hfield_ncol[0]
  m.hfield_data[adr : adr + n] = rng.uniform(0.0, 1.0, n)
  d = mujoco.MjData(m)
  d.qpos[3:7] = [math.cos(0.2), 0.0, 0.0, math.sin(0.2)]
  d.qpos[7] = 0.4
  mujoco.mj_forward(m, d)
  return m, d


def sphere_rays(n: int, seed: int) -> np.ndarray:
  rng = np.random.default_rng(seed)
  v = rng.normal(size=(n, 3))
  return v / np.linalg.norm(v, axis=1, keepdims=True)


def multiray(m, d, origin, dirs, groups, bodyexclude, cutoff):
  mask = np.zeros(6, dtype=np.uint8)
  mask[list(groups)] = 1
  n = dirs.shape[0]
  geomid = np.zeros(n, dtype=np.int32)
  dist = np.zeros(n)
  mujoco.mj_multiRay(
    m,
    d,
    origin,
    dirs.ravel().copy(),
    mask,
    1,
    bodyexclude,
    geomid,
    dist,
    None,
    n,
    cutoff,
  )
  return dist, geomid


# -- primitives against hand computation ------------------------------------------


def test_primitive_distances_by_hand():
  o = np.array([[-5.0, 0.0, 0.0], [0.0, 0.0, 5.0], [0.0, 3.0, 0.0], [-5.0, 2.0, 0.0]])
  d = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
  np.testing.assert_allclose(rp.ray_sphere(o, d, 1.0), [4.0, 4.0, 2.0, np.inf])
  # Cylinder r = 1, h = 2: side at x = -1, cap at z = 2, side at y = 1.
  np.testing.assert_allclose(rp.ray_cylinder(o, d, 1.0, 2.0), [4.0, 3.0, 2.0, np.inf])
  # Capsule r = 1, h = 2: the top sphere reaches z = 3.
  np.testing.assert_allclose(rp.ray_capsule(o, d, 1.0, 2.0), [4.0, 2.0, 2.0, np.inf])
  np.testing.assert_allclose(
    rp.ray_box(o, d, np.array([1.0, 0.5, 2.0])), [4.0, 3.0, 2.5, np.inf]
  )
  # From inside: the way out.
  np.testing.assert_allclose(rp.ray_box(np.zeros((1, 3)), d[:1], np.ones(3)), [1.0])
  np.testing.assert_allclose(
    rp.ray_plane(o[1:2], d[1:2], np.array([0.0, 0.0, 0.0])), [5.0]
  )


def test_primitives_match_mujoco_ray_per_geom():
  rng = np.random.default_rng(0)
  for kind, size in (
    (mujoco.mjtGeom.mjGEOM_SPHERE, [0.4, 0, 0]),
    (mujoco.mjtGeom.mjGEOM_CAPSULE, [0.2, 0.5, 0]),
    (mujoco.mjtGeom.mjGEOM_CYLINDER, [0.3, 0.6, 0]),
    (mujoco.mjtGeom.mjGEOM_BOX, [0.3, 0.5, 0.2]),
  ):
    size = np.array(size, dtype=np.float64)
    pos = rng.normal(size=3)
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, quat)
    origin = pos + rng.normal(size=3) * 2.0
    aim = pos + rng.normal(size=(400, 3)) * 0.5 - origin
    dirs = aim / np.linalg.norm(aim, axis=1, keepdims=True)
    ours = rp.ray_geom(int(kind), size, pos, mat.reshape(3, 3), origin, dirs)
    ref = np.array(
      [mujoco.mju_rayGeom(pos, mat, size, origin, v, int(kind)) for v in dirs]
    )
    ref[ref < 0] = np.inf
    assert (np.isfinite(ours) == np.isfinite(ref)).all(), kind
    assert np.isfinite(ours).sum() > 50
    hit = np.isfinite(ref)
    np.testing.assert_allclose(ours[hit], ref[hit], atol=1e-9)


def test_mixed_pairs_equal_one_geom_at_a_time():
  rng = np.random.default_rng(5)
  types = np.array([2, 3, 5, 6, 5, 2])
  sizes = np.abs(rng.normal(size=(6, 3))) + 0.1
  pos = rng.normal(size=(6, 3))
  rot = np.stack([np.linalg.qr(rng.normal(size=(3, 3)))[0] for _ in range(6)])
  origin = np.array([0.0, 0.0, 3.0])
  aim = pos - origin + rng.normal(size=(6, 3)) * 0.1
  dirs = aim / np.linalg.norm(aim, axis=1, keepdims=True)
  batch = rp.ray_geoms(types, sizes, pos, rot, origin, dirs)
  one = [
    rp.ray_geom(types[i], sizes[i], pos[i], rot[i], origin, dirs[i : i + 1])[0]
    for i in range(6)
  ]
  np.testing.assert_allclose(batch, one)
  assert np.isfinite(batch).sum() >= 4


def test_heightfield_triangles_follow_mujoco(scene):
  m, d = scene
  verts, faces = hfield_triangles(m, 0, d.geom_xpos[1], d.geom_xmat[1].reshape(3, 3))
  nr, nc = m.hfield_nrow[0], m.hfield_ncol[0]
  n_ring = 2 * (nr - 1) + 2 * (nc - 1)
  assert faces.shape[0] == 2 * (nr - 1) * (nc - 1) + 2 * n_ring + n_ring - 2
  # The corner vertex (row 0, col 0) sits at (-sx, -sy, h * top) about the geom.
  sx, sy, top, _ = m.hfield_size[0]
  np.testing.assert_allclose(
    verts[0], d.geom_xpos[1] + [-sx, -sy, m.hfield_data[0] * top], atol=1e-12
  )


# -- the whole caster against mj_multiRay -----------------------------------------


def assert_same_as_multiray(m, d, origin, dirs, groups, bodyexclude, cutoff=30.0):
  caster = CpuRayCaster(m, groups, bodyexclude)
  xmat = d.geom_xmat.reshape(-1, 3, 3)
  ours, ours_geom = caster.cast_env(origin, dirs, d.geom_xpos, xmat, cutoff)
  ref, ref_geom = multiray(m, d, origin, dirs, groups, bodyexclude, cutoff)
  assert ((ours >= 0) == (ref >= 0)).all()
  hit = ref >= 0
  assert hit.sum() > 0.3 * len(dirs)
  np.testing.assert_allclose(ours[hit], ref[hit], atol=1e-4)
  assert (ours_geom[hit] == ref_geom[hit]).mean() > 0.999
  return ours_geom, ref_geom


def test_world_from_above_matches_multiray(scene):
  m, d = scene
  dirs = sphere_rays(20000, 1)
  dirs = dirs[dirs[:, 2] < 0.2]
  geoms, _ = assert_same_as_multiray(m, d, np.array([0.1, 0.2, 2.5]), dirs, GROUPS, -1)
  names = {
    mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)
    for g in np.unique(geoms)
    if g >= 0
  }
  # Every kind of surface was hit, and nothing transparent or outside the groups.
  assert {
    "floor",
    "rough",
    "ramp",
    "pillar",
    "twin",
    "ball",
    "post",
    "crate",
    "person",
  } <= names
  assert names.isdisjoint({"ghost", "hidden", "torso", "arm", "hand"})


def test_grazing_rays_between_pillars_match_multiray(scene):
  """Near-horizontal rays from low down: the proxies' corners, two pillars whose
  proxies overlap, and the tilted pillar."""
  m, d = scene
  world = CpuRayCaster(m, GROUPS).static
  twin = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "twin")
  ball = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "ball")
  assert world._overlapping[twin] and not world._overlapping[ball]
  rng = np.random.default_rng(2)
  az = rng.uniform(0, 2 * np.pi, 20000)
  el = rng.uniform(-0.15, 0.05, 20000)
  dirs = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], 1)
  assert_same_as_multiray(m, d, np.array([-1.2, -1.0, 0.45]), dirs, GROUPS, -1)


def test_self_occlusion_and_the_excluded_body_match_multiray(scene):
  m, d = scene
  torso = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "robot")
  dirs = sphere_rays(20000, 4)
  geoms, _ = assert_same_as_multiray(
    m, d, d.xpos[torso] + [0.0, 0.0, 0.25], dirs, GROUPS_SELF, torso
  )
  arm = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "arm")
  torso_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "torso")
  assert (geoms == arm).any() and not (geoms == torso_geom).any()


def test_moving_geoms_are_cast_at_their_current_pose(scene):
  m, d0 = scene
  d = mujoco.MjData(m)
  d.qpos[:] = d0.qpos
  person = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "person")
  d.mocap_pos[m.body_mocapid[person]] = [-0.5, -0.5, 0.85]
  mujoco.mj_forward(m, d)
  origin = np.array([-3.0, -0.5, 1.0])
  dirs = np.array([[1.0, 0.0, 0.0]])
  caster = CpuRayCaster(m, GROUPS)
  dist, geom = caster.cast_env(
    origin, dirs, d.geom_xpos, d.geom_xmat.reshape(-1, 3, 3), 30.0
  )
  # The person's cylinder (r = 0.25) now stands at x = -0.5: hit at x = -0.75.
  np.testing.assert_allclose(dist, [2.25], atol=1e-9)
  assert geom[0] == mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "person")
  assert_same_as_multiray(m, d, origin, sphere_rays(5000, 5), GROUPS, -1)


def test_cutoff_makes_far_hits_misses(scene):
  m, d = scene
  dirs = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
  caster = CpuRayCaster(m, GROUPS)
  dist, _ = caster.cast_env(
    np.array([-5.0, -0.5, 0.5]), dirs, d.geom_xpos, d.geom_xmat.reshape(-1, 3, 3), 1.0
  )
  assert dist[0] == -1.0 and dist[1] == pytest.approx(0.5, abs=1e-6)


def test_a_world_with_an_unsupported_static_geom_is_refused():
  m = mujoco.MjModel.from_xml_string(
    '<mujoco><worldbody><geom type="ellipsoid" size="1 2 3"/></worldbody></mujoco>'
  )
  d = mujoco.MjData(m)
  mujoco.mj_kinematics(m, d)
  with pytest.raises(ValueError, match="does not support"):
    StaticWorld(m, d, (0,))


# -- tessellated cylinders ---------------------------------------------------------


def test_cylinder_sides_keep_the_sagitta_within_the_tolerance():
  # r = 0.3 m, 2 mm: acos(1 - 0.002 / 0.3) = 0.11556, pi / 0.11556 = 27.19 -> 28.
  assert cylinder_sides(0.3, 2e-3) == 28
  for r in (0.05, 0.15, 0.3, 1.0):
    n = cylinder_sides(r, 2e-3)
    assert r * (1 - math.cos(math.pi / n)) <= 2e-3
    assert n == 8 or r * (1 - math.cos(math.pi / (n - 1))) > 2e-3
  assert cylinder_sides(1e-3, 2e-3) == 8
  with pytest.raises(ValueError, match="curved_tolerance"):
    cylinder_sides(0.3, 0.0)


def test_cylinder_triangles_are_an_inscribed_closed_prism():
  rot = np.eye(3)
  verts, faces = cylinder_triangles(0.3, 0.8, np.array([1.0, 2.0, 0.8]), rot, 2e-3)
  n = 28
  assert verts.shape == (2 * n + 2, 3) and faces.shape == (4 * n, 3)
  ring = np.hypot(verts[: 2 * n, 0] - 1.0, verts[: 2 * n, 1] - 2.0)
  np.testing.assert_allclose(ring, 0.3, atol=1e-12)  # vertices on the surface
  assert set(np.round(verts[:, 2], 12)) == {0.0, 1.6}
  # Closed: every edge is shared by exactly two faces.
  edges = np.sort(
    np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), 1
  )
  _, counts = np.unique(edges, axis=0, return_counts=True)
  assert (counts == 2).all()
  # Outward normals: the sides' point away from the axis, the caps' along z.
  a, b, c = (verts[faces[:, k]] for k in range(3))
  normal = np.cross(b - a, c - a)
  centre = (a + b + c) / 3 - [1.0, 2.0, 0.8]
  assert ((normal * centre).sum(1) > 0).all()


def test_a_ray_at_a_tessellated_pillar_lands_within_the_tolerance(scene):
  m, d = scene
  tol = 2e-3
  world = StaticWorld(m, d, GROUPS, curved_tolerance=tol)
  exact = StaticWorld(m, d, GROUPS)
  assert world.num_triangles > exact.num_triangles
  pillar = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "pillar")
  assert "proxy" in world._owner and pillar not in world._owner["proxy"]
  # Rays from (0, 0, 0.5) at the pillar (r = 0.3 at (0, 2.5)), fanned +-5 deg.
  az = np.radians(np.linspace(-5, 5, 101)) + np.pi / 2
  dirs = np.stack([np.cos(az), np.sin(az), np.zeros_like(az)], 1)
  origin = np.array([0.0, 0.0, 0.5])
  t, g = world.cast(origin, dirs, 30.0)
  t0, g0 = exact.cast(origin, dirs, 30.0)
  assert (g == pillar).all() and (g0 == pillar).all()
  assert (t >= t0 - 1e-6).all() and (t - t0).max() <= tol / math.cos(math.radians(40))
  # Head on, the prism's face sits at most the sagitta behind the surface.
  assert t[50] - t0[50] <= tol and t0[50] == pytest.approx(2.2, abs=1e-9)


@pytest.mark.parametrize("seed", [1, 2])
def test_tessellated_world_matches_multiray_within_the_tolerance(scene, seed):
  """Rays from above and grazing ones between the pillars: everything but the
  cylinders exact, the cylinders within the tolerance (``check_tessellated_cast``)."""
  m, d = scene
  tol = 2e-3
  world = StaticWorld(m, d, GROUPS, curved_tolerance=tol)
  caster = CpuRayCaster(m, GROUPS, static_world=world)
  if seed == 1:
    origin, dirs = np.array([0.1, 0.2, 2.5]), sphere_rays(20000, 1)
    dirs = dirs[dirs[:, 2] < 0.2]
  else:
    rng = np.random.default_rng(2)
    az = rng.uniform(0, 2 * np.pi, 20000)
    el = rng.uniform(-0.15, 0.05, 20000)
    dirs = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], 1)
    origin = np.array([-1.2, -1.0, 0.45])
  xmat = d.geom_xmat.reshape(-1, 3, 3)
  ours, ours_geom = caster.cast_env(origin, dirs, d.geom_xpos, xmat, 30.0)
  ref, ref_geom = multiray(m, d, origin, dirs, GROUPS, -1, 30.0)
  on_cylinders, missed = check_tessellated_cast(
    m, d, origin, dirs, ours, ours_geom, ref, ref_geom, tol
  )
  assert on_cylinders > 200
  assert missed <= 0.02 * on_cylinders


@pytest.mark.parametrize("tol", [None, 2e-3])
def test_rays_of_their_own_origins_match_mj_ray(scene, tol):
  """Vertical rays from a grid over the scene (the moving obstacles' ground) and
  slanted ones, each from its own origin: every static hit as plain MuJoCo's
  ``mj_ray`` finds it (the exact world's proxies march from each ray's origin), the
  tessellated pillars within the tolerance."""
  m, d = scene
  world = StaticWorld(m, d, (0,), curved_tolerance=tol)
  g = np.linspace(-3.9, 3.9, 40) + 0.0123  # off the geoms' edges (x = 1.5)
  gx, gy = np.meshgrid(g, g, indexing="ij")
  origins = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, 3.0)], 1)
  rng = np.random.default_rng(5)
  dirs = np.tile([0.0, 0.0, -1.0], (origins.shape[0], 1))
  dirs[::2, :2] = rng.uniform(-0.4, 0.4, (dirs[::2].shape[0], 2))
  dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
  t, geom = world.cast(origins, dirs, 10.0)
  ref_t, ref_g = np.empty(len(dirs)), np.empty(len(dirs), dtype=np.int64)
  gid = np.zeros(1, dtype=np.int32)
  groups = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8)
  for i, (o, v) in enumerate(zip(origins, dirs, strict=True)):
    ref_t[i] = mujoco.mj_ray(m, d, o, v, groups, 1, -1, gid)
    ref_g[i] = gid[0]
  ref_t[ref_t < 0] = np.inf
  assert np.isfinite(ref_t).all()  # the floor under every ray
  pillars = np.isin(ref_g, [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n)
                            for n in ("pillar", "twin", "tilted")])  # fmt: skip
  assert pillars.sum() > 10 and (ref_g == mujoco.mj_name2id(m, 5, "ball")).sum() > 5
  if tol is None:
    np.testing.assert_allclose(t, ref_t, atol=1e-6)
    assert (geom == ref_g).all()
  else:
    ours = np.where(np.isfinite(t), t, -1.0)
    cyl, other = check_tessellated_cast(
      m, d, origins, dirs, ours, geom, np.where(np.isfinite(ref_t), ref_t, -1.0),
      ref_g, tol,
    )  # fmt: skip
    assert cyl == int(pillars.sum()) and other < cyl // 4
