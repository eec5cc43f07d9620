"""Exact ray intersections with MuJoCo's primitive geoms, batched in numpy (eq. 4).

Eq. 4 of the paper casts a ray against a geom by moving the ray into the geom's frame,
intersecting it with the geom's canonical shape there, and moving the hit back. These
functions are the middle step, one geom type each, for many rays at once: rays come in
the geom's frame (origin ``o`` [R, 3], direction ``d`` [R, 3], not necessarily unit)
and the result is the ray parameter ``t`` [R] of the first intersection with
``t >= 0`` (the hit is ``o + t d``; for a unit ``d``, ``t`` is the distance), ``inf``
where the ray misses. A ray that starts inside a solid meets its surface on the way
out. Sizes follow MuJoCo's ``geom_size``:

- sphere ``(r, -, -)``; capsule ``(r, h, -)`` and cylinder ``(r, h, -)`` along the
  local z axis with half-length ``h``; box ``(hx, hy, hz)`` half-sides;
- plane ``(sx, sy, -)``: the local z = 0 plane, bounded to ``|x| <= sx, |y| <= sy``
  where a size is positive, infinite where it is 0.

A size argument is a scalar (or [3]) for one geom, or one value (row) per ray.
``ray_geom`` moves world rays into a posed geom's frame and dispatches on the type;
``ray_geoms`` does the same for one geom per ray, of mixed types.
"""

from __future__ import annotations

import mujoco
import numpy as np

INF = np.inf

_T = mujoco.mjtGeom
SUPPORTED = {
  int(_T.mjGEOM_PLANE): "plane",
  int(_T.mjGEOM_SPHERE): "sphere",
  int(_T.mjGEOM_CAPSULE): "capsule",
  int(_T.mjGEOM_CYLINDER): "cylinder",
  int(_T.mjGEOM_BOX): "box",
}
"""MuJoCo geom types with an exact intersection here (type id -> name)."""


def _first_nonnegative(*ts: np.ndarray) -> np.ndarray:
  """Elementwise smallest candidate that is >= 0 (``inf`` if none)."""
  out = np.full(ts[0].shape, INF)
  for t in ts:
    ok = np.isfinite(t) & (t >= 0)
    out = np.where(ok & (t < out), t, out)
  return out


