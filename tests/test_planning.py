"""The batched planner against a reference Dijkstra (scipy) and known cases."""

import math

import numpy as np
import pytest
import torch
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from focusnav.grid import BevGridCfg
from focusnav.planning import (
  dilate,
  geodesic_distance,
  plan_waypoints,
  resample_polyline,
)
from focusnav.planning.waypoints import cell_of, edge_point

RES = 0.1
GRID = BevGridCfg(x_range=(-1.0, 3.0), y_range=(-2.0, 2.0), xy_resolution=RES)
"""A 40 x 40 grid of 0.1 m cells, on which the expected paths below are worked out."""


def reference_distance(blocked: np.ndarray, goal: tuple[int, int], cell: float):
  """Dijkstra on the same graph, built edge by edge."""
  h, w = blocked.shape
  idx = np.arange(h * w).reshape(h, w)
  rows, cols, vals = [], [], []
  for i in range(h):
    for j in range(w):
      if blocked[i, j]:
        continue
      for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
          a, b = i + di, j + dj
          if (di, dj) == (0, 0) or not (0 <= a < h and 0 <= b < w) or blocked[a, b]:
            continue
          if di and dj and (blocked[i + di, j] or blocked[i, j + dj]):
            continue
          rows.append(idx[i, j])
          cols.append(idx[a, b])
          vals.append(cell * (math.sqrt(2) if di and dj else 1.0))
  graph = csr_matrix((vals, (rows, cols)), shape=(h * w, h * w))
  if blocked[goal]:
    return np.full((h, w), np.inf)
  d = dijkstra(graph, indices=idx[goal]).reshape(h, w)
  d[blocked] = np.inf
  return d


def test_geodesic_distance_equals_dijkstra_on_random_grids():
  gen = torch.Generator().manual_seed(0)
  b, h, w = 6, 17, 23
  blocked = (
    torch.rand(b, h, w, generator=gen) < torch.linspace(0.0, 0.45, b)[:, None, None]
  )
  goal = torch.stack(
    [
      torch.randint(0, h, (b,), generator=gen),
      torch.randint(0, w, (b,), generator=gen),
    ],
    dim=-1,
  )
  blocked[torch.arange(b), goal[:, 0], goal[:, 1]] = False
  got = geodesic_distance(blocked, goal, RES).numpy()
  for k in range(b):
    want = reference_distance(blocked[k].numpy(), tuple(goal[k].tolist()), RES)
    assert np.array_equal(np.isinf(got[k]), np.isinf(want))
    fin = np.isfinite(want)
    np.testing.assert_allclose(got[k][fin], want[fin], rtol=0, atol=1e-5)


def test_corner_rule_forbids_cutting_between_two_blocked_cells():
  blocked = torch.zeros(1, 3, 3, dtype=torch.bool)
  blocked[0, 0, 1] = blocked[0, 1, 0] = True  # the two cells beside the diagonal
  d = geodesic_distance(blocked, torch.tensor([[0, 0]]), 1.0)
  assert math.isinf(float(d[0, 1, 1]))  # (0, 0) is walled in: no diagonal escape
  blocked[0, 1, 0] = False
  d = geodesic_distance(blocked, torch.tensor([[0, 0]]), 1.0)
  assert float(d[0, 1, 1]) == pytest.approx(2.0)  # around the corner, not sqrt(2)
  assert float(d[0, 2, 2]) == pytest.approx(2.0 + 2**0.5)  # no first diagonal either


def test_a_wall_with_one_gap_sends_the_path_through_the_gap():
  grid = GRID
  h, w = grid.map_shape
  trav = torch.ones(1, h, w, dtype=torch.bool)
  i_wall = cell_of(torch.tensor([1.5, 0.0]), grid)[0]
  trav[0, i_wall, :] = False
  j_gap = cell_of(torch.tensor([0.0, 1.2]), grid)[1]
  trav[0, i_wall, j_gap - 3 : j_gap + 4] = True  # a 0.7 m gap at y = 1.2 m
  plan = plan_waypoints(trav, torch.tensor([[2.8, 0.0]]), grid, 20, horizon=10.0)
  q = plan.waypoints[0]
  assert bool(plan.reaches_goal[0])
  near_wall = q[(q[:, 0] - 1.5).abs() < 0.15]
  assert len(near_wall) > 0 and (near_wall[:, 1] > 0.85).all()
  assert torch.allclose(q[-1], torch.tensor([2.8, 0.0]), atol=1e-5)
  assert float(plan.path_length[0]) > 3.5  # a detour: the straight line is 2.8 m


