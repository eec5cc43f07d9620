"""The pilot's space-time search: the earliest contact-free way to the goal, batched.

The space-time layer (``focusnav.locomotion.spacetime``) picks among a few side paths
and timings. This search instead finds, for every env, the earliest time a disc
robot can reach the goal among the moving obstacles' known future tracks, and the way
it does it (``focusnav.planning.feasibility`` is the same search for one episode,
as a bound). Over the tile's grid:

    R_0     = {the robot's cell}
    R_{k+1} = dilate(R_k, disk of ``reach_cells``) ∩ free ∩ ~swept_k

with swept_k the cells within ``robot_radius`` + an obstacle's radius of its centre
at any of ``substeps`` times of [t_k, t_{k+1}]. The target is the first R_k that
meets the goal's disc (its cell of lowest field value), else the cell of lowest
field value in R_K (the most progress the horizon allows). The way back is traced
from the target: from each cell to a cell of R_{k-1} within one step of it, the one
nearest to where constant velocity would have been. The result is a reference, the
positions at t_k = k dt, which the pilot's command fan tracks (``plan_command``'s
``reference``). Waiting, backing off and side-stepping are all in R_k; heading and
turning are not: the plan's speed is below the prior's top to leave time for them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from focusnav.planning.feasibility import dilate, disk_kernel, disk_offsets


@dataclass
class SearchCfg:
  """The space-time search's settings."""

  speed: float = 0.65
  """Planned speed [m/s]: reach_cells x cell / dt (the prior walks at up to 0.71,
  and the budget asks up to 0.6 on average)."""
  reach_cells: int = 2
  """Cells moved per plan step at ``speed`` (a disk of reach + 1/2 cells)."""
  horizon: float = 8.0
  """Longest plan [s] (the time budget left, if shorter)."""
  robot_radius: float = 0.35
  """The robot's radius against moving obstacles [m] (its arms swing that far),
  from ``(robot_radius - near_radius) / radius_growth`` seconds ahead on."""
  near_radius: float = 0.25
  """The radius at the plan's start [m]: a robot already that close to an
  obstacle can still plan its way out."""
  radius_growth: float = 0.1
  """Growth of the radius per second ahead [m/s]."""
  substeps: int = 6
  """Obstacle poses sampled per plan step."""
  replan_every: float = 0.4
  """Seconds between plans (sooner for an env that strays ``replan_gap`` from its
  reference or starts an episode)."""
  replan_gap: float = 0.3
  """Distance from the reference that triggers a new plan [m]."""
  extra_clearance: float = 0.2
  """The plan keeps this much farther from static obstacles than the blocked cells
  do (the pilot's ``extra_clearance``: the prior's steps wander and its arms swing),
  except within ``escape`` of the robot and of the goal (``free_cells``) [m]."""
  escape: float = 0.5
  """Within this of the robot (pushed close to a pillar) and of the goal (beside
  one), the plan may use every unblocked cell [m]."""
  lead_steps: int = 0
  """The plan starts where the robot's velocity now takes it in this many plan
  steps, against the obstacles' tracks from then on (``lead_in``): a walking robot
  can neither stop nor turn at once (the prior's forward response rises to 63 % in
  0.36-0.5 s). 0: from where it stands (pilot version 2's search)."""

  def __post_init__(self) -> None:
    if self.speed <= 0 or self.reach_cells < 1 or self.substeps < 1:
      raise ValueError("speed must be > 0, reach_cells and substeps >= 1")
    if self.horizon <= 0 or self.replan_every <= 0:
      raise ValueError("horizon and replan_every must be > 0")
    if self.lead_steps < 0:
      raise ValueError(f"lead_steps must be >= 0, got {self.lead_steps}")


def step_dt(cfg: SearchCfg, cell: float) -> float:
  """Seconds per plan step [s]."""
  return cfg.reach_cells * cell / cfg.speed


def radius_at(cfg: SearchCfg, t: torch.Tensor) -> torch.Tensor:
  """The robot's radius against obstacles ``t`` seconds into the plan [m]."""
  return (cfg.near_radius + cfg.radius_growth * t).clamp(max=cfg.robot_radius)


def clear_cells(cfg: SearchCfg, blocked: torch.Tensor, cell: float) -> torch.Tensor:
  """[B, M, M] bool: the cells farther than ``extra_clearance`` from every blocked
  one of ``blocked`` [B, M, M] (``free_cells``' part that depends on the world
  alone)."""
  from focusnav.planning.waypoints import dilate as grow

  return ~grow(blocked, cfg.extra_clearance / cell)


