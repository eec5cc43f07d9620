"""What a cast with tessellated static cylinders may differ by from the exact one
(``focusnav.sim.cpu_raycast``, ``curved_tolerance``), checked ray by ray."""

from __future__ import annotations

import mujoco
import numpy as np

from focusnav.sim import ray_primitives as rp


def _depth(m, d, g: int, points: np.ndarray) -> np.ndarray:
  """How deep points [K, 3] (world) lie inside cylinder ``g`` [m] (< 0: outside)."""
  r, h = m.geom_size[g, :2]
  q = (points - d.geom_xpos[g]) @ d.geom_xmat[g].reshape(3, 3)
  return np.minimum(r - np.hypot(q[:, 0], q[:, 1]), h - np.abs(q[:, 2]))


def _segment_max_depth(m, d, g: int, origin, direction, t_in, t_to) -> float:
  """The deepest of 65 points inside cylinder ``g`` along a ray from the exact entry
  ``t_in`` to ``t_to`` or the exit (the reversed ray's exact hit), whichever is
  first."""
  far = t_in + 2.0 * float(m.geom_size[g, :2].sum()) + 1.0
  back = rp.ray_geom(
    mujoco.mjtGeom.mjGEOM_CYLINDER,
    m.geom_size[g],
    d.geom_xpos[g],
    d.geom_xmat[g].reshape(3, 3),
    origin + far * direction,
    -direction[None],
  )[0]
  ts = np.linspace(t_in, min(t_to, far - back), 65)
  return float(_depth(m, d, g, origin + ts[:, None] * direction).max())


def check_tessellated_cast(m, d, origin, dirs, ours, ours_geom, ref, ref_geom, tol):
  """Rays that meet no static cylinder first: the exact answer (1e-4 m). A ray that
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
  for i in np.flatnonzero(cyl):
    t_to = float(ours[i]) if ours[i] >= 0 else np.inf
    assert t_to >= ref[i] - 1e-4, (i, ours[i], ref[i])
    g = int(ref_geom[i])
    deepest = _segment_max_depth(m, d, g, origin, dirs[i], float(ref[i]), t_to)
    assert deepest <= tol + 1e-5, (i, deepest)
  return int(cyl.sum()), int((cyl & (ours_geom != ref_geom)).sum())
