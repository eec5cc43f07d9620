"""Ray casting on CPU cores for bundles of rays that share an origin (the student's
LiDAR and depth camera), with the semantics of ``mujoco.mj_multiRay``.

MuJoCo's own ``mj_multiRay`` tests every ray against every geom's bounding angles,
which on the navigation world (over a thousand geoms) gives about 0.3M rays/s on a
core; MuJoCo Warp's BVH path runs on one core. Here the world is split in two:

- **The static world** (world-welded geoms, not mocap) goes into two Embree BVHs of
  triangles, built once. The first holds what triangles represent exactly: boxes (12
  triangles), meshes (their triangles), heightfields (MuJoCo's two triangles per
  cell, plus the prism's sides and bottom); one trace gives the first hit among them.
  The second holds a proxy for each curved geom (cylinder pillars, spheres, capsules):
  its bounding box grown by ``PROXY_MARGIN``. Rays march through the proxies up to
  the first hit so far, and every proxy face met has its geom intersected exactly
  (``focusnav.sim.ray_primitives``): the result is the exact first hit, not a
  tessellation's. Static planes are tested exactly.
- **Or tessellated.** With a ``curved_tolerance``, static cylinders (the pillars)
  go into the first BVH as triangles instead: a prism inscribed in the cylinder,
  with as many sides as keep every point of the surface within the tolerance of the
  true one. A ray then meets a pillar at most ``tol / cos(incidence)`` past the
  exact hit, and only a ray within ``tol`` of grazing can miss one it touches; the
  proxies' march (numpy, holding the GIL between traces) is left for spheres and
  capsules. The student env casts this way (``CURVED_TOLERANCE``).
- **What moves** (mocap obstacles, the robot's own geoms when self-occlusion is on) is
  tested exactly per env at the env's current geom poses, after a bounding-sphere cull.

The first hit is the nearest of the two. Geom selection follows MuJoCo's ray rules:
geom groups, one excluded body, geoms with a transparent colour left out.

Embree releases Python's GIL while it traces, so envs cast on several threads at once
(``CpuRayCaster.cast_env`` is thread-safe; each thread writes its own rows).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from focusnav.sim.ray_primitives import (
  SUPPORTED,
  box_span,
  ray_geom,
  ray_geoms,
  to_local_rows,
)

PROXY_MARGIN = 1.0e-3
"""Proxy boxes are this much larger than the curved geom they stand for [m], so that
a proxy face never coincides with a surface the geom touches (a pillar's foot)."""

MARCH_STEP = 1.0e-4
"""How far past a proxy face the next trace through the proxies starts [m]."""

MAX_MARCHES = 32
"""Traces per ray through nested proxies before the best hit so far is taken."""

CURVED_TOLERANCE = 2.0e-3
"""Largest distance [m] between a tessellated cylinder's triangles and its surface,
for the student's sensors (a LiDAR's range noise is about 2 cm)."""

_T = mujoco.mjtGeom
_BOX_CORNERS = np.array(
  [[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64
)
_BOX_FACES = np.array(
  [
    [0, 1, 3], [0, 3, 2],  # x-
    [4, 6, 7], [4, 7, 5],  # x+
    [0, 4, 5], [0, 5, 1],  # y-
    [2, 3, 7], [2, 7, 6],  # y+
    [0, 2, 6], [0, 6, 4],  # z-
    [1, 5, 7], [1, 7, 3],  # z+
  ],
  dtype=np.int64,
)  # fmt: skip


def visible_geoms(m: mujoco.MjModel) -> np.ndarray:
  """[ngeom] bool: MuJoCo's rays see the geom (its colour, or its material's, is not
  fully transparent)."""
  alpha = m.geom_rgba[:, 3].copy()
  mat = m.geom_matid
  alpha[mat >= 0] = m.mat_rgba[mat[mat >= 0], 3]
  return alpha != 0


def static_geoms(m: mujoco.MjModel) -> np.ndarray:
  """[ngeom] bool: welded to the world and not on a mocap body."""
  body = m.geom_bodyid
  return (m.body_weldid[body] == 0) & (m.body_mocapid[body] < 0)


def selected_geoms(
  m: mujoco.MjModel, groups: tuple[int, ...], bodyexclude: int = -1
) -> np.ndarray:
  """[ngeom] bool: geoms a ray with these groups and excluded body may hit."""
  group = np.clip(m.geom_group, 0, mujoco.mjNGROUP - 1)
  sel = np.isin(group, list(groups)) & visible_geoms(m)
  if bodyexclude >= 0:
    sel &= m.geom_bodyid != bodyexclude
  return sel


def box_triangles(
  half: np.ndarray, pos: np.ndarray, rot: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
  """Vertices [8, 3] (world) and faces [12, 3] of a posed box."""
  verts = pos + (_BOX_CORNERS * half) @ rot.T
  return verts, _BOX_FACES


def cylinder_sides(radius: float, tolerance: float) -> int:
  """Sides of the prism inscribed in a cylinder of ``radius`` whose faces stay within
  ``tolerance`` of its surface: the sagitta r (1 - cos(pi / n)) <= tolerance (at
  least 8)."""
  if tolerance <= 0:
    raise ValueError(f"curved_tolerance must be > 0, got {tolerance}")
  if tolerance >= radius:
    return 8
  return max(8, int(np.ceil(np.pi / np.arccos(1.0 - tolerance / radius))))


def cylinder_triangles(
  radius: float, half_height: float, pos: np.ndarray, rot: np.ndarray, tolerance: float
) -> tuple[np.ndarray, np.ndarray]:
  """A posed cylinder (local z axis) as an inscribed n-sided prism with its two caps
  (fans around their centres): vertices [2n + 2, 3] (world) and faces [4n, 3]."""
  n = cylinder_sides(radius, tolerance)
  a = 2.0 * np.pi * np.arange(n) / n
  ring = np.stack([radius * np.cos(a), radius * np.sin(a)], axis=1)
  bottom = np.concatenate([ring, np.full((n, 1), -half_height)], axis=1)
  top = np.concatenate([ring, np.full((n, 1), half_height)], axis=1)
  centres = np.array([[0.0, 0.0, -half_height], [0.0, 0.0, half_height]])
  verts = np.concatenate([bottom, top, centres])
  k = np.arange(n)
  k1 = (k + 1) % n
  faces = np.concatenate(
    [
      np.stack([k, k1, n + k1], 1),  # sides
      np.stack([k, n + k1, n + k], 1),
      np.stack([np.full(n, 2 * n), k1, k], 1),  # bottom cap
      np.stack([np.full(n, 2 * n + 1), n + k, n + k1], 1),  # top cap
    ]
  )
  return pos + verts @ rot.T, faces.astype(np.int64)


def hfield_triangles(
  m: mujoco.MjModel, hfield_id: int, pos: np.ndarray, rot: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
  """A heightfield as MuJoCo intersects it: per cell (r, c) the triangles
  (r,c)-(r,c+1)-(r+1,c+1) and (r,c)-(r+1,c+1)-(r+1,c), rows along y; plus the four
  sides down to the base and the bottom (the prism is solid). World frame."""
  nr, nc = int(m.hfield_nrow[hfield_id]), int(m.hfield_ncol[hfield_id])
  sx, sy, top, base = m.hfield_size[hfield_id]
  adr = m.hfield_adr[hfield_id]
  h = m.hfield_data[adr : adr + nr * nc].reshape(nr, nc).astype(np.float64)
  x = np.linspace(-sx, sx, nc)
  y = np.linspace(-sy, sy, nr)
  xx, yy = np.meshgrid(x, y)
  top_v = np.stack([xx.ravel(), yy.ravel(), (h * top).ravel()], axis=1)
  a = (np.arange(nr - 1)[:, None] * nc + np.arange(nc - 1)[None, :]).ravel()
  faces = [np.stack([a, a + 1, a + nc + 1], 1), np.stack([a, a + nc + 1, a + nc], 1)]
  # The boundary ring of top vertices, and the same ring at the base.
  ring = np.concatenate(
    [
      np.arange(nc - 1),  # row 0, left to right
      (np.arange(nr - 1) * nc + nc - 1),  # last column, bottom to top
      (nr - 1) * nc + np.arange(nc - 1, 0, -1),  # last row, right to left
      np.arange(nr - 1, 0, -1) * nc,  # column 0, top to bottom
    ]
  )
  base_v = top_v[ring].copy()
  base_v[:, 2] = -base
  n_top, n_ring = top_v.shape[0], ring.size
  k = np.arange(n_ring)
  k1 = (k + 1) % n_ring
  b, b1 = n_top + k, n_top + k1
  faces += [np.stack([ring[k], ring[k1], b1], 1), np.stack([ring[k], b1, b], 1)]
  # Bottom: a fan over the base ring (convex: it is the rectangle's outline).
  faces.append(np.stack([np.full(n_ring - 2, n_top), b[1:-1], b[2:]], 1))
  verts = np.concatenate([top_v, base_v])
  return pos + verts @ rot.T, np.concatenate(faces).astype(np.int64)


def mesh_triangles(
  m: mujoco.MjModel, mesh_id: int, pos: np.ndarray, rot: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
  """A mesh geom's triangles (its vertices are in the geom's frame), world frame."""
  va, vn = m.mesh_vertadr[mesh_id], m.mesh_vertnum[mesh_id]
  fa, fn = m.mesh_faceadr[mesh_id], m.mesh_facenum[mesh_id]
  verts = m.mesh_vert[va : va + vn].astype(np.float64)
  return pos + verts @ rot.T, m.mesh_face[fa : fa + fn].astype(np.int64)


def box_exit(
  half: np.ndarray, pos: np.ndarray, rot: np.ndarray, origin, dirs: np.ndarray
) -> np.ndarray:
  """[R] ray parameter where ray r leaves box r (half-sides [R, 3] in its frame, pose
  [R, 3] / [R, 3, 3]); below the entry where it never is inside."""
  o, d = to_local_rows(pos, rot, origin, dirs)
  return box_span(o, d, half)[1]


def proxy_half_extent(geom_type: int, size: np.ndarray) -> np.ndarray:
  """[3] half-sides of the box, in the geom's frame, that holds a curved geom."""
  r = size[0]
  if geom_type == _T.mjGEOM_SPHERE:
    half = np.array([r, r, r])
  elif geom_type == _T.mjGEOM_CYLINDER:
    half = np.array([r, r, size[1]])
  elif geom_type == _T.mjGEOM_CAPSULE:
    half = np.array([r, r, size[1] + r])
  else:
    raise ValueError(f"no proxy for geom type {geom_type}")
  return half + PROXY_MARGIN


@dataclass
class _Exact:
  """Geoms tested exactly: ids [K], types [K], sizes [K, 3]."""

  ids: np.ndarray
  types: np.ndarray
  sizes: np.ndarray

  @staticmethod
  def of(m: mujoco.MjModel, ids: np.ndarray) -> _Exact:
    return _Exact(ids, m.geom_type[ids].copy(), m.geom_size[ids].astype(np.float64))


class StaticWorld:
  """The static geoms of ``groups`` in two Embree BVHs (see the module docstring).

  Args:
    m: The model.
    d: Data after ``mj_kinematics`` (static geom poses).
    groups: Geom groups the rays see.
    curved_tolerance: Tessellate static cylinders to this surface error [m] (None:
      exact, through the proxies).
  """

  def __init__(
    self,
    m: mujoco.MjModel,
    d: mujoco.MjData,
    groups: tuple[int, ...],
    curved_tolerance: float | None = None,
  ):
    from embreex import rtcore_scene
    from embreex.mesh_construction import TriangleMesh

    sel = selected_geoms(m, groups) & static_geoms(m)
    parts = {"real": ([], [], []), "proxy": ([], [], [])}
    exact = []
    for g in np.flatnonzero(sel):
      kind = int(m.geom_type[g])
      pos, rot = d.geom_xpos[g].copy(), d.geom_xmat[g].reshape(3, 3).copy()
      part = "real"
      if kind == _T.mjGEOM_BOX:
        v, f = box_triangles(m.geom_size[g], pos, rot)
      elif kind == _T.mjGEOM_MESH:
        v, f = mesh_triangles(m, m.geom_dataid[g], pos, rot)
      elif kind == _T.mjGEOM_HFIELD:
        v, f = hfield_triangles(m, m.geom_dataid[g], pos, rot)
      elif kind == _T.mjGEOM_CYLINDER and curved_tolerance is not None:
        r, h = m.geom_size[g, :2]
        v, f = cylinder_triangles(float(r), float(h), pos, rot, curved_tolerance)
      elif kind in (_T.mjGEOM_CYLINDER, _T.mjGEOM_SPHERE, _T.mjGEOM_CAPSULE):
        v, f = box_triangles(proxy_half_extent(kind, m.geom_size[g]), pos, rot)
        part = "proxy"
      elif kind == _T.mjGEOM_PLANE:
        exact.append(g)
        continue
      else:
        raise ValueError(
          f"static geom {g} ({mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)}) "
          f"has type {kind}, which the CPU ray caster does not support"
        )
      verts, faces, owner = parts[part]
      faces.append(f + sum(x.shape[0] for x in verts))
      verts.append(v)
      owner.append(np.full(f.shape[0], g, dtype=np.int64))
    self.curved_tolerance = curved_tolerance
    """Surface error of the tessellated cylinders [m]; None: every geom exact."""
    self.pose = (d.geom_xpos.copy(), d.geom_xmat.reshape(-1, 3, 3).copy())
    """Static geom poses (world) for the exact tests of proxies and planes."""
    self.exact = _Exact.of(m, np.asarray(exact, dtype=np.int64))
    self._types = m.geom_type.copy()
    self._sizes = m.geom_size.astype(np.float64)
    self._scenes = {}
    self._owner = {}
    for part, (verts, faces, owner) in parts.items():
      if not faces:
        continue
      scene = rtcore_scene.EmbreeScene()
      TriangleMesh(
        scene,
        np.concatenate(verts).astype(np.float32),
        np.concatenate(faces).astype(np.int32),
      )
      self._scenes[part] = scene
      self._owner[part] = np.concatenate(owner)
    self._proxy_half = np.zeros((m.ngeom, 3))
    """[ngeom, 3] half-sides of each proxy box (geom frame); 0 for other geoms."""
    self._overlapping = np.zeros(m.ngeom, dtype=bool)
    """[ngeom] the proxy's box overlaps another proxy's box."""
    if "proxy" in self._owner:
      ids = np.unique(self._owner["proxy"])
      for g in ids:
        self._proxy_half[g] = proxy_half_extent(int(m.geom_type[g]), m.geom_size[g])
      # World AABBs of the proxy boxes; any pair that overlaps marks both.
      rot = self.pose[1][ids]
      ext = np.einsum("kij,kj->ki", np.abs(rot), self._proxy_half[ids])
      lo, hi = self.pose[0][ids] - ext, self.pose[0][ids] + ext
      over = ((lo[:, None] <= hi[None]) & (lo[None] <= hi[:, None])).all(axis=-1)
      np.fill_diagonal(over, False)
      self._overlapping[ids] = over.any(axis=1)
    self.num_triangles = int(sum(o.size for o in self._owner.values()))

  def _trace(self, part: str, origins: np.ndarray, dirs: np.ndarray, tfar):
    """Embree on one scene: (t [R] float64, inf on a miss; geom [R], -1 on a miss)."""
    res = self._scenes[part].run(
      origins.astype(np.float32),
      dirs.astype(np.float32),
      dists=np.asarray(tfar, dtype=np.float32),
      output=1,
    )
    prim = res["primID"].astype(np.int64)
    hit = prim >= 0
    t = np.where(hit, res["tfar"].astype(np.float64), np.inf)
    geom = np.where(hit, self._owner[part][np.maximum(prim, 0)], -1)
    return t, geom

  def _exact_one(self, g: int, origin: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    pos, rot = self.pose[0][g], self.pose[1][g]
    return ray_geom(self._types[g], self._sizes[g], pos, rot, origin, dirs)

  def cast(
    self, origin: np.ndarray, dirs: np.ndarray, cutoff: float
  ) -> tuple[np.ndarray, np.ndarray]:
    """First static hit of rays from ``origin`` ([3] shared, or [R, 3] one per ray)
    along unit ``dirs`` [R, 3] (world): distance [R] (``inf`` on a miss or beyond
    ``cutoff``) and geom [R]."""
    r = dirs.shape[0]
    origin = np.asarray(origin, dtype=np.float64)
    best = np.full(r, np.inf)
    best_geom = np.full(r, -1, dtype=np.int64)
    for g in self.exact.ids:
      t = self._exact_one(int(g), origin, dirs)
      closer = t < best
      best[closer], best_geom[closer] = t[closer], g
    if "real" in self._scenes:  # the triangles are exact: one trace
      t, geom = self._trace("real", np.broadcast_to(origin, dirs.shape), dirs,
                            np.full(r, cutoff))  # fmt: skip
      closer = t < best
      best[closer], best_geom[closer] = t[closer], geom[closer]
    if "proxy" in self._scenes:
      self._resolve_proxies(origin, dirs, best, best_geom)
    return self._cut(best, best_geom, cutoff)

  def _resolve_proxies(self, origin, dirs, best, best_geom) -> None:
    """March through the proxies only, up to the best hit so far; each proxy a ray
    meets has its geom intersected exactly. The march goes on from where the ray
    leaves that proxy's box; where the proxy overlaps another (which the ray may
    enter inside it), from just past the face it met instead. A ray whose exact hit
    lies in a proxy that overlaps no other is done: nothing else can come first."""
    todo = np.arange(dirs.shape[0])
    offset = np.zeros(dirs.shape[0])
    origins = np.broadcast_to(origin, dirs.shape)
    for _ in range(MAX_MARCHES):
      if todo.size == 0:
        break
      reach = best[todo] - offset[todo]
      tfar = np.where(np.isfinite(reach), reach, 1.0e6)
      start = origins[todo] + offset[todo, None] * dirs[todo]
      t, geom = self._trace("proxy", start, dirs[todo], tfar)
      met = np.isfinite(t)
      ids, g, t = todo[met], geom[met], t[met] + offset[todo[met]]
      pos, rot = self.pose[0][g], self.pose[1][g]
      o = origins[ids]
      te = ray_geoms(self._types[g], self._sizes[g], pos, rot, o, dirs[ids])
      closer = te < best[ids]
      best[ids[closer]], best_geom[ids[closer]] = te[closer], g[closer]
      alone = ~self._overlapping[g]
      done = alone & np.isfinite(te)
      exit_t = box_exit(self._proxy_half[g], pos, rot, o, dirs[ids])
      offset[ids] = np.where(alone, np.maximum(exit_t, t), t) + MARCH_STEP
      todo = ids[~done]

  @staticmethod
  def _cut(best, geom, cutoff):
    far = best > cutoff
    best[far] = np.inf
    geom[far] = -1
    return best, geom


class CpuRayCaster:
  """``mj_multiRay`` semantics for per-env bundles of rays (one origin each) on the
  CPU: the static world through ``StaticWorld``, the moving geoms exactly.

  Args:
    m: The model.
    groups: Geom groups the rays see.
    bodyexclude: Body whose geoms the rays ignore (-1: none), e.g. the sensor's mount.
    static_world: A ``StaticWorld`` of the same groups to share (built if None).
  """

  def __init__(
    self,
    m: mujoco.MjModel,
    groups: tuple[int, ...],
    bodyexclude: int = -1,
    static_world: StaticWorld | None = None,
  ) -> None:
    if bodyexclude == 0:
      raise ValueError("bodyexclude = 0 (the world) would hide every static geom")
    if static_world is None:
      d = mujoco.MjData(m)
      mujoco.mj_kinematics(m, d)
      static_world = StaticWorld(m, d, groups)
    self.static = static_world
    sel = selected_geoms(m, groups, bodyexclude) & ~static_geoms(m)
    ids = np.flatnonzero(sel)
    bad = [int(g) for g in ids if int(m.geom_type[g]) not in SUPPORTED]
    if bad:
      raise ValueError(
        f"moving geoms {bad} have types {[int(m.geom_type[g]) for g in bad]}; the CPU "
        f"ray caster tests moving geoms exactly and supports {sorted(SUPPORTED)}"
      )
    self.moving = _Exact.of(m, ids)
    self._rbound = m.geom_rbound[ids].astype(np.float64)

  def cast_env(
    self,
    origin: np.ndarray,
    dirs: np.ndarray,
    geom_xpos: np.ndarray,
    geom_xmat: np.ndarray,
    cutoff: float,
  ) -> tuple[np.ndarray, np.ndarray]:
    """One env's rays.

    Args:
      origin: [3] shared ray origin, world frame [m].
      dirs: [R, 3] unit directions, world frame.
      geom_xpos: [ngeom, 3] (or [K, 3], rows of ``self.moving.ids``) this env's geom
        positions [m].
      geom_xmat: [ngeom, 3, 3] (or [K, 3, 3]) this env's geom orientations.
      cutoff: Farther hits are misses [m].

    Returns:
      distance [R] (-1 on a miss) and geom id [R] (-1 on a miss).
    """
    origin = np.asarray(origin, dtype=np.float64)
    dirs = np.asarray(dirs, dtype=np.float64)
    best, geom = self.static.cast(origin, dirs, cutoff)
    k = self.moving.ids.size
    if k:
      full = geom_xpos.shape[0] != k
      pos = geom_xpos[self.moving.ids] if full else geom_xpos
      rot = geom_xmat[self.moving.ids] if full else geom_xmat
      pos = np.asarray(pos, dtype=np.float64)
      rot = np.asarray(rot, dtype=np.float64).reshape(k, 3, 3)
      # Bounding-sphere cull [K, R], then the exact test on the pairs that pass.
      v = pos - origin  # [K, 3]
      along = v @ dirs.T
      perp2 = (v * v).sum(axis=1, keepdims=True) - along * along
      rb = self._rbound[:, None]
      kk, rr = np.nonzero(((perp2 <= rb * rb) | (rb == 0)) & (along >= -rb))
      if kk.size:
        t = ray_geoms(
          self.moving.types[kk], self.moving.sizes[kk], pos[kk], rot[kk], origin,
          dirs[rr],
        )  # fmt: skip
        # Nearest pair per ray: sort by t, keep each ray's first.
        order = np.lexsort((t, rr))
        rr, kk, t = rr[order], kk[order], t[order]
        first = np.ones(rr.size, dtype=bool)
        first[1:] = rr[1:] != rr[:-1]
        rr, kk, t = rr[first], kk[first], t[first]
        closer = (t < best[rr]) & (t <= cutoff)
        best[rr[closer]] = t[closer]
        geom[rr[closer]] = self.moving.ids[kk[closer]]
    miss = ~np.isfinite(best)
    best[miss] = -1.0
    geom[miss] = -1
    return best, geom
