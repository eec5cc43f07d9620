"""The navigation world (paper Fig. 3) and the four evaluation scenarios (Table 1)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from mjlab.terrains import (
  BoxFlatTerrainCfg,
  BoxInvertedPyramidStairsTerrainCfg,
  BoxPyramidStairsTerrainCfg,
  HfRandomUniformTerrainCfg,
)
from mjlab.terrains.terrain_generator import SubTerrainCfg, TerrainGeneratorCfg

from focusnav.terrains.sub_terrains import (
  CrowdTerrainCfg,
  GapTerrainCfg,
  PillarForestTerrainCfg,
  PyramidSlopeTerrainCfg,
  StaticObstaclesTerrainCfg,
)

TILE_SIZE = 10.0
"""Side of one env tile [m]: goals up to 6 m away stay inside (``docs/design.md``)."""

STAIR_HEIGHT_RANGE = (0.02, 0.20)
"""Step rise over the curriculum [m]; 0.16 m is reached at 78 % of the levels."""


def rough_ground() -> HfRandomUniformTerrainCfg:
  """Random rough ground, 1-6 cm bumps.

  A heightfield rather than a grid of boxes: one geom per tile instead of hundreds
  keeps MuJoCo Warp's CPU collision pass fast (``docs/benchmarks.md``); the price is
  slower map rays on these tiles only.
  """
  return HfRandomUniformTerrainCfg(
    noise_range=(0.01, 0.06), noise_step=0.01, border_width=0.25
  )


def stairs_cfg(**kw) -> dict:
  """The stairs of the world: five 0.3 m steps between a 4 m platform and a 1.5 m
  flat border (enough to climb, half the geoms of filling the tile with steps)."""
  return dict(
    step_height_range=STAIR_HEIGHT_RANGE,
    step_width=0.3,
    platform_width=4.0,
    border_width=1.5,
    **kw,
  )


def with_static_obstacles(
  base: SubTerrainCfg, density_range: tuple[float, float] = (0.02, 0.06)
) -> StaticObstaclesTerrainCfg:
  """``base`` with boxes and pillars standing on its surface."""
  return StaticObstaclesTerrainCfg(base=base, density_range=density_range)


def unstructured_sub_terrains(
  obstacle_density: tuple[float, float] | None = (0.02, 0.06),
) -> dict[str, SubTerrainCfg]:
  """Stairs up and down, slopes, gaps and rough ground (with a forest on it), each
  with static obstacles (boxes and pillars on its surface) at ``obstacle_density``
  per m^2 over the difficulty (None: bare terrain)."""
  bare = _bare_unstructured()
  if obstacle_density is None:
    return bare
  return {
    name: sub
    if isinstance(sub, PillarForestTerrainCfg)
    else with_static_obstacles(sub, obstacle_density)
    for name, sub in bare.items()
  }


def _bare_unstructured() -> dict[str, SubTerrainCfg]:
  """Stairs up and down, slopes, gaps and rough ground (with a forest on it)."""
  stairs = stairs_cfg()
  return {
    "stairs_down": BoxPyramidStairsTerrainCfg(**stairs),
    "stairs_up": BoxInvertedPyramidStairsTerrainCfg(**stairs),
    "slope_down": PyramidSlopeTerrainCfg(slope_range_deg=(0.0, 22.0)),
    "slope_up": PyramidSlopeTerrainCfg(slope_range_deg=(0.0, 22.0), inverted=True),
    "gaps": GapTerrainCfg(gap_width_range=(0.05, 0.30), ring_width=1.2),
    "rough": rough_ground(),
    "forest_rough": PillarForestTerrainCfg(base=rough_ground()),
  }


def flat_sub_terrains() -> dict[str, SubTerrainCfg]:
  """Flat ground, open and with a pillar forest."""
  return {
    "flat": BoxFlatTerrainCfg(proportion=0.3),
    "forest": PillarForestTerrainCfg(proportion=0.7),
  }


def nav_terrain_cfg(
  kind: Literal["rough", "flat", "unstructured"],
  num_rows: int = 10,
  curriculum: bool = True,
  seed: int | None = 0,
  crowd: bool = False,
) -> TerrainGeneratorCfg:
  """Terrain grid: one column per sub-terrain, rows are curriculum levels.

  ``rough`` mixes every sub-terrain of the paper (flat, forest, stairs, slopes, gaps,
  rough ground); ``flat`` has flat tiles with and without forest; ``unstructured``
  has no flat tiles. ``crowd`` adds a column of crowd tiles (flat ground, 8-16
  people over the difficulty; ``CrowdTerrainCfg``).
  """
  if kind == "flat":
    subs = flat_sub_terrains()
  elif kind == "unstructured":
    subs = unstructured_sub_terrains()
  elif kind == "rough":
    subs = {**flat_sub_terrains(), **unstructured_sub_terrains()}
  else:
    raise ValueError(f"unknown terrain kind {kind!r}; use rough, flat or unstructured")
  if crowd:
    subs["crowd"] = CrowdTerrainCfg()
  return _terrain_grid(subs, num_rows, curriculum, seed)


def _terrain_grid(
  subs: dict[str, SubTerrainCfg], num_rows: int, curriculum: bool, seed: int | None
) -> TerrainGeneratorCfg:
  """One column per sub-terrain of 10 m tiles, ``num_rows`` rows, a 5 m border."""
  return TerrainGeneratorCfg(
    size=(TILE_SIZE, TILE_SIZE),
    border_width=5.0,
    num_rows=num_rows,
    num_cols=len(subs),
    curriculum=curriculum,
    sub_terrains=subs,
    seed=seed,
    add_lights=True,
  )


@dataclass(frozen=True)
class Scenario:
  """A named evaluation world."""

  world: str
  """Key of ``SCENARIO_WORLDS``: the sub-terrains and their difficulty."""
  moving_obstacles: int = 0
  """Moving obstacles per env (people of crowd tiles come with the world)."""
  description: str = ""


SCENARIOS: dict[str, Scenario] = {
  # Paper Table 1.
  "flat-static": Scenario("flat", 0, description="flat ground, open and forest"),
  "flat-dynamic": Scenario("flat", 4, description="flat-static + 4 moving obstacles"),
  "unstructured-static": Scenario(
    "unstructured", 0, description="stairs, slopes, gaps, rough ground, with obstacles"
  ),
  "unstructured-dynamic": Scenario(
    "unstructured", 4, description="unstructured-static + 4 moving obstacles"
  ),
  # Crowds (the paper trains with crowd-dense scenes).
  "crowd": Scenario("crowd", 0, description="12 people walking, flat"),
  # The real-world scenes of paper Fig. 10-11.
  "slope-22": Scenario("slope-22", 0, description="22 degree slopes, up and down"),
  "stairs-16cm": Scenario("stairs-16cm", 0, description="16 cm stairs, up and down"),
  "flat-boxes": Scenario("flat-boxes", 0, description="flat ground with boxes"),
  "slope-dynamic": Scenario(
    "slope-22", 4, description="22 degree slopes + 4 moving obstacles"
  ),
  "slope-boxes": Scenario("slope-22-boxes", 0, description="22 degree slopes + boxes"),
  "stairs-boxes": Scenario("stairs-16cm-boxes", 0, description="16 cm stairs + boxes"),
}
"""Evaluation scenarios by name."""


def _boxes(base: SubTerrainCfg) -> StaticObstaclesTerrainCfg:
  return StaticObstaclesTerrainCfg(
    base=base, density_range=(0.06, 0.06), box_fraction=1.0, height_range=(0.3, 0.8)
  )


def _slopes_22() -> dict[str, SubTerrainCfg]:
  return {
    "slope_up": PyramidSlopeTerrainCfg(slope_range_deg=(22.0, 22.0), inverted=True),
    "slope_down": PyramidSlopeTerrainCfg(slope_range_deg=(22.0, 22.0)),
  }


def _stairs_16() -> dict[str, SubTerrainCfg]:
  rise = dict(step_height_range=(0.16, 0.16))
  return {
    "stairs_up": BoxInvertedPyramidStairsTerrainCfg(**{**stairs_cfg(), **rise}),
    "stairs_down": BoxPyramidStairsTerrainCfg(**{**stairs_cfg(), **rise}),
  }


SCENARIO_WORLDS = {
  "flat": flat_sub_terrains,
  "unstructured": unstructured_sub_terrains,
  "crowd": lambda: {"crowd": CrowdTerrainCfg(people_range=(12, 12))},
  "slope-22": _slopes_22,
  "stairs-16cm": _stairs_16,
  "flat-boxes": lambda: {"flat": _boxes(BoxFlatTerrainCfg())},
  "slope-22-boxes": lambda: {k: _boxes(v) for k, v in _slopes_22().items()},
  "stairs-16cm-boxes": lambda: {k: _boxes(v) for k, v in _stairs_16().items()},
}
"""World name -> the sub-terrains of its tiles."""


def scenario_terrain_cfg(name: str, num_rows: int = 5, seed: int = 0):
  """Terrain grid of scenario ``name``: its sub-terrains, one column each, random
  difficulty (a fixed one where the scene fixes it: slopes, stairs)."""
  if name not in SCENARIOS:
    raise ValueError(f"unknown scenario {name!r}; valid: {', '.join(SCENARIOS)}")
  world = SCENARIOS[name].world
  if world in ("flat", "unstructured"):
    return nav_terrain_cfg(world, num_rows=num_rows, curriculum=False, seed=seed)
  return _terrain_grid(SCENARIO_WORLDS[world](), num_rows, False, seed)
