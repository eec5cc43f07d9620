"""What a cast with tessellated static cylinders may differ by from the exact one
(``focusnav.sim.cpu_raycast``, ``curved_tolerance``), checked ray by ray."""

from __future__ import annotations

import mujoco
import numpy as np

from focusnav.sim import ray_primitives as rp


def _depth(m, d, g: np.ndarray, points: np.ndarray) -> np.ndarray:
  """How deep points [..., K, 3] (world) lie inside cylinders ``g`` [K] [m] (< 0:
  outside)."""
  r, h = m.geom_size[g, 0], m.geom_size[g, 1]
  rot = d.geom_xmat[g].reshape(-1, 3, 3)
  q = np.einsum("...kj,kji->...ki", points - d.geom_xpos[g], rot)
  return np.minimum(r - np.hypot(q[..., 0], q[..., 1]), h - np.abs(q[..., 2]))


def _segments_max_depth(m, d, g, origin, dirs, t_in, t_to) -> np.ndarray:
  """[K] the deepest of 65 points inside cylinder ``g[k]`` along ray k from its
  exact entry ``t_in[k]`` to ``t_to[k]`` or its exit (the reversed ray's exact hit),
  whichever is first."""
  far = t_in + 2.0 * m.geom_size[g, :2].sum(axis=1) + 1.0
  back = rp.ray_geoms(
    np.full(g.size, int(mujoco.mjtGeom.mjGEOM_CYLINDER)),
    m.geom_size[g].astype(np.float64),
    d.geom_xpos[g],
    d.geom_xmat[g].reshape(-1, 3, 3),
    origin + far[:, None] * dirs,
    -dirs,
  )
  end = np.minimum(t_to, far - back)
  ts = t_in[None] + np.linspace(0.0, 1.0, 65)[:, None] * (end - t_in)[None]  # [65, K]
  points = origin + ts[..., None] * dirs[None]
  return _depth(m, d, g, points).max(axis=0)


def check_tessellated_cast(m, d, origin, dirs, ours, ours_geom, ref, ref_geom, tol):
  """Rays (from ``origin``: [3] shared or [R, 3] each its own; distances -1 on a miss) that meet no static cylinder first: the exact answer (1e-4 m). A ray that
  meets one first (``ref``: exact) meets something not before it, and until then
  (or until it leaves the cylinder) it stays within ``tol`` of the surface: the
  prism it meets is inscribed within ``tol``, and a ray that only grazes the
  cylinder, or that meets a geom overlapping it inside that margin, never gets
  deeper. Returns (rays on cylinders, those whose hit is another geom or none)."""
  cyl = np.zeros(len(ref), dtype=bool)
  hit = ref >= 0
  static = (m.body_weldid[m.geom_bodyid] == 0) & (m.body_mocapid[m.geom_bodyid] < 0)
  is_cyl = static & (m.geom_type == mujoco.mjtGeom.mjGEOM_CYLINDER)
  cyl[hit] = is_cyl[ref_geom[hit]]
  plain = ~cyl
  assert ((ours[plain] >= 0) == (ref[plain] >= 0)).all()
  both = plain & hit
  np.testing.assert_allclose(ours[both], ref[both], atol=1e-4)
  rows = np.flatnonzero(cyl)
  t_to = np.where(ours[rows] >= 0, ours[rows], np.inf)
  early = t_to < ref[rows] - 1e-4
  assert not early.any(), (rows[early], ours[rows][early], ref[rows][early])
  origin = np.asarray(origin, dtype=np.float64)
  deepest = _segments_max_depth(
    m, d, ref_geom[rows].astype(np.int64), origin[rows] if origin.ndim == 2 else origin,
    np.asarray(dirs, dtype=np.float64)[rows], ref[rows].astype(np.float64), t_to,
  )  # fmt: skip
  deep = deepest > tol + 1e-5
  assert not deep.any(), (rows[deep], deepest[deep])
  return int(cyl.sum()), int((cyl & (ours_geom != ref_geom)).sum())