def _quadratic_roots(
  a: np.ndarray, b: np.ndarray, c: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
  """Roots of a t^2 + 2 b t + c = 0 (``nan`` where there are none or a == 0)."""
  disc = b * b - a * c
  ok = (disc >= 0) & (a > 0)
  sq = np.sqrt(np.where(ok, disc, 0.0))
  safe_a = np.where(ok, a, 1.0)
  t0 = np.where(ok, (-b - sq) / safe_a, np.nan)
  t1 = np.where(ok, (-b + sq) / safe_a, np.nan)
  return t0, t1


def ray_sphere(o: np.ndarray, d: np.ndarray, radius: float) -> np.ndarray:
  """|o + t d| = r."""
  a = np.einsum("ij,ij->i", d, d)
  b = np.einsum("ij,ij->i", o, d)
  c = np.einsum("ij,ij->i", o, o) - radius * radius
  return _first_nonnegative(*_quadratic_roots(a, b, c))


def _side(o: np.ndarray, d: np.ndarray, radius: float, half: float) -> np.ndarray:
  """The lateral surface x^2 + y^2 = r^2 for |z| <= h (open tube)."""
  a = d[:, 0] ** 2 + d[:, 1] ** 2
  b = o[:, 0] * d[:, 0] + o[:, 1] * d[:, 1]
  c = o[:, 0] ** 2 + o[:, 1] ** 2 - radius * radius
  out = []
  for t in _quadratic_roots(a, b, c):
    z = o[:, 2] + t * d[:, 2]
    out.append(np.where(np.abs(z) <= half, t, np.nan))
  return _first_nonnegative(*out)


def ray_cylinder(
  o: np.ndarray, d: np.ndarray, radius: float, half: float
) -> np.ndarray:
  """Closed cylinder: the tube plus the discs z = +-h, x^2 + y^2 <= r^2."""
  caps = []
  dz = d[:, 2]
  safe = np.where(dz != 0, dz, 1.0)
  for sign in (1.0, -1.0):
    z0 = sign * np.asarray(half)
    t = np.where(dz != 0, (z0 - o[:, 2]) / safe, np.nan)
    x = o[:, 0] + t * d[:, 0]
    y = o[:, 1] + t * d[:, 1]
    caps.append(np.where(x * x + y * y <= radius * radius, t, np.nan))
  return _first_nonnegative(_side(o, d, radius, half), *caps)


def ray_capsule(o: np.ndarray, d: np.ndarray, radius: float, half: float) -> np.ndarray:
  """The tube plus spheres of radius r at z = +-h."""
  ends = []
  for sign in (1.0, -1.0):
    shifted = o.copy()
    shifted[:, 2] -= sign * np.asarray(half)
    ends.append(ray_sphere(shifted, d, radius))
  return _first_nonnegative(_side(o, d, radius, half), *ends)


def box_span(
  o: np.ndarray, d: np.ndarray, half: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
  """Ray parameters [R] where rays enter and leave the axis-aligned box
  |x_i| <= half_i (slab method); entry > exit where a ray never is inside."""
  half = np.asarray(half, dtype=np.float64)
  tmin = np.full(o.shape[0], -INF)
  tmax = np.full(o.shape[0], INF)
  for i in range(3):
    di, oi, hi = d[:, i], o[:, i], half[..., i]
    par = di == 0
    safe = np.where(par, 1.0, di)
    t1 = np.where(par, -INF, (-hi - oi) / safe)
    t2 = np.where(par, INF, (hi - oi) / safe)
    lo, up = np.minimum(t1, t2), np.maximum(t1, t2)
    # A ray parallel to this slab is inside it for all t or for none.
    outside = par & (np.abs(oi) > hi)
    lo = np.where(outside, INF, lo)
    up = np.where(outside, -INF, up)
    tmin, tmax = np.maximum(tmin, lo), np.minimum(tmax, up)
  return tmin, tmax


def ray_box(o: np.ndarray, d: np.ndarray, half: np.ndarray) -> np.ndarray:
  """Axis-aligned box |x_i| <= half_i."""
  tmin, tmax = box_span(o, d, half)
  hit = tmax >= np.maximum(tmin, 0.0)
  t = np.where(tmin >= 0, tmin, tmax)
  return np.where(hit, t, INF)


def ray_plane(o: np.ndarray, d: np.ndarray, size: np.ndarray) -> np.ndarray:
  """The z = 0 plane, bounded where a size is positive."""
  dz = d[:, 2]
  safe = np.where(dz != 0, dz, 1.0)
  t = np.where(dz != 0, -o[:, 2] / safe, INF)
  x, y = o[:, 0] + t * d[:, 0], o[:, 1] + t * d[:, 1]
  sx, sy = np.asarray(size)[..., 0], np.asarray(size)[..., 1]
  inside = ((sx <= 0) | (np.abs(x) <= sx)) & ((sy <= 0) | (np.abs(y) <= sy))
  return np.where(inside & (t >= 0), t, INF)


def ray_local(
  geom_type: int, size: np.ndarray, o: np.ndarray, d: np.ndarray
) -> np.ndarray:
  """``t`` [R] of rays in a geom's frame against its canonical shape; ``size`` is one
  geom's [3] or one row per ray [R, 3]."""
  kind = SUPPORTED.get(int(geom_type))
  size = np.asarray(size, dtype=np.float64)
  r, h = size[..., 0], size[..., 1]
  if kind == "sphere":
    return ray_sphere(o, d, r)
  if kind == "capsule":
    return ray_capsule(o, d, r, h)
  if kind == "cylinder":
    return ray_cylinder(o, d, r, h)
  if kind == "box":
    return ray_box(o, d, size)
  if kind == "plane":
    return ray_plane(o, d, size)
  raise ValueError(f"no exact ray intersection for MuJoCo geom type {geom_type}")


def ray_geom(
  geom_type: int,
  size: np.ndarray,
  pos: np.ndarray,
  rot: np.ndarray,
  origin: np.ndarray,
  dirs: np.ndarray,
) -> np.ndarray:
  """Eq. 4 for one posed geom: world rays into its frame, intersect.

  Args:
    geom_type: MuJoCo geom type (``SUPPORTED``).
    size: [3] ``geom_size``.
    pos: [3] geom position, world frame [m].
    rot: [3, 3] geom orientation (columns: the geom's axes in world).
    origin: [3] or [R, 3] ray origins, world frame [m].
    dirs: [R, 3] ray directions, world frame.

  Returns:
    [R] ray parameter of the first hit (``inf`` on a miss).
  """
  o = (np.asarray(origin, dtype=np.float64) - pos) @ rot
  d = np.asarray(dirs, dtype=np.float64) @ rot
  o = np.broadcast_to(o, d.shape)
  return ray_local(geom_type, size, o, d)


def to_local_rows(
  pos: np.ndarray, rot: np.ndarray, origin: np.ndarray, dirs: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
  """Ray r (origin [3] or [R, 3], direction [R, 3], world) in the frame of pose r
  (pos [R, 3], rot [R, 3, 3]): origins and directions [R, 3]."""
  o = np.einsum("rj,rjk->rk", np.asarray(origin, dtype=np.float64) - pos, rot)
  d = np.einsum("rj,rjk->rk", np.asarray(dirs, dtype=np.float64), rot)
  return o, d


def ray_geoms(
  geom_types: np.ndarray,
  sizes: np.ndarray,
  pos: np.ndarray,
  rot: np.ndarray,
  origin: np.ndarray,
  dirs: np.ndarray,
) -> np.ndarray:
  """Eq. 4 for R (ray, geom) pairs at once: ray r against geom r.

  Args:
    geom_types: [R] MuJoCo geom types (``SUPPORTED``).
    sizes: [R, 3] ``geom_size`` rows.
    pos: [R, 3] geom positions, world frame [m].
    rot: [R, 3, 3] geom orientations (columns: the geom's axes in world).
    origin: [3] or [R, 3] ray origins, world frame [m].
    dirs: [R, 3] ray directions, world frame.

  Returns:
    [R] ray parameter of the first hit (``inf`` on a miss).
  """
  o, d = to_local_rows(pos, rot, origin, dirs)
  out = np.full(d.shape[0], INF)
  for kind in np.unique(geom_types):
    rows = geom_types == kind
    out[rows] = ray_local(kind, sizes[rows], o[rows], d[rows])
  return out