def free_cells(
  cfg: SearchCfg,
  blocked: torch.Tensor,
  start: torch.Tensor,
  goal: torch.Tensor,
  cell: float,
  half: float,
  wide: torch.Tensor | None = None,
) -> torch.Tensor:
  """[B, M, M] bool: the cells the search may enter: unblocked ones (``blocked``
  [B, M, M], row = x, column = y) farther than ``extra_clearance`` from every blocked
  one (``wide``: those, from ``clear_cells``, where already computed), and any
  unblocked one within ``escape`` of ``start`` or ``goal`` [B, 2] (tile frame [m])."""
  m = blocked.shape[-1]
  if wide is None:
    wide = clear_cells(cfg, blocked, cell)
  near = disc_cells(m, cell, half, start, cfg.escape)
  near |= disc_cells(m, cell, half, goal, cfg.escape)
  return ~blocked & (wide | near)


def disc_cells(
  m: int, cell: float, half: float, centre: torch.Tensor, radius: float
) -> torch.Tensor:
  """[B, M, M] bool: the cells of an M x M grid of ``cell`` centred on the origin
  (row = x, column = y; half side ``half``) whose centres lie within ``radius`` of
  ``centre`` [B, 2] [m]."""
  c = (torch.arange(m, device=centre.device, dtype=centre.dtype) + 0.5) * cell - half
  gx, gy = torch.meshgrid(c, c, indexing="ij")  # [M, M]
  d2 = (gx - centre[:, 0, None, None]) ** 2 + (gy - centre[:, 1, None, None]) ** 2
  return d2 <= radius**2


def swept_cells(
  cfg: SearchCfg,
  centres: torch.Tensor,
  radius: torch.Tensor,
  m: int,
  cell: float,
  half: float,
  dt: float | None = None,
) -> torch.Tensor:
  """[K, B, M, M] bool: cells within the robot's radius at the step's end
  (``radius_at``; ``robot_radius`` throughout without ``dt``, the plan step [s]) +
  an obstacle's radius of its centre at any sample of step k. ``centres``
  [B, O, K, U, 2] (tile frame [m]), ``radius`` [B, O] [m]; far-away centres (parked
  obstacles) mark nothing."""
  b, o, k, u, _ = centres.shape
  out = torch.zeros(k, b, m * m, dtype=torch.bool, device=centres.device)
  if o == 0:
    return out.reshape(k, b, m, m)
  reach = float(radius.max()) + cfg.robot_radius
  w = int(math.ceil(reach / cell)) + 1
  r = torch.arange(-w, w + 1, device=centres.device)
  off = torch.stack(torch.meshgrid(r, r, indexing="ij"), dim=-1).reshape(-1, 2)
  base = ((centres + half) / cell).floor().long()  # [B, O, K, U, 2]
  ij = base[..., None, :] + off  # [B, O, K, U, W, 2]
  xy = (ij.float() + 0.5) * cell - half
  d = (xy - centres[..., None, :]).norm(dim=-1)  # [B, O, K, U, W]
  if dt is None:
    own = torch.full((k,), cfg.robot_radius, device=centres.device)
  else:
    own = radius_at(cfg, (torch.arange(k, device=centres.device) + 1) * dt)
  hit = d < (radius[:, :, None, None, None] + own[None, None, :, None, None])
  hit &= ((ij >= 0) & (ij < m)).all(dim=-1)
  bi, _, ki, _, _ = hit.nonzero(as_tuple=True)
  sel = ij[hit]  # [N, 2]
  out[ki, bi, sel[:, 0] * m + sel[:, 1]] = True
  return out.reshape(k, b, m, m)


