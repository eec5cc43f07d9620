"""Traversability labels that agree with the geometry: a cell is blocked when an
obstacle covers any part of it (a k x k lattice of points per cell), not only its
centre (``focusnav.tasks.nav.mdp.observations``)."""

import math

import pytest
import torch

from focusnav.tasks.nav.mdp.observations import footprint_covers, subcell_offsets

CELL = 0.125


def test_subcell_offsets_are_a_centred_lattice():
  off = subcell_offsets(4, CELL)
  assert off.shape == (16, 2)
  torch.testing.assert_close(off.mean(0), torch.zeros(2))
  assert float(off.abs().max()) == pytest.approx(3 / 8 * CELL)
  assert torch.equal(subcell_offsets(1, CELL), torch.zeros(1, 2))


def _cells(n: int = 6) -> torch.Tensor:
  """[n * n, 2] centres of an axis-aligned grid of CELL cells at the origin."""
  u = (torch.arange(n) - n // 2 + 0.5) * CELL
  gx, gy = torch.meshgrid(u, u, indexing="ij")
  return torch.stack([gx.reshape(-1), gy.reshape(-1)], -1)


@pytest.mark.parametrize("yaw", [0.0, 0.3])
def test_a_thin_pillar_off_the_cell_centres_blocks_the_cells_it_touches(yaw):
  """A pillar of radius 0.05 m (under half a cell) on the corner of four cells
  (0.088 m from each centre): the centre rule sees no pillar at all; with a 4 x 4
  lattice the four cells it touches are blocked and no other. On a grid turned by
  ``yaw`` the lattice turns with it."""
  c, s = math.cos(yaw), math.sin(yaw)
  rot = torch.tensor([[c, -s], [s, c]])
  centres = _cells() @ rot.T  # cell centres, world frame
  corner = torch.tensor([0.0, 0.0]) @ rot.T
  radius = 0.05
  rel = centres - corner
  half = torch.tensor([radius, radius])
  disc = torch.tensor(True)
  centre_rule = footprint_covers(rel, half, disc)
  assert not centre_rule.any()
  offsets = subcell_offsets(4, CELL) @ rot.T
  covered = footprint_covers(rel, half, disc, offsets)
  # The four cells around the corner: the ones whose centres are 0.088 m away.
  touching = (rel.norm(dim=-1) - CELL / math.sqrt(2)).abs() < 1e-5
  assert int(touching.sum()) == 4
  assert torch.equal(covered, touching)


def test_a_box_covers_the_cells_its_footprint_overlaps():
  """A box of half extents (0.2, 0.1) centred 0.03 m off a cell centre: with the
  lattice, every cell whose square overlaps it by more than an eighth of a cell is
  blocked and none that it does not overlap; the centre rule blocks fewer."""
  centres = _cells(8)
  rel = centres - torch.tensor([0.03, 0.03])
  half = torch.tensor([0.2, 0.1])
  box = torch.tensor(False)
  lattice = footprint_covers(rel, half, box, subcell_offsets(4, CELL))
  reach = half + CELL / 2  # the squares overlap iff |d| < half + cell / 2 on both axes
  inner = (rel.abs() < half + 3 / 8 * CELL - 1e-6).all(-1)
  outer = (rel.abs() < reach).all(-1)
  assert bool(lattice[inner].all()) and not bool(lattice[~outer].any())
  assert int(footprint_covers(rel, half, box).sum()) < int(lattice.sum())
