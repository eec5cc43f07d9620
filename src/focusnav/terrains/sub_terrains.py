"""Sub-terrains the paper needs beyond mjlab's (paper §III-C, Fig. 3).

Each config plugs into mjlab's ``TerrainGeneratorCfg.sub_terrains`` like mjlab's own
box terrains. Geometry is built from boxes and convex meshes (not heightfields) because
ray casting against heightfields is far slower than against primitives
(``docs/sensors.md``).
All coordinates are in the sub-terrain's local frame, corner at (0, 0), ground at z=0.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
from mjlab.terrains.terrain_generator import (
  FlatPatchSamplingCfg,
  SubTerrainCfg,
  TerrainGeometry,
  TerrainOutput,
)

from focusnav.geom_groups import PILLAR_GROUP

_GROUND_RGBA = (0.55, 0.55, 0.55, 1.0)
_PILLAR_RGBA = (0.35, 0.55, 0.30, 1.0)
_SEAM = 0.02
"""How far each slope ramp reaches past its edges [m] (see PyramidSlopeTerrainCfg)."""
PILLAR_BODY = "pillars"
"""Static body that holds every pillar of the terrain."""


def _lerp(bounds: tuple[float, float], t: float) -> float:
  return bounds[0] + t * (bounds[1] - bounds[0])


def _count_on_tile(density_range: tuple[float, float], difficulty: float, size) -> int:
  """Objects on a tile of ``size`` [m] at the density (per m^2) of ``difficulty``."""
  return int(round(_lerp(density_range, difficulty) * size[0] * size[1]))


def _box(body: mujoco.MjsBody, center, half_size) -> TerrainGeometry:
  geom = body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=half_size, pos=center)
  return TerrainGeometry(geom=geom, color=_GROUND_RGBA)


def _square_ring(
  body: mujoco.MjsBody, cx: float, cy: float, inner: float, outer: float, top: float
) -> list[TerrainGeometry]:
  """Four boxes forming a square annulus between half-widths ``inner`` and ``outer``."""
  t = outer - inner
  hz = 0.25
  z = top - hz
  return [
    _box(body, (cx, cy + inner + t / 2, z), (outer, t / 2, hz)),
    _box(body, (cx, cy - inner - t / 2, z), (outer, t / 2, hz)),
    _box(body, (cx + inner + t / 2, cy, z), (t / 2, inner, hz)),
    _box(body, (cx - inner - t / 2, cy, z), (t / 2, inner, hz)),
  ]


@dataclass(kw_only=True)
class GapTerrainCfg(SubTerrainCfg):
  """Concentric square trenches around a central platform.

  The robot spawns on the platform; every path outward crosses trenches of width
  ``gap_width_range`` (interpolated by difficulty), with the trench floor
  ``gap_depth`` below the ground so that it is non-traversable.
  """

  gap_width_range: tuple[float, float] = (0.05, 0.30)
  """Trench width [m] at difficulty 0 and 1."""
  ring_width: float = 0.9
  """Width of the walkable ring between two trenches [m]."""
  platform_width: float = 2.0
  """Side of the central square platform [m]."""
  gap_depth: float = 1.0
  """Depth of the trench floor below the ground [m]."""

  def gap_width(self, difficulty: float) -> float:
    return _lerp(self.gap_width_range, difficulty)

  def function(
    self, difficulty: float, spec: mujoco.MjSpec, rng: np.random.Generator
  ) -> TerrainOutput:
    del rng
    body = spec.body("terrain")
    cx, cy = self.size[0] / 2, self.size[1] / 2
    half = min(self.size) / 2
    gap = self.gap_width(difficulty)
    geoms = [_box(body, (cx, cy, -self.gap_depth - 0.25), (cx, cy, 0.25))]
    inner = self.platform_width / 2
    geoms.append(_box(body, (cx, cy, -0.25), (inner, inner, 0.25)))
    while inner + gap < half:
      start = inner + gap
      outer = min(start + self.ring_width, half)
      geoms.extend(_square_ring(body, cx, cy, start, outer, 0.0))
      inner = outer
    return TerrainOutput(origin=np.array([cx, cy, 0.0]), geometries=geoms)


def _wedge_mesh(spec: mujoco.MjSpec, name: str, top, bottom_z: float) -> str:
  """Convex prism under a planar quad ``top`` (4 x 3 vertices) down to ``bottom_z``."""
  top = np.asarray(top, dtype=float)
  bottom = top.copy()
  bottom[:, 2] = bottom_z
  verts = np.concatenate([top, bottom])
  mesh = spec.add_mesh(name=name, uservert=verts.flatten().tolist())
  return mesh.name


@dataclass(kw_only=True)
class PyramidSlopeTerrainCfg(SubTerrainCfg):
  """Four planar ramps around a square platform (up-pyramid or, inverted, a bowl).

  The ramp angle is ``slope_range_deg`` interpolated by difficulty. Built from convex
  meshes so that rays and contacts see exact planes.
  """

  slope_range_deg: tuple[float, float] = (0.0, 22.0)
  """Ramp inclination [deg] at difficulty 0 and 1."""
  platform_width: float = 2.0
  """Side of the flat platform at the centre [m]."""
  inverted: bool = False
  """If True the platform is the lowest point (a bowl)."""

  def slope_deg(self, difficulty: float) -> float:
    return _lerp(self.slope_range_deg, difficulty)

  def function(
    self, difficulty: float, spec: mujoco.MjSpec, rng: np.random.Generator
  ) -> TerrainOutput:
    body = spec.body("terrain")
    cx, cy = self.size[0] / 2, self.size[1] / 2
    half = min(self.size) / 2
    p = self.platform_width / 2
    rise = (half - p) * np.tan(np.radians(self.slope_deg(difficulty)))
    h_in, h_out = (-rise, 0.0) if self.inverted else (rise, 0.0)
    bottom = min(h_in, h_out) - 0.5
    geoms = [
      _box(body, (cx, cy, (h_in + bottom) / 2), (p, p, (h_in - bottom) / 2 + 1e-4))
    ]
    # Ramp k has its outward direction along +x rotated by k * 90 deg. Each ramp
    # reaches ``_SEAM`` past its diagonal edges and onto the platform: MuJoCo Warp's
    # ray-mesh test misses rays that land exactly on a shared edge (plain MuJoCo's does
    # not), so the ramps overlap there instead of meeting edge to edge. The overlap
    # sticks out of the neighbouring ramp by at most slope x seam (under 1.5 cm).
    tag = int(rng.integers(1 << 30))
    q, w, e = p - _SEAM, p + _SEAM, half + _SEAM
    rise_in = h_in + (h_out - h_in) * (q - p) / (half - p)  # the ramp's plane at x = q
    for k in range(4):
      c, s = np.cos(k * np.pi / 2), np.sin(k * np.pi / 2)
      local = [(q, -w, rise_in), (q, w, rise_in), (half, e, h_out), (half, -e, h_out)]
      top = [(cx + c * x - s * y, cy + s * x + c * y, z) for x, y, z in local]
      name = _wedge_mesh(spec, f"slope_{tag}_{k}", top, bottom)
      geom = body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=name)
      geoms.append(TerrainGeometry(geom=geom, color=_GROUND_RGBA))
    return TerrainOutput(origin=np.array([cx, cy, h_in]), geometries=geoms)


@dataclass(kw_only=True)
class PillarForestTerrainCfg(SubTerrainCfg):
  """A "forest" of static pillars (cylinders and boxes) on top of a base sub-terrain.

  Pillar density (per m^2) is interpolated by difficulty, so the curriculum level sets
  how dense the forest is. A disc of ``clear_radius`` around the spawn is kept free.
  Pillars go into their own static body and geom group so that the maps and the
  collision sensor can tell them apart from the ground.
  """

  base: SubTerrainCfg = field(default_factory=lambda: _flat_base())
  """Ground under the forest (any mjlab or FocusNav sub-terrain)."""
  density_range: tuple[float, float] = (0.02, 0.15)
  """Pillars per square metre at difficulty 0 and 1."""
  radius_range: tuple[float, float] = (0.1, 0.3)
  """Pillar radius (cylinders) or half-width (boxes) [m]."""
  height: float = 2.0
  """Pillar top above the tile ground level [m]."""
  clear_radius: float = 1.0
  """No pillar centre closer than this to the spawn origin [m]."""
  box_fraction: float = 0.3
  """Fraction of pillars that are boxes instead of cylinders."""

  def num_pillars(self, difficulty: float) -> int:
    return _count_on_tile(self.density_range, difficulty, self.size)

  def function(
    self, difficulty: float, spec: mujoco.MjSpec, rng: np.random.Generator
  ) -> TerrainOutput:
    self.base.size = self.size
    out = self.base.function(difficulty, spec, rng)
    body = spec.body(PILLAR_BODY) or spec.worldbody.add_body(name=PILLAR_BODY)
    for _ in range(self.num_pillars(difficulty)):
      xy = _free_spot(
        rng, self.size, self.radius_range[1], out.origin, self.clear_radius
      )
      if xy is None:
        continue
      r = rng.uniform(*self.radius_range)
      box = rng.uniform() < self.box_fraction
      out.geometries.append(_pillar(body, xy, r, -1.0, self.height, box))
    return out


def _free_spot(
  rng: np.random.Generator, size, margin: float, origin, clear_radius: float
) -> np.ndarray | None:
  """A random (x, y) in the tile, ``margin`` inside its edge and farther than
  ``clear_radius`` from the spawn ``origin``; None after 20 tries."""
  for _attempt in range(20):
    xy = rng.uniform(margin, np.array(size) - margin)
    if np.linalg.norm(xy - origin[:2]) > clear_radius:
      return xy
  return None


def _pillar(
  body: mujoco.MjsBody, xy, r: float, bottom: float, top: float, box: bool
) -> TerrainGeometry:
  """A static obstacle from ``bottom`` to ``top`` [m]: a box of half-width ``r`` or a
  cylinder of radius ``r``, in the pillar geom group."""
  hz = (top - bottom) / 2
  pos = (float(xy[0]), float(xy[1]), bottom + hz)
  if box:
    geom = body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=(r, r, hz), pos=pos)
  else:
    geom = body.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=(r, hz, 0), pos=pos)
  geom.group = PILLAR_GROUP
  geom.mass = 0
  geom.rgba = _PILLAR_RGBA
  return TerrainGeometry(geom=geom, color=_PILLAR_RGBA)


def _flat_base() -> SubTerrainCfg:
  from mjlab.terrains import BoxFlatTerrainCfg

  return BoxFlatTerrainCfg()


@dataclass(kw_only=True)
class StaticObstaclesTerrainCfg(SubTerrainCfg):
  """Static obstacles (boxes and pillars) standing on a base sub-terrain's surface.

  The base is built as usual; a copy of it, built from the same random state on a
  scratch model, is ray-cast from above to find the ground under each obstacle, whose
  bottom then sits on the highest ground under its footprint (sunk 5 cm into it) and
  whose top is ``height_range`` above that. Density (per m^2) is interpolated by
  difficulty; a disc of ``clear_radius`` around the spawn stays free. Obstacles go into
  the pillar body and geom group, like the forest's.
  """

  base: SubTerrainCfg = field(default_factory=lambda: _flat_base())
  """Ground under the obstacles (any mjlab or FocusNav sub-terrain)."""
  density_range: tuple[float, float] = (0.02, 0.06)
  """Obstacles per square metre at difficulty 0 and 1."""
  size_range: tuple[float, float] = (0.15, 0.35)
  """Box half-width or pillar radius [m]."""
  height_range: tuple[float, float] = (0.4, 1.5)
  """Obstacle top above the ground under it [m] (boxes low, pillars up to the top)."""
  box_fraction: float = 0.6
  """Fraction of obstacles that are boxes instead of cylinders."""
  clear_radius: float = 1.2
  """No obstacle centre closer than this to the spawn origin [m]."""

  def num_obstacles(self, difficulty: float) -> int:
    return _count_on_tile(self.density_range, difficulty, self.size)

  def function(
    self, difficulty: float, spec: mujoco.MjSpec, rng: np.random.Generator
  ) -> TerrainOutput:
    import copy

    self.base.size = self.size
    scratch_rng = copy.deepcopy(rng)
    out = self.base.function(difficulty, spec, rng)
    ground = _GroundProbe(self.base, difficulty, scratch_rng)
    body = spec.body(PILLAR_BODY) or spec.worldbody.add_body(name=PILLAR_BODY)
    margin = self.size_range[1] + 0.1
    for _ in range(self.num_obstacles(difficulty)):
      xy = _free_spot(rng, self.size, margin, out.origin, self.clear_radius)
      if xy is None:
        continue
      r = float(rng.uniform(*self.size_range))
      box = rng.uniform() < self.box_fraction
      floor = ground.highest(xy, r)
      if floor is None:  # nothing under it (a void): skip
        continue
      top = floor + float(rng.uniform(*self.height_range))
      out.geometries.append(_pillar(body, xy, r, floor - 0.05, top, box))
    return out


class _GroundProbe:
  """Heights of a sub-terrain's surface, from a scratch copy of it (same random
  state) compiled on its own and ray-cast from above (``mujoco.mj_ray``)."""

  def __init__(
    self, cfg: SubTerrainCfg, difficulty: float, rng: np.random.Generator
  ) -> None:
    spec = mujoco.MjSpec()
    spec.worldbody.add_body(name="terrain")
    cfg.function(difficulty, spec, rng)
    self.model = spec.compile()
    self.data = mujoco.MjData(self.model)
    mujoco.mj_forward(self.model, self.data)
    self._geomid = np.zeros(1, dtype=np.int32)

  def height(self, x: float, y: float) -> float | None:
    """Ground z under (x, y) of the tile, None where nothing is below."""
    start = np.array([x, y, 50.0])
    d = mujoco.mj_ray(
      self.model,
      self.data,
      start,
      np.array([0.0, 0.0, -1.0]),
      None,
      1,
      -1,
      self._geomid,
    )
    return None if d < 0 else 50.0 - d

  def highest(self, xy: np.ndarray, radius: float) -> float | None:
    """The highest ground under a footprint of ``radius`` around ``xy`` (centre and
    eight rim points); None if any of them has nothing below."""
    angles = np.arange(8) * np.pi / 4
    points = [(0.0, 0.0)] + [(radius * np.cos(a), radius * np.sin(a)) for a in angles]
    zs = [self.height(xy[0] + dx, xy[1] + dy) for dx, dy in points]
    return None if any(z is None for z in zs) else max(zs)


CROWD_PATCHES = "crowd"
"""Name of the flat-patch set that marks a crowd tile (``CrowdTerrainCfg``)."""


@dataclass(kw_only=True)
class CrowdTerrainCfg(SubTerrainCfg):
  """A base sub-terrain with a crowd walking on it (paper: crowd-dense scenes).

  The terrain is the base's; what makes the tile a crowd tile is its ``crowd`` flat
  patches (mjlab's per-tile point sets): one point per person, where that person may
  start, at least ``clear_radius`` from the spawn. mjlab fills the unused slots of
  every tile with the tile's spawn origin, so the number of patch points away from it
  is the tile's crowd size, which the goal command reads to wake that many person-sized
  moving obstacles for the envs on the tile (``focusnav.tasks.nav.env_cfgs`` adds the
  people to the scene when the terrain has crowd tiles).
  """

  base: SubTerrainCfg = field(default_factory=lambda: _flat_base())
  people_range: tuple[int, int] = (8, 16)
  """People on the tile at difficulty 0 and 1."""
  clear_radius: float = 1.5
  """No person's start point within this distance of the spawn [m]."""

  def __post_init__(self) -> None:
    if not 0 < self.people_range[0] <= self.people_range[1]:
      raise ValueError(f"people_range must be 0 < lo <= hi, got {self.people_range}")
    self.flat_patch_sampling = {
      CROWD_PATCHES: FlatPatchSamplingCfg(num_patches=self.people_range[1])
    }

  def people(self, difficulty: float) -> int:
    return int(round(_lerp(self.people_range, difficulty)))

  def function(
    self, difficulty: float, spec: mujoco.MjSpec, rng: np.random.Generator
  ) -> TerrainOutput:
    self.base.size = self.size
    out = self.base.function(difficulty, spec, rng)
    points = []
    for _attempt in range(10 * self.people_range[1]):
      xy = _free_spot(rng, self.size, 0.5, out.origin, self.clear_radius)
      if xy is not None:
        points.append((float(xy[0]), float(xy[1]), float(out.origin[2])))
      if len(points) == self.people(difficulty):
        break
    else:
      raise ValueError(f"no room for a crowd on a {self.size} m tile")
    patches = dict(out.flat_patches or {})
    patches[CROWD_PATCHES] = np.array(points)
    return TerrainOutput(
      origin=out.origin, geometries=out.geometries, flat_patches=patches
    )


def max_crowd(sub_terrains: dict[str, SubTerrainCfg]) -> int:
  """Most people on any crowd tile of these sub-terrains (0: no crowd tiles)."""
  return max(
    (
      s.people_range[1] for s in sub_terrains.values() if isinstance(s, CrowdTerrainCfg)
    ),
    default=0,
  )
