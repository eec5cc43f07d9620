"""The student's LiDAR and depth rays on the MuJoCo C backend's worker threads.

On a CPU, MuJoCo Warp casts every ray sensor on one core. Sensors whose rays share
one origin per env (``shared_origin = True``: the LiDAR and the depth camera) are cast
here instead, through ``focusnav.sim.cpu_raycast.CpuRayCaster`` (Embree for the
static world, its pillars tessellated to ``CURVED_TOLERANCE``; exact tests for
what moves), env by env on the backend's workers, at the
geom poses the storage holds after ``forward`` (the poses MuJoCo Warp's kernel would
read). The results go into the sensor's own ``_ray_dist`` / ``_ray_geomid`` buffers, so
the sensor's post-processing (noise, frames, clouds) is the same code on both paths.

Envs that do not cast this step (``sensor._due``) get -1 (no return), as the idle rays
of the Warp path do. Other ray sensors stay on MuJoCo Warp. A sensor the caster cannot
take (Embree missing, a geom type it does not support, randomised geometry) stays on
Warp too, with one warning naming the reason.
"""

from __future__ import annotations

import warnings

import mujoco
import numpy as np
import warp as wp

from focusnav.sim.cpu_raycast import CURVED_TOLERANCE
from focusnav.sim.mujoco_c.fields import GEOMETRY_FIELDS


def embree_available() -> bool:
  """Whether the ``embreex`` wheel (Embree's Python binding) imports."""
  try:
    import embreex.rtcore_scene  # noqa: F401
  except ImportError:
    return False
  return True


class SensorCasting:
  """Casts the shared-origin ray sensors of a ``MujocoCSimulation``."""

  def __init__(self, sim) -> None:
    self._sim = sim
    self._casters: dict[int, object] = {}
    """id(sensor) -> CpuRayCaster, or None where the sensor stays on Warp."""
    self._offered: dict[tuple[int, ...], object] = {}
    """Sorted geom groups -> what ``static_world`` gave for them (a StaticWorld, or
    None after its one warning)."""
    self._worlds: dict[tuple[int, ...], object] = {}
    """(geom groups..., curved tolerance) -> StaticWorld (shared by sensors that see
    the same groups)."""

  enabled: bool = True
  """False sends every sensor to MuJoCo Warp (benchmarks compare the two paths)."""

  curved_tolerance: float | None = CURVED_TOLERANCE
  """Surface error of the tessellated static cylinders [m]; None casts them exactly
  (through the proxies; benchmarks compare the two)."""

  def takes(self, sensor) -> bool:
    """Whether ``sensor`` is cast here (else MuJoCo Warp casts it)."""
    if not self.enabled or not getattr(sensor, "shared_origin", False):
      return False
    key = id(sensor)
    if key not in self._casters:
      self._casters[key] = self._build(sensor)
    return self._casters[key] is not None

  def _groups(self, sensor) -> tuple[int, ...]:
    groups = sensor.cfg.include_geom_groups
    return tuple(range(mujoco.mjNGROUP)) if groups is None else tuple(sorted(groups))

  def _unavailable(self) -> str | None:
    """Why the CPU caster cannot take this simulation's rays (None: it can)."""
    if not embree_available():
      return "the embreex package is not installed"
    moved = sorted(
      f for f in self._sim.expanded_fields if f.startswith(GEOMETRY_FIELDS)
    )
    if moved:
      return f"geometry is randomised per env ({moved})"
    return None

  def _world(self, groups: tuple[int, ...]):
    """The ``StaticWorld`` of ``groups`` (built once, shared); raises ValueError for
    a geom type the caster does not support."""
    from focusnav.sim.cpu_raycast import StaticWorld

    key = (*groups, self.curved_tolerance)
    world = self._worlds.get(key)
    if world is None:
      m = self._sim.mj_model
      d = mujoco.MjData(m)
      mujoco.mj_kinematics(m, d)
      world = self._worlds[key] = StaticWorld(m, d, groups, self.curved_tolerance)
    return world

  def static_world(self, groups: tuple[int, ...], user: str):
    """The static geoms of ``groups`` for rays of any origin (``StaticWorld.cast``),
    shared with the sensors; None, with one warning naming ``user`` and the reason,
    where the caster cannot take them."""
    key = tuple(sorted(groups))
    if key not in self._offered:
      why = self._unavailable()
      try:
        world = None if why else self._world(key)
      except ValueError as err:
        world, why = None, str(err)
      self._offered[key] = world if why is None else self._decline(user, why)
    return self._offered[key]

  def _build(self, sensor):
    from focusnav.sim.cpu_raycast import CpuRayCaster

    name = f"sensor {getattr(sensor.cfg, 'name', type(sensor).__name__)!r}"
    why = self._unavailable()
    if why:
      return self._decline(name, why)
    m = self._sim.mj_model
    groups = self._groups(sensor)
    exclude = sensor._ray_bodyexclude.numpy()
    bodyexclude = int(exclude[0]) if exclude.size else -1
    if (exclude != bodyexclude).any():
      return self._decline(name, "its rays exclude different bodies")
    try:
      world = self._world(groups)
      return CpuRayCaster(m, groups, bodyexclude, static_world=world)
    except ValueError as err:
      return self._decline(name, str(err))

  @staticmethod
  def _decline(name: str, why: str) -> None:
    warnings.warn(f"{name} casts on MuJoCo Warp (one core): {why}", stacklevel=3)
    return None

  def cast(self, sensor) -> None:
    """Cast ``sensor``'s prepared rays of the envs due this step into its buffers."""
    caster = self._casters[id(sensor)]
    sim = self._sim
    b, n = sim.num_envs, sensor._num_rays
    dist_out = wp.to_torch(sensor._ray_dist).view(b, n).numpy()
    geom_out = wp.to_torch(sensor._ray_geomid).view(b, n).numpy()
    due = sensor._due.cpu().numpy() if hasattr(sensor, "_due") else np.ones(b, bool)
    dist_out[~due] = -1.0
    geom_out[~due] = -1
    if not due.any():
      return
    pnt = wp.to_torch(sensor._ray_pnt).view(b, n, 3).numpy()
    vec = wp.to_torch(sensor._ray_vec).view(b, n, 3).numpy()
    ids = caster.moving.ids
    xpos = sim._np["geom_xpos"]
    xmat = sim._np["geom_xmat"]
    cutoff = float(sensor.cfg.max_distance)

    def work(k: int, lo: int, hi: int) -> None:
      for i in range(lo, hi):
        if not due[i]:
          continue
        dist, geom = caster.cast_env(
          pnt[i, 0], vec[i], xpos[i, ids], xmat[i, ids].reshape(-1, 3, 3), cutoff
        )
        dist_out[i] = dist
        geom_out[i] = geom

    sim.parallel(work)
