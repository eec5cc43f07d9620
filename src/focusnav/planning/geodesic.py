"""Geodesic distance on an 8-connected occupancy grid, batched (exact Dijkstra
distances, computed by relaxation to the fixed point).

The graph: one node per free cell; an orthogonal step costs ``cell_size``, a diagonal
step ``√2 · cell_size`` and is allowed only when both orthogonal cells it passes are
free (no corner cutting). Blocked cells have no edges. Every edge is symmetric, so the
distance from a cell to the goal equals the distance from the goal to the cell.

Relaxing every cell from its neighbours, one move direction after the other over the
whole grid (Bellman-Ford on the grid), reaches the fixed point
d(v) = min_u d(u) + w(u, v) after at most as many rounds as the longest shortest path
has cells; with positive weights that fixed point is exactly the shortest-path distance
Dijkstra computes. All envs relax together; the loop runs until no distance changes in
any env.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

OFFSETS = (
  (-1, 0),
  (1, 0),
  (0, -1),
  (0, 1),
  (-1, -1),
  (-1, 1),
  (1, -1),
  (1, 1),
)
"""(di, dj) of the eight moves: four orthogonal, then four diagonal."""

_CHECK_EVERY = 4
"""Rounds between two tests of whether anything still changes."""


def _shifted(x: torch.Tensor, di: int, dj: int, fill) -> torch.Tensor:
  """y[..., i, j] = x[..., i + di, j + dj] (``fill`` outside the grid)."""
  h, w = x.shape[-2:]
  padded = F.pad(x, (1, 1, 1, 1), value=fill)
  return padded[..., 1 + di : 1 + di + h, 1 + dj : 1 + dj + w]


def neighbour_costs(blocked: torch.Tensor, cell_size: float) -> torch.Tensor:
  """[8, B, H, W] cost of the move from cell (i, j) to its neighbour (i + di, j + dj)
  of ``OFFSETS`` (inf where the move is not an edge of the graph)."""
  free = ~blocked
  costs = []
  for di, dj in OFFSETS:
    ok = free & _shifted(free, di, dj, False)
    if di and dj:  # a diagonal passes both orthogonal cells: no corner cutting
      ok = ok & _shifted(free, di, 0, False) & _shifted(free, 0, dj, False)
    step = cell_size * (math.sqrt(2.0) if di and dj else 1.0)
    costs.append(torch.where(ok, step, math.inf))
  return torch.stack(costs).to(torch.float32)


def geodesic_distance(
  blocked: torch.Tensor,
  goal: torch.Tensor,
  cell_size: float,
  max_rounds: int | None = None,
) -> torch.Tensor:
  """Shortest path length from every cell to the goal cell on the 8-connected grid.

  Args:
    blocked: [B, H, W] bool, True where a cell cannot be entered.
    goal: [B, 2] long (row, col) of each env's goal cell.
    cell_size: Side of a cell [m].
    max_rounds: Relaxation rounds at most (default H * W, always enough).

  Returns:
    [B, H, W] float32 distance [m]; inf at blocked cells and where the goal cannot be
    reached (everywhere, if the goal cell itself is blocked).
  """
  b, h, w = blocked.shape
  dev = blocked.device
  rows = torch.arange(b, device=dev)
  dist = torch.full((b, h, w), math.inf, device=dev)
  gi, gj = goal[:, 0].clamp(0, h - 1), goal[:, 1].clamp(0, w - 1)
  inside = (goal[:, 0] == gi) & (goal[:, 1] == gj)
  start = inside & ~blocked[rows, gi, gj]
  dist[rows[start], gi[start], gj[start]] = 0.0
  costs = neighbour_costs(blocked, cell_size)
  padded = torch.full((b, h + 2, w + 2), math.inf, device=dev)
  dist_view = padded[:, 1 : 1 + h, 1 : 1 + w]  # relaxed in place
  dist_view.copy_(dist)
  views = [padded[:, 1 + di : 1 + di + h, 1 + dj : 1 + dj + w] for di, dj in OFFSETS]
  step = torch.empty_like(dist)
  before = dist
  rounds = max_rounds or h * w
  for r in range(1, rounds + 1):
    # In place, move by move: a move sees the values the previous moves improved
    # (still a relaxation: it only ever lowers a distance to that of a real path).
    for k, view in enumerate(views):
      torch.minimum(dist_view, torch.add(view, costs[k], out=step), out=dist_view)
    if r % _CHECK_EVERY and r != rounds:
      continue
    if torch.equal(dist_view, before):
      break
    before = dist_view.clone()
  return dist_view.clone()


def distance_from_field(
  field: torch.Tensor,
  xy: torch.Tensor,
  goal_xy: torch.Tensor,
  tile_half: float,
  cell_size: float,
  clearance: float,
  fallback: bool = True,
) -> torch.Tensor:
  """Geodesic distance to the goal from points off the grid's cell centres (the
  traverse rate's remaining distance).

  The smallest (distance of a nearby cell + straight line to its centre) over the
  cells within ``clearance`` (+ one cell) of the point, which itself may be blocked;
  where no nearby cell reaches the goal, the straight-line distance (``fallback``)
  or inf.

  Args:
    field: [K, M, M] distance of every cell to the goal (``geodesic_distance``) over a
      square tile, row = x index, column = y index [m].
    xy: [K, 2] the points, relative to the tile's centre [m].
    goal_xy: [K, 2] the goal, relative to the tile's centre [m].
    tile_half: Half side of the tile [m] (M = 2 * tile_half / cell_size).
    cell_size: [m].
    clearance: The robot's footprint radius [m].

  Returns:
    [K] distance [m].
  """
  k, m = field.shape[0], field.shape[-1]
  cell = ((xy + tile_half) / cell_size).floor().long().clamp(0, m - 1)
  r = math.ceil(clearance / cell_size) + 1
  d = torch.arange(-r, r + 1, device=field.device)
  di, dj = torch.meshgrid(d, d, indexing="ij")
  ii = (cell[:, 0, None] + di.reshape(1, -1)).clamp(0, m - 1)  # [K, W]
  jj = (cell[:, 1, None] + dj.reshape(1, -1)).clamp(0, m - 1)
  rows = torch.arange(k, device=field.device)[:, None]
  centres = torch.stack([ii, jj], dim=-1).to(xy.dtype) * cell_size + (
    0.5 * cell_size - tile_half
  )
  near = field[rows, ii, jj] + (centres - xy[:, None, :]).norm(dim=-1)
  total = near.min(dim=-1).values
  if not fallback:
    return total
  straight = (goal_xy - xy).norm(dim=-1)
  return torch.where(torch.isfinite(total), total, straight)
