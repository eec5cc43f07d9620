"""The navigation world (paper Fig. 3) and the four evaluation scenarios (Table 1)."""

from __future__ import annotations

from typing import Literal

from mjlab.terrains import (
  BoxFlatTerrainCfg,
  BoxInvertedPyramidStairsTerrainCfg,
  BoxPyramidStairsTerrainCfg,
  HfRandomUniformTerrainCfg,
)
from mjlab.terrains.terrain_generator import SubTerrainCfg, TerrainGeneratorCfg

from focusnav.terrains.sub_terrains import (
  GapTerrainCfg,
  PillarForestTerrainCfg,
  PyramidSlopeTerrainCfg,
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


def unstructured_sub_terrains() -> dict[str, SubTerrainCfg]:
  """Stairs up and down, slopes, gaps and rough ground (with a forest on it)."""
  # Five 0.3 m steps between a 4 m platform and a 1.5 m flat border: enough stairs to
  # climb, and half the geoms of filling the tile with steps (CPU collision cost).
  stairs = dict(
    step_height_range=STAIR_HEIGHT_RANGE,
    step_width=0.3,
    platform_width=4.0,
    border_width=1.5,
  )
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
) -> TerrainGeneratorCfg:
  """Terrain grid: one column per sub-terrain, rows are curriculum levels.

  ``rough`` mixes every sub-terrain of the paper (flat, forest, stairs, slopes, gaps,
  rough ground); ``flat`` has flat tiles with and without forest; ``unstructured``
  has no flat tiles.
  """
  if kind == "flat":
    subs = flat_sub_terrains()
  elif kind == "unstructured":
    subs = unstructured_sub_terrains()
  elif kind == "rough":
    subs = {**flat_sub_terrains(), **unstructured_sub_terrains()}
  else:
    raise ValueError(f"unknown terrain kind {kind!r}; use rough, flat or unstructured")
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


SCENARIOS: dict[str, tuple[str, bool]] = {
  "flat-static": ("flat", False),
  "flat-dynamic": ("flat", True),
  "unstructured-static": ("unstructured", False),
  "unstructured-dynamic": ("unstructured", True),
}
"""Evaluation scenarios of paper Table 1: name -> (terrain kind, moving obstacles)."""