def search(
  cfg: SearchCfg,
  free: torch.Tensor,
  field: torch.Tensor,
  cell: float,
  half: float,
  start: torch.Tensor,
  goal: torch.Tensor,
  arrive_radius: float,
  steps: int,
  swept: torch.Tensor,
) -> dict[str, torch.Tensor]:
  """The search of every env (module docstring).

  Args:
    free: [B, M, M] bool cells that may be entered (row = x, column = y).
    field: [B, M, M] geodesic distance to the goal (inf: blocked) [m].
    cell, half: The grid's cell and half side [m]; the grid centres on the origin.
    start, goal: [B, 2] tile frame [m].
    arrive_radius: The goal is reached within this [m].
    steps: K, plan steps (at ``step_dt``).
    swept: [K, B, M, M] from ``swept_cells``.

  Returns:
    ``path`` [B, K + 1, 2] the reference at t_k (held at the target after it),
    ``arrival`` [B] the step it reaches the goal (K + 1: not within the horizon),
    ``found`` [B] bool: some cell was reachable at every step up to the target.
  """
  b, m, _ = free.shape
  dev = free.device
  rows = torch.arange(b, device=dev)
  at_goal = disc_cells(m, cell, half, goal, arrive_radius)
  i0 = ((start + half) / cell).floor().long().clamp(0, m - 1)
  reach = torch.zeros(b, m, m, dtype=torch.bool, device=dev)
  reach[rows, i0[:, 0], i0[:, 1]] = True
  offs = disk_offsets(cfg.reach_cells).to(dev)
  kernel = disk_kernel(cfg.reach_cells)
  sets = [reach]
  arrival = torch.full((b,), steps + 1, dtype=torch.long, device=dev)
  arrival[(reach & at_goal).flatten(1).any(-1)] = 0
  for k in range(steps):
    nxt = dilate(reach, kernel) & free & ~swept[k]
    # An env with nowhere to go keeps its last set (the plan stands where it is).
    empty = ~nxt.flatten(1).any(-1)
    nxt = torch.where(empty[:, None, None], reach, nxt)
    new = (arrival > steps) & (nxt & at_goal).flatten(1).any(-1)
    arrival[new] = k + 1
    reach = nxt
    sets.append(reach)
  found = torch.ones(b, dtype=torch.bool, device=dev)
  target_k = arrival.clamp(max=steps)
  value = torch.where(torch.isfinite(field), field, torch.full_like(field, 1e6))
  stacked = torch.stack(sets)  # [K + 1, B, M, M]
  final = stacked[target_k, rows]
  final = torch.where((arrival <= steps)[:, None, None], final & at_goal, final)
  score = torch.where(final, value, torch.full_like(value, math.inf)).flatten(1)
  best = score.argmin(-1)
  cur = torch.stack([best // m, best % m], dim=-1)  # [B, 2]
  path = torch.zeros(b, steps + 1, 2, dtype=torch.long, device=dev)
  path[rows, target_k] = cur
  for k in range(steps, target_k.min().item(), -1):  # held after the target
    later = target_k < k
    path[later, k] = path[later, target_k[later]]
  prev_step = torch.zeros(b, 2, dtype=torch.long, device=dev)
  for k in range(int(target_k.max().item()), 0, -1):
    active = target_k >= k
    cand = cur[:, None, :] + offs[None]  # [B, D, 2]
    inside = ((cand >= 0) & (cand < m)).all(-1)
    cc = cand.clamp(0, m - 1)
    ok = stacked[k - 1][rows[:, None], cc[..., 0], cc[..., 1]] & inside
    want = cur - prev_step  # constant velocity backwards
    cost = (cand - want[:, None]).float().norm(dim=-1)
    cost = torch.where(ok, cost, torch.full_like(cost, math.inf))
    pick = cost.argmin(-1)
    nxt = cand[rows, pick]
    found &= ~active | ok.any(-1)
    nxt = torch.where((active & ok.any(-1))[:, None], nxt, cur)
    prev_step = torch.where(active[:, None], cur - nxt, prev_step)
    cur = torch.where(active[:, None], nxt, cur)
    path[active, k - 1] = cur[active]
  xy = (path.float() + 0.5) * cell - half
  xy[:, 0] = start  # the plan starts where the robot is
  return {"path": xy, "arrival": arrival, "found": found}


def lead_in(
  pos: torch.Tensor, velocity: torch.Tensor, dt: float, steps: int
) -> torch.Tensor:
  """[B, steps + 1, 2] where the robot at ``pos`` [B, 2] gets at ``velocity`` [B, 2]
  (both in the plan's frame [m], [m/s]) at 0, dt, ..., steps dt: the plan's lead-in
  (``SearchCfg.lead_steps``), whose last point is where the search starts."""
  k = torch.arange(steps + 1, device=pos.device, dtype=pos.dtype) * dt
  return pos[:, None] + k[None, :, None] * velocity[:, None]


def reference_at(
  path: torch.Tensor, plan_dt: float, elapsed: torch.Tensor, times: torch.Tensor
) -> torch.Tensor:
  """[B, T, 2] the plan ``path`` [B, K + 1, 2] (points every ``plan_dt`` s) at
  ``elapsed`` [B] + ``times`` [T] seconds after it was made, held at its end."""
  k = path.shape[1]
  s = ((elapsed[:, None] + times[None]) / plan_dt).clamp(0.0, k - 1)  # [B, T]
  lo = s.floor().long().clamp(max=k - 1)
  hi = (lo + 1).clamp(max=k - 1)
  w = (s - lo.float())[..., None]
  p_lo = path.gather(1, lo[..., None].expand(-1, -1, 2))
  p_hi = path.gather(1, hi[..., None].expand(-1, -1, 2))
  return p_lo + w * (p_hi - p_lo)
