"""Can an episode be done at all? The earliest contact-free arrival of a disc robot.

An upper bound on what any controller can do in an episode: the robot is a disc of
radius ``robot_radius`` that moves in any direction at up to ``speed`` (no heading,
no turning, no acceleration, no gait), on the static world's free cells (the
geodesic field's finite cells, already kept ``clearance`` from static obstacles)
and never within ``robot_radius`` of a moving obstacle's footprint. The set of
cells it can be in is grown step by step in time:

    R_0     = {start cell}
    R_{k+1} = dilate(R_k, disk of speed x dt) ∩ free_static ∩ ~swept_k

where swept_k holds every cell within ``robot_radius`` of an obstacle's footprint
at any of ``substeps`` times in [t_k, t_{k+1}] (an obstacle cannot pass through the
robot between two samples). The earliest arrival is the first t_k at which R_k
comes within the success radius of the goal; an episode whose earliest arrival is
later than its time budget cannot be finished without contact by a robot that
walks no faster than ``speed``. Pure torch, one episode at a time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from focusnav.obstacles.trajectories import triangle_wave


@dataclass
class FeasibilityCfg:
  """The disc robot's limits and the search's resolution."""

  speed: float = 0.7
  """Top speed [m/s] (the locomotion prior's, measured at command 1: 0.71)."""
  robot_radius: float = 0.3
  """Planar radius of the robot against moving obstacles [m]."""
  upsample: int = 1
  """Each field cell is split into k x k search cells."""
  reach_cells: int = 2
  """Search cells moved per time step at ``speed`` (sets dt = reach x cell / speed).
  A step reaches the cells within reach + 1/2 cells: along the axes exactly the
  speed, along other directions up to 12 % more (2 cells), never less, so the bound
  stays a bound."""
  substeps: int = 6
  """Obstacle poses sampled per time step (their swept footprint)."""

  def __post_init__(self) -> None:
    if self.speed <= 0 or self.robot_radius < 0:
      raise ValueError("speed must be > 0 and robot_radius >= 0")
    if self.upsample < 1 or self.reach_cells < 1 or self.substeps < 1:
      raise ValueError("upsample, reach_cells and substeps must be >= 1")


@dataclass
class Track:
  """A moving obstacle (``focusnav.obstacles``): its centre goes back and forth on
  a segment, ``start + (end - start) x triangle_wave(phase0 + speed t / length)``."""

  start: tuple[float, float]
  """[m], the frame of the grid's origin (the tile's centre)."""
  end: tuple[float, float]
  speed: float
  """[m/s]."""
  phase0: float
  footprint: list[list[float]]
  """[V, 2] the footprint's outline points around the centre [m] (a convex
  polygon once sorted by angle; a point at the centre is ignored)."""


def track_centres(track: Track, t: torch.Tensor) -> torch.Tensor:
  """[N, 2] the obstacle's centre at times ``t`` [N] [s]."""
  a = torch.tensor(track.start, dtype=torch.float32)
  b = torch.tensor(track.end, dtype=torch.float32)
  length = max(float((b - a).norm()), 1e-6)
  frac = triangle_wave(track.phase0 + track.speed * t / length)
  return a + frac[:, None] * (b - a)


def polygon_of(footprint: list[list[float]]) -> torch.Tensor:
  """[V, 2] the footprint's outline points sorted by angle (the centre dropped)."""
  p = torch.tensor(footprint, dtype=torch.float32).reshape(-1, 2)
  p = p[p.norm(dim=-1) > 1e-6]
  if p.shape[0] < 3:
    raise ValueError(f"a footprint needs 3 outline points or more, got {p.shape[0]}")
  order = torch.atan2(p[:, 1], p[:, 0]).argsort()
  return p[order]


def polygon_distance(points: torch.Tensor, polygon: torch.Tensor) -> torch.Tensor:
  """[N] distance from ``points`` [N, 2] to a convex polygon [V, 2] (vertices in
  counter-clockwise order): 0 inside."""
  a = polygon
  b = torch.roll(polygon, -1, dims=0)
  ab = b - a  # [V, 2]
  ap = points[:, None, :] - a[None]  # [N, V, 2]
  t = ((ap * ab).sum(-1) / (ab * ab).sum(-1).clamp(min=1e-12)).clamp(0.0, 1.0)
  nearest = a[None] + t[..., None] * ab[None]
  edge = (points[:, None, :] - nearest).norm(dim=-1).min(dim=-1).values
  cross = ab[None, :, 0] * ap[..., 1] - ab[None, :, 1] * ap[..., 0]  # [N, V]
  inside = (cross >= 0).all(dim=-1)
  return torch.where(inside, torch.zeros_like(edge), edge)


def disk_offsets(radius: int) -> torch.Tensor:
  """[D, 2] integer cell offsets within ``radius`` + 1/2 cells: one step's reach
  (here and in the pilot's search, ``focusnav.locomotion.search``)."""
  r = torch.arange(-radius, radius + 1)
  o = torch.stack(torch.meshgrid(r, r, indexing="ij"), dim=-1).reshape(-1, 2)
  return o[(o.float() ** 2).sum(-1) <= (radius + 0.5) ** 2]


def disk_kernel(radius: int) -> torch.Tensor:
  """[2r + 1, 2r + 1] ones on the cells of ``disk_offsets``."""
  k = torch.zeros(2 * radius + 1, 2 * radius + 1)
  o = disk_offsets(radius)
  k[o[:, 0] + radius, o[:, 1] + radius] = 1.0
  return k


def dilate(mask: torch.Tensor, kernel: torch.Tensor) -> torch.Tensor:
  """[..., H, W] bool: the cells a kernel [k, k] placed on a True cell of ``mask``
  covers (each [H, W] of a batch on its own)."""
  k = kernel.shape[0]
  x = mask.float().reshape(-1, 1, *mask.shape[-2:])
  out = F.conv2d(x, kernel.to(x.device)[None, None], padding=k // 2)
  return out.reshape(mask.shape) > 0.5


def earliest_arrival(
  cfg: FeasibilityCfg,
  free: torch.Tensor,
  cell: float,
  half: float,
  start: tuple[float, float],
  goal: tuple[float, float],
  success_radius: float,
  horizon: float,
  tracks: list[Track] = (),
) -> float:
  """The earliest time [s] the disc robot can be within ``success_radius`` of the
  goal (module docstring), or inf if not within ``horizon`` [s].

  Args:
    free: [M, M] bool, the static world's free cells (row = x, column = y), a square
      of half side ``half`` [m] around the origin, cells of ``cell`` [m].
    start, goal: [m], relative to the origin.
    tracks: the moving obstacles.
  """
  m = free.shape[0]
  k = cfg.upsample
  fine = cell / k
  free = free.bool().repeat_interleave(k, 0).repeat_interleave(k, 1)  # [Mk, Mk]
  n = m * k
  centres = (torch.arange(n, dtype=torch.float32) + 0.5) * fine - half
  gx, gy = torch.meshgrid(centres, centres, indexing="ij")
  xy = torch.stack([gx, gy], dim=-1).reshape(-1, 2)  # [Mk^2, 2]
  goal_t = torch.tensor(goal, dtype=torch.float32)
  at_goal = ((xy - goal_t).norm(dim=-1) <= success_radius).reshape(n, n)
  i0 = int(math.floor((start[0] + half) / fine))
  j0 = int(math.floor((start[1] + half) / fine))
  if not (0 <= i0 < n and 0 <= j0 < n):
    raise ValueError(f"start {start} is off the grid of half side {half} m")
  dt = cfg.reach_cells * fine / cfg.speed
  kernel = disk_kernel(cfg.reach_cells)
  polys = [polygon_of(tr.footprint) for tr in tracks]
  steps = int(math.ceil(horizon / dt))
  # swept[k]: the cells an obstacle comes within robot_radius of during [t_k, t_k+1],
  # each pose tested on a window of cells around its centre.
  swept = torch.zeros(max(steps, 1), n * n, dtype=torch.bool)
  sub = torch.arange(cfg.substeps + 1, dtype=torch.float32) / cfg.substeps
  times = (torch.arange(steps, dtype=torch.float32)[:, None] + sub) * dt  # [S, U]
  step_of = torch.arange(steps)[:, None].expand(-1, cfg.substeps + 1).reshape(-1)
  for tr, poly in zip(tracks, polys, strict=True):
    if steps == 0:
      continue
    w = int(math.ceil((float(poly.norm(dim=-1).max()) + cfg.robot_radius) / fine)) + 1
    r = torch.arange(-w, w + 1)
    off = torch.stack(torch.meshgrid(r, r, indexing="ij"), dim=-1).reshape(-1, 2)
    c = track_centres(tr, times.reshape(-1))  # [T, 2]
    base = ((c + half) / fine).floor().long()  # [T, 2] the centre's cell
    ij = base[:, None] + off[None]  # [T, W, 2]
    ok = ((ij >= 0) & (ij < n)).all(dim=-1)
    cell_xy = (ij.float() + 0.5) * fine - half
    d = polygon_distance((cell_xy - c[:, None]).reshape(-1, 2), poly)
    hit = (d.reshape(ok.shape) < cfg.robot_radius) & ok
    t_i, w_i = hit.nonzero(as_tuple=True)
    flat = ij[t_i, w_i, 0] * n + ij[t_i, w_i, 1]
    swept[step_of[t_i], flat] = True
  swept = swept.reshape(-1, n, n)

  reach_set = torch.zeros(n, n, dtype=torch.bool)
  reach_set[i0, j0] = True  # the start counts even in a blocked cell (pushed there)
  for s in range(steps + 1):
    if (reach_set & at_goal).any():
      return s * dt
    if s == steps:
      break
    nxt = dilate(reach_set, kernel) & free & ~swept[s]
    if not nxt.any():
      return math.inf
    reach_set = nxt
  return math.inf
