"""Which sub-terrain each tile of a generated world holds.

mjlab's ``TerrainGenerator`` draws each tile's sub-terrain and difficulty from its
seeded generator (``curriculum=False``, as every evaluation world here) and keeps
only the tiles' origins. An episode record names its tile (row, column); this module
names what is on it, so that outcomes can be broken down by ground (a fall on 22°
slopes is not a fall on rough ground). The layout is found by generating the world
again from the same config on a blank ``MjSpec``: with the same seed the generator
makes the same draws, and each tile's sub-terrain config and difficulty are read
where the generator places the tile.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass


@dataclass(frozen=True)
class Tile:
  """One tile of a generated world."""

  sub_terrain: str
  """Key of the generator config's ``sub_terrains``."""
  difficulty: float
  """The difficulty it was generated at, in the config's ``difficulty_range``."""


def tile_layout(gen_cfg) -> list[list[Tile]]:
  """[num_rows][num_cols] the tiles of the world ``gen_cfg`` (an mjlab
  ``TerrainGeneratorCfg``) generates, as the env's terrain lays them out.

  Raises:
    ValueError: ``gen_cfg`` has no seed, so no two generations agree.
  """
  import mujoco
  from mjlab.terrains.terrain_generator import TerrainGenerator

  if gen_cfg.seed is None:
    raise ValueError("a terrain generator without a seed has no reproducible layout")
  gen = TerrainGenerator(copy.deepcopy(gen_cfg), device="cpu")
  names = {id(sub): name for name, sub in gen.cfg.sub_terrains.items()}
  tiles: dict[tuple[int, int], Tile] = {}
  place = gen._create_terrain_geom  # where each tile's config and difficulty meet

  def recording(spec, position, difficulty, sub_cfg, row, col):
    tiles[(int(row), int(col))] = Tile(names[id(sub_cfg)], float(difficulty))
    return place(spec, position, difficulty, sub_cfg, row, col)

  gen._create_terrain_geom = recording
  gen.compile(mujoco.MjSpec())
  rows, cols = gen.terrain_origins.shape[:2]
  if len(tiles) != rows * cols:  # mjlab placed tiles some other way
    raise RuntimeError(f"recorded {len(tiles)} of {rows * cols} tiles")
  return [[tiles[(r, c)] for c in range(cols)] for r in range(rows)]


def tile_names(gen_cfg) -> list[list[str]] | None:
  """[num_rows][num_cols] each tile's sub-terrain name, or None where the world has
  a single kind of sub-terrain (nothing to tell apart)."""
  if len(gen_cfg.sub_terrains) < 2:
    return None
  return [[t.sub_terrain for t in row] for row in tile_layout(gen_cfg)]
