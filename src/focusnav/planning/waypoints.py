"""Ground-truth waypoints q_k (eq. 9): the shortest path from the robot towards the
goal on the privileged traversability map, resampled at equal arc length.

The plan, for every env at once:

1. Blocked cells: non-traversable cells of I_t (obstacles at their current pose, gaps,
   void) dilated by the robot's clearance radius; the robot's own cell stays free.
2. The target: the goal's cell; a goal outside the map is planned to through the map
   edge in its direction (the point where the robot-goal segment leaves the grid); if
   that cell cannot be reached (walled in), the reachable cell nearest the goal.
3. The geodesic distance from the robot (``geodesic_distance``, exact), then the path
   traced back from the target down that distance field to the robot: a polyline
   from the robot's position through the centres of the cells between to the goal
   (or the stand-in cell's centre).
4. N points at equal arc length over the first ``horizon`` metres of the path (or the
   whole path when the target is nearer): q_k at arc length k / N of that span, so
   q_1 is nearest the robot and q_N at the horizon (or on the target).

Everything is in the robot's yaw frame, like c_t: metres, x forward, y left, the robot
at (0, 0), cells of a ``BevGridCfg``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from focusnav.grid import BevGridCfg
from focusnav.planning.geodesic import OFFSETS, geodesic_distance, neighbour_costs


@dataclass
class WaypointPlan:
  waypoints: torch.Tensor
  """[B, N, 2] q_1 .. q_N, yaw frame [m]; q_1 nearest the robot."""
  path_length: torch.Tensor
  """[B] length of the whole path from the robot to the target [m]."""
  reaches_goal: torch.Tensor
  """[B] bool: the target is the goal (or its map-edge point), not a nearest stand-in."""


def dilate(blocked: torch.Tensor, radius_cells: float) -> torch.Tensor:
  """[B, H, W] bool: cells within ``radius_cells`` (centre to centre) of a blocked one."""
  r = int(math.floor(radius_cells + 1e-9))
  if r < 1:
    return blocked.clone()
  d = torch.arange(-r, r + 1, device=blocked.device, dtype=torch.float32)
  disc = (d[:, None] ** 2 + d[None, :] ** 2 <= radius_cells**2 + 1e-9).float()
  hits = F.conv2d(blocked.float().unsqueeze(1), disc[None, None], padding=r)
  return hits.squeeze(1) > 0.5


def wide_regions(mask: torch.Tensor, max_width_cells: float) -> torch.Tensor:
  """[B, H, W] bool: the cells of ``mask`` [B, H, W] in parts wider than
  ``max_width_cells``: a morphological opening (erosion, then dilation) with a disc
  of radius ``max_width_cells / 2``, so that strips up to ``max_width_cells`` wide
  vanish and wider parts stay (up to the disc's rounding at their corners)."""
  r = max_width_cells / 2
  if r < 1:
    return mask.clone()
  # The grid's border counts as inside (a strip along the edge is still a strip).
  eroded = ~dilate(~mask, r)
  return dilate(eroded, r) & mask


def cell_of(xy: torch.Tensor, grid: BevGridCfg) -> torch.Tensor:
  """[..., 2] long (row, col) of the cells containing yaw-frame points [..., 2] (may
  lie outside the grid)."""
  r = grid.xy_resolution
  i = torch.floor((xy[..., 0] - grid.x_range[0]) / r)
  j = torch.floor((xy[..., 1] - grid.y_range[0]) / r)
  return torch.stack([i, j], dim=-1).long()


def edge_point(goal_xy: torch.Tensor, grid: BevGridCfg) -> torch.Tensor:
  """[B, 2] the goal if it lies in the grid, else where the segment from the robot
  (0, 0) to the goal leaves the grid (half a cell inside its border)."""
  half = grid.xy_resolution / 2
  lo = goal_xy.new_tensor([grid.x_range[0] + half, grid.y_range[0] + half])
  hi = goal_xy.new_tensor([grid.x_range[1] - half, grid.y_range[1] - half])
  safe = torch.where(goal_xy.abs() < 1e-9, torch.full_like(goal_xy, 1e-9), goal_xy)
  t_axis = torch.where(safe > 0, hi / safe, lo / safe).clamp(min=0.0)
  t = torch.minimum(t_axis.min(dim=-1).values, torch.ones_like(goal_xy[:, 0]))
  return goal_xy * t.unsqueeze(-1)


def trace_path(
  dist: torch.Tensor,
  blocked: torch.Tensor,
  target: torch.Tensor,
  source: torch.Tensor,
  cell_size: float,
) -> torch.Tensor:
  """Cells from ``target`` back to ``source`` (where ``dist`` is 0), each step to the
  neighbour on a shortest path (its distance plus the step cost smallest).

  Each cell's step is chosen once for the whole grid; among equally short
  continuations it takes the move that points most directly at the source (a penalty
  far below the smallest difference of two path lengths on the grid), so paths run
  straight rather than zigzag.

  Args:
    dist: [B, H, W] geodesic distance from the source; finite at ``target``.
    blocked: [B, H, W] the grid ``dist`` was computed on.
    target: [B, 2] long (row, col).
    source: [B, 2] long (row, col).
    cell_size: [m].

  Returns:
    [B, L, 2] long cells, target first; an env that arrived repeats the source cell.
  """
  b, h, w = dist.shape
  dev = dist.device
  rows = torch.arange(b, device=dev)
  costs = neighbour_costs(blocked, cell_size)  # [8, B, H, W]
  padded = F.pad(dist, (1, 1, 1, 1), value=math.inf)
  offsets = torch.tensor(OFFSETS, device=dev, dtype=torch.float32)  # [8, 2]
  moves = offsets / offsets.norm(dim=-1, keepdim=True)
  ii, jj = torch.meshgrid(
    torch.arange(h, device=dev), torch.arange(w, device=dev), indexing="ij"
  )
  to_source = torch.stack(
    [source[:, 0, None, None] - ii, source[:, 1, None, None] - jj], dim=-1
  ).float()  # [B, H, W, 2]
  to_source = to_source / to_source.norm(dim=-1, keepdim=True).clamp(min=1e-6)
  through = torch.stack(
    [
      padded[:, 1 + di : 1 + di + h, 1 + dj : 1 + dj + w] + costs[k]
      for k, (di, dj) in enumerate(OFFSETS)
    ],
    dim=-1,
  )  # [B, H, W, 8]: distance of the neighbour plus the step to it
  align = to_source @ moves.T  # [B, H, W, 8]
  pred = (through + (1.0 - align) * (1e-5 * cell_size)).argmin(dim=-1).flatten(1)
  step_flat = (offsets[:, 0] * w + offsets[:, 1]).long()
  src = source[:, 0] * w + source[:, 1]
  cur = target[:, 0] * w + target[:, 1]
  path = [cur]
  for _ in range(h * w):
    moving = cur != src
    if not bool(moving.any()):
      break
    cur = torch.where(moving, cur + step_flat[pred[rows, cur]], cur)
    path.append(cur)
  flat = torch.stack(path, dim=1)
  return torch.stack([flat // w, flat % w], dim=-1)


def resample_polyline(points: torch.Tensor, arc: torch.Tensor) -> torch.Tensor:
  """Points at arc lengths ``arc`` [B, N] along polylines ``points`` [B, M, 2] (from
  point 0; zero-length segments allowed; beyond the end: the last point)."""
  if points.shape[1] < 2:  # a path of one point: every waypoint on it
    points = torch.cat([points, points], dim=1)
  seg = (points[:, 1:] - points[:, :-1]).norm(dim=-1)  # [B, M-1]
  cum = torch.cat([seg.new_zeros(seg.shape[0], 1), seg.cumsum(dim=1)], dim=1)
  s = torch.minimum(arc, cum[:, -1:])
  idx = torch.searchsorted(cum, s.contiguous(), right=False).clamp(1, cum.shape[1] - 1)
  c0, c1 = cum.gather(1, idx - 1), cum.gather(1, idx)
  t = torch.where(c1 > c0, (s - c0) / (c1 - c0).clamp(min=1e-12), torch.ones_like(s))
  p0 = points.gather(1, (idx - 1).unsqueeze(-1).expand(-1, -1, 2))
  p1 = points.gather(1, idx.unsqueeze(-1).expand(-1, -1, 2))
  return p0 + t.unsqueeze(-1) * (p1 - p0)


def plan_waypoints(
  traversable: torch.Tensor,
  goal_xy: torch.Tensor,
  grid: BevGridCfg,
  num_waypoints: int = 5,
  horizon: float | None = None,
  clearance: float = 0.25,
) -> WaypointPlan:
  """Ground-truth waypoints q_1..q_N for every env (see the module docstring).

  Args:
    traversable: [B, H, W] I_t on ``grid`` (1 / True = traversable).
    goal_xy: [B, 2] goal in the yaw frame [m] (c_t[:, :2]).
    grid: The map grid.
    num_waypoints: N.
    horizon: Arc length the waypoints span at most [m]; default the grid's forward
      reach (``grid.x_range[1]``).
    clearance: The robot's footprint radius: blocked cells are dilated by it [m].

  Returns:
    ``WaypointPlan``.
  """
  b, h, w = traversable.shape
  if (h, w) != grid.map_shape:
    raise ValueError(
      f"traversability map {h} x {w} is not on the grid {grid.map_shape}"
    )
  dev = traversable.device
  rows = torch.arange(b, device=dev)
  res = grid.xy_resolution
  horizon = grid.x_range[1] if horizon is None else horizon
  blocked = dilate(~traversable.bool(), clearance / res)
  robot = cell_of(torch.zeros(b, 2, device=dev), grid)
  blocked[rows, robot[:, 0], robot[:, 1]] = False
  end = edge_point(goal_xy, grid)
  goal_cell = cell_of(end, grid).clamp(
    min=torch.zeros(2, dtype=torch.long, device=dev),
    max=torch.tensor([h - 1, w - 1], device=dev),
  )
  dist = geodesic_distance(blocked, robot, res)
  reaches = torch.isfinite(dist[rows, goal_cell[:, 0], goal_cell[:, 1]])
  centres = grid.cell_centers(dev).reshape(1, h * w, 2)
  # Stand-in target: the reachable cell nearest the goal (ties: nearer the robot).
  gap = (centres - goal_xy[:, None, :]).norm(dim=-1) + 1e-6 * dist.reshape(b, -1)
  gap = torch.where(torch.isfinite(dist.reshape(b, -1)), gap, math.inf)
  nearest = gap.argmin(dim=-1)
  stand_in = torch.stack([nearest // w, nearest % w], dim=-1)
  target = torch.where(reaches.unsqueeze(-1), goal_cell, stand_in)

  cells = trace_path(dist, blocked, target, robot, res).flip(1)  # robot first
  points = centres[0][cells[..., 0] * w + cells[..., 1]]  # [B, L, 2]
  at_robot = (cells == robot[:, None, :]).all(dim=-1, keepdim=True)
  points = torch.where(at_robot, torch.zeros_like(points), points)
  # The path ends on the goal (or its map-edge point) itself, not its cell's centre.
  last = torch.where(reaches.unsqueeze(-1), end, points[:, -1])
  points[:, -1] = torch.where(at_robot[:, -1], points[:, -1], last)
  length = (points[:, 1:] - points[:, :-1]).norm(dim=-1).sum(dim=1)
  span = torch.minimum(length, torch.full_like(length, horizon))
  k = torch.arange(1, num_waypoints + 1, device=dev, dtype=points.dtype)
  arc = span.unsqueeze(-1) * k / num_waypoints
  return WaypointPlan(resample_polyline(points, arc), length, reaches)