def test_resampling_spacing_is_equal_arc_length():
  pts = torch.tensor([[[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [1.0, 2.0]]])
  arc = torch.tensor([[0.5, 1.0, 1.5, 3.0, 4.0]])
  got = resample_polyline(pts, arc)[0]
  want = torch.tensor([[0.5, 0.0], [1.0, 0.0], [1.0, 0.5], [1.0, 2.0], [1.0, 2.0]])
  torch.testing.assert_close(got, want)
  grid = GRID
  for goal, horizon in (((2.5, 0.0), None), ((2.0, 1.5), None), ((6.0, 0.0), 2.0)):
    plan = plan_waypoints(
      torch.ones(1, *grid.map_shape, dtype=torch.bool),
      torch.tensor([goal]),
      grid,
      horizon=horizon,
    )
    span = min(float(plan.path_length[0]), horizon or grid.x_range[1])
    steps = torch.diff(torch.cat([torch.zeros(1, 2), plan.waypoints[0]]), dim=0)
    # Straight-line gaps equal the arc spacing up to the path's few kinks.
    assert (steps.norm(dim=-1) - span / 5).abs().max() < 0.05


def test_a_walled_in_goal_gets_the_path_to_the_nearest_reachable_cell():
  grid = GRID
  h, w = grid.map_shape
  trav = torch.ones(1, h, w, dtype=torch.bool)
  goal = torch.tensor([[2.0, 1.0]])
  gi, gj = cell_of(goal[0], grid).tolist()
  trav[0, gi - 5 : gi + 6, gj - 5 : gj + 6] = False
  trav[0, gi - 2 : gi + 3, gj - 2 : gj + 3] = True  # a free room inside a thick wall
  plan = plan_waypoints(trav, goal, grid, 5, horizon=10.0, clearance=0.0)
  assert not bool(plan.reaches_goal[0])
  end = plan.waypoints[0, -1]
  # The nearest reachable cells are just outside the wall, 0.6 m from the goal.
  assert float((end - goal[0]).norm()) == pytest.approx(0.6, abs=0.08)


def test_a_goal_outside_the_map_is_planned_to_the_edge_in_its_direction():
  grid = GRID
  goal = torch.tensor([[6.0, 1.5]])
  edge = edge_point(goal, grid)[0]
  assert float(edge[0]) == pytest.approx(2.95) and float(edge[1]) == pytest.approx(
    1.5 * 2.95 / 6.0
  )
  trav = torch.ones(1, *grid.map_shape, dtype=torch.bool)
  plan = plan_waypoints(trav, goal, grid, horizon=10.0)
  assert bool(plan.reaches_goal[0])
  torch.testing.assert_close(plan.waypoints[0, -1], edge, atol=1e-5, rtol=0)


def test_a_batch_of_mixed_cases_in_one_call():
  grid = GRID
  h, w = grid.map_shape
  trav = torch.ones(4, h, w, dtype=torch.bool)
  trav[1, 20:25, :] = False  # env 1: a wall across the whole map: goal unreachable
  trav[2, 15, 10:30] = False  # env 2: a wall to go around
  goals = torch.tensor([[1.0, 0.5], [2.5, 0.0], [2.0, 0.0], [-3.0, 0.0]])
  plan = plan_waypoints(trav, goals, grid, 5, horizon=10.0)
  assert plan.waypoints.shape == (4, 5, 2)
  assert plan.reaches_goal.tolist() == [True, False, True, True]
  assert float((plan.waypoints[0, -1] - goals[0]).norm()) < 1e-5
  # The octile path over cells (1.21 m) plus the robot's and the goal's offsets from
  # their cell centres.
  assert float(goals[0].norm()) <= float(plan.path_length[0]) <= 1.21 + 0.15
  assert float(plan.waypoints[1, -1, 0]) < 1.0  # stops before the wall at x >= 1 m
  assert float(plan.path_length[2]) > 2.3
  assert float(plan.waypoints[3, -1, 0]) == pytest.approx(-0.95)  # behind: the edge
  # One env at a time gives the same plans.
  for k in range(4):
    one = plan_waypoints(trav[k : k + 1], goals[k : k + 1], grid, 5, horizon=10.0)
    torch.testing.assert_close(one.waypoints[0], plan.waypoints[k])


def test_dilation_by_the_clearance_radius():
  blocked = torch.zeros(1, 9, 9, dtype=torch.bool)
  blocked[0, 4, 4] = True
  grown = dilate(blocked, 2.5)
  assert int(grown.sum()) == 21  # cells within 2.5 cells: the disc of radius 2.5
  assert bool(grown[0, 6, 5]) and not bool(grown[0, 6, 6])


def test_the_waypoints_lie_on_free_cells_and_the_horizon_caps_them():
  grid = GRID
  gen = torch.Generator().manual_seed(3)
  trav = torch.rand(8, *grid.map_shape, generator=gen) > 0.04
  goals = torch.rand(8, 2, generator=gen) * torch.tensor([8.0, 8.0]) - 4.0
  plan = plan_waypoints(trav, goals, grid, 5)
  q = plan.waypoints
  assert (q[:, :, 0] >= grid.x_range[0]).all() and (q[:, :, 0] <= grid.x_range[1]).all()
  gaps = torch.diff(torch.cat([torch.zeros(8, 1, 2), q], dim=1), dim=1).norm(dim=-1)
  assert (gaps.sum(dim=1) <= grid.x_range[1] + 1e-4).all()
  cells = cell_of(q, grid)
  rows = torch.arange(8)[:, None]
  assert trav[rows, cells[..., 0], cells[..., 1]].float().mean() > 0.95


def test_wide_regions_drop_strips_a_step_wide_and_keep_wider_parts():
  from focusnav.planning import wide_regions

  mask = torch.zeros(1, 30, 30, dtype=torch.bool)
  mask[0, 5:25, 3:6] = True  # a strip 3 cells wide (a trench crossed in a step)
  mask[0, 10:20, 15:25] = True  # a 10 x 10 block (a pit)
  wide = wide_regions(mask, 4.0)
  assert not wide[0, :, :10].any()  # the strip is gone
  assert wide[0, 12:18, 17:23].all()  # the pit's inside stays
  assert not (wide & ~mask).any()  # never more than the mask
  assert torch.equal(wide_regions(mask, 1.0), mask)  # nothing narrower than a cell
