"""The pilot's space-time layer: where along the path to be when (pure torch, batched).

Against moving obstacles a fan of constant commands is a poor plan: a constant arc held
for seconds leaves the path, and a command that would pass behind a crossing person
looks as bad as one that walks into it. This layer decouples the path from the timing
(path-velocity decomposition, Kant and Zucker 1986):

1. the **path**: descend the planning field from the robot in steps of
   ``path_step`` (the geodesic path to the goal, round the static world);
2. **side paths**: the same path shifted sideways by each of ``offsets``, the shift
   ramped in and out over ``ramp`` (side-stepping a head-on obstacle, going round
   one that waits);
3. **timings** along each path: constant speeds (slowing to let an obstacle pass)
   and "wait, then go" (stop for a while, then walk at the top speed), each reached
   from the robot's speed at a bounded acceleration;
4. each (path, timing) is scored against the moving obstacles' exact future tracks
   over ``horizon`` seconds, the static world (a point in a blocked cell refuses it)
   and the progress left at its end.

The best one is a **reference**: the positions the robot should be at over the next
seconds. The pilot's command fan then tracks it (``plan_command``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch


@dataclass
class SpaceTimeCfg:
  """The space-time layer's settings (chosen on flat-dynamic probes, docs/pilot.md)."""

  horizon: float = 4.0
  """How far ahead the timings are scored [s] (a crossing obstacle passes, or the
  robot gets behind it)."""
  dt: float = 0.2
  """Time step of the timings [s] (the command fan's roll-out step)."""
  path_step: float = 0.2
  """Arc length of one descent step of the path [m]."""
  path_length: float = 3.4
  """How much of the path is traced [m] (the top speed times the horizon, and some)."""
  offsets: tuple[float, ...] = (-0.8, -0.4, 0.0, 0.4, 0.8)
  """Sideways shifts of the path, left positive [m]."""
  ramp: float = 0.8
  """Arc length over which a shift is ramped in (from the robot) and out (towards the
  path's end) [m]."""
  speeds: tuple[float, ...] = (0.0, 0.2, 0.35, 0.5, 0.65)
  """Constant walking speeds along the path [m/s] (what the robot does, not the
  command: the prior walks about 0.7 x its command)."""
  waits: tuple[float, ...] = (0.6, 1.2, 1.8, 2.4)
  """Waits before walking at the top speed [s]."""
  top_speed: float = 0.65
  """The walking speed after a wait [m/s]."""
  accel: float = 0.8
  """Speed change per second along the path [m/s^2]."""
  robot_radius: float = 0.35
  """The robot's footprint against moving obstacles [m] (its arms swing that far)."""
  margin: float = 0.1
  """Clearance beyond contact below which an obstacle costs, at the start [m]."""
  margin_growth: float = 0.05
  """Growth of that clearance per second ahead [m/s]: the obstacles' tracks are
  exact, the robot's own tracking of the reference is not."""
  contact_weight: float = 40.0
  """Cost of a predicted contact at once; one predicted later costs
  exp(-t / ``decay``) of it (there is time to plan again)."""
  margin_weight: float = 10.0
  """Cost per m^2 of intrusion into the clearance, per roll-out step (decaying as
  a contact's cost)."""
  decay: float = 1.0
  """Time constant of the decay of the obstacle costs with the time ahead [s]."""
  switch_weight: float = 0.5
  """Cost per metre of change of the sideways shift from the last step's choice
  (the choice holds unless another is clearly better)."""
  offset_weight: float = 0.5
  """Cost per metre of sideways shift."""
  wait_weight: float = 0.05
  """Cost per second of waiting (among equals, go now)."""


def descend_path(
  field_fn, start: torch.Tensor, goal: torch.Tensor, step: float, n: int
) -> torch.Tensor:
  """[B, n + 1, 2] the path down a distance field from ``start`` [B, 2] to ``goal``
  [B, 2]: each step moves ``step`` metres to the lowest value on a ring of 32 points
  around the last point; it stops at the goal (reached when nearer than ``step``) and
  where no ring point is lower (a local minimum). ``field_fn(points [B, R, 2]) ->
  [B, R]`` gives the field (inf where blocked)."""
  angles = torch.linspace(-math.pi, math.pi, 33, device=start.device)[:-1]
  ring = torch.stack([angles.cos(), angles.sin()], dim=-1).to(start.dtype) * step
  b = start.shape[0]
  rows = torch.arange(b, device=start.device)
  p = start
  value = field_fn(p[:, None])[:, 0]
  out = [p]
  for _ in range(n):
    pts = p[:, None, :] + ring  # [B, R, 2]
    v = field_fn(pts)
    best = v.argmin(dim=-1)
    v_best = v[rows, best]
    nxt = pts[rows, best]
    lower = torch.isfinite(v_best) & ((v_best < value - 1e-4) | ~torch.isfinite(value))
    near = (goal - p).norm(dim=-1) <= step
    nxt = torch.where(near[:, None], goal, torch.where(lower[:, None], nxt, p))
    value = torch.where(
      near, torch.zeros_like(value), torch.where(lower, v_best, value)
    )
    p = nxt
    out.append(p)
  return torch.stack(out, dim=1)


def arc_lengths(path: torch.Tensor) -> torch.Tensor:
  """[..., N] cumulative arc length of polylines [..., N, 2], 0 at the first point."""
  seg = (path[..., 1:, :] - path[..., :-1, :]).norm(dim=-1)
  return torch.cat([torch.zeros_like(seg[..., :1]), seg.cumsum(-1)], dim=-1)


def offset_paths(
  path: torch.Tensor, offsets: torch.Tensor, ramp: float, heading: torch.Tensor
) -> torch.Tensor:
  """[B, P, N, 2] the path [B, N, 2] shifted to its left by each of ``offsets`` [P]
  [m], the shift scaled by min(1, s / ramp, (L - s) / ramp) at arc length s of a path
  of length L (so that it starts at the robot and ends on the path). Where the path
  stands still (at its end) the normal is the last one that moved, or the robot's
  ``heading`` [B] [rad] if it never moved."""
  n = path.shape[1]
  ahead = path[:, torch.clamp(torch.arange(n, device=path.device) + 1, max=n - 1)]
  behind = path[:, torch.clamp(torch.arange(n, device=path.device) - 1, min=0)]
  tangent = ahead - behind  # [B, N, 2]
  norm = tangent.norm(dim=-1, keepdim=True)
  fallback = torch.stack([heading.cos(), heading.sin()], dim=-1)  # [B, 2]
  unit = fallback[:, None].expand_as(tangent).clone()
  for i in range(n):  # forward fill: a standing point keeps the last direction
    moved = norm[:, i] > 1e-6
    prev = unit[:, i - 1] if i > 0 else fallback
    unit[:, i] = torch.where(moved, tangent[:, i] / norm[:, i].clamp(min=1e-9), prev)
  left = torch.stack([-unit[..., 1], unit[..., 0]], dim=-1)  # [B, N, 2]
  s = arc_lengths(path)  # [B, N]
  length = s[:, -1:]
  scale = torch.minimum(s / ramp, (length - s) / ramp).clamp(0.0, 1.0)  # [B, N]
  shift = offsets[None, :, None, None] * (scale[:, None, :, None] * left[:, None])
  return path[:, None] + shift


def timings(cfg: SpaceTimeCfg, v0: torch.Tensor) -> torch.Tensor:
  """[B, S, T] arc length walked along a path at the T times dt, 2 dt, ... of the
  horizon, for each timing: the constant ``speeds`` and the ``waits`` (stand, then
  ``top_speed``), reached from the robot's speed ``v0`` [B] [m/s] at ``accel``."""
  steps = int(round(cfg.horizon / cfg.dt))
  b = v0.shape[0]
  dev, dt = v0.device, cfg.dt
  t = torch.arange(1, steps + 1, device=dev, dtype=v0.dtype) * dt  # [T]
  const = torch.tensor(cfg.speeds, device=dev, dtype=v0.dtype)[:, None].expand(
    -1, steps
  )
  wait = torch.tensor(cfg.waits, device=dev, dtype=v0.dtype)[:, None]
  waited = torch.where(t[None] <= wait + 1e-6, 0.0, cfg.top_speed)  # [W, T]
  target = torch.cat([const, waited], dim=0)  # [S, T] the speed aimed at
  v = v0[:, None].expand(b, target.shape[0]).clone()
  out = []
  s = torch.zeros_like(v)
  step_dv = cfg.accel * dt
  for i in range(steps):
    v_new = v + (target[None, :, i] - v).clamp(-step_dv, step_dv)
    s = s + 0.5 * (v + v_new) * dt
    v = v_new
    out.append(s)
  return torch.stack(out, dim=-1)


def waits_of(cfg: SpaceTimeCfg, device=None) -> torch.Tensor:
  """[S] the wait of each timing of ``timings`` [s] (0 for the constant speeds)."""
  return torch.tensor(
    [0.0] * len(cfg.speeds) + list(cfg.waits), device=device, dtype=torch.float32
  )


def points_at(paths: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
  """[B, P, S, T, 2] the points of polylines ``paths`` [B, P, N, 2] at arc lengths
  ``s`` [B, S, T] (clamped to each path's length)."""
  b, p, n, _ = paths.shape
  _, k, t = s.shape
  c = arc_lengths(paths)  # [B, P, N]
  q = s[:, None].expand(b, p, k, t).reshape(b, p, k * t)
  q = torch.minimum(q, c[..., -1:])
  hi = torch.searchsorted(c.contiguous(), q.contiguous()).clamp(1, n - 1)
  lo = hi - 1
  c_lo = c.gather(-1, lo)
  c_hi = c.gather(-1, hi)
  w = ((q - c_lo) / (c_hi - c_lo).clamp(min=1e-9)).clamp(0.0, 1.0)
  idx_lo = lo[..., None].expand(b, p, k * t, 2)
  idx_hi = hi[..., None].expand(b, p, k * t, 2)
  p_lo = paths.gather(2, idx_lo)
  p_hi = paths.gather(2, idx_hi)
  pts = p_lo + w[..., None] * (p_hi - p_lo)
  return pts.reshape(b, p, k, t, 2)


def contact_gap(
  pts: torch.Tensor,
  obstacles: torch.Tensor,
  obstacle_radius: torch.Tensor,
  robot_radius: float,
) -> torch.Tensor:
  """[B, C, O, n] the distance beyond contact [m] between point tracks ``pts``
  [B, C, T, 2] and moving obstacles' centres ``obstacles`` [B, O, T', 2] of radii
  [B, O], for a robot of ``robot_radius``, over the first n = min(T, T') steps
  (below 0: in contact)."""
  n = min(pts.shape[2], obstacles.shape[2])
  gap = (pts[:, :, None, :n] - obstacles[:, None, :, :n]).norm(dim=-1)
  return gap - obstacle_radius[:, None, :, None] - robot_radius


def obstacle_cost(
  cfg: SpaceTimeCfg,
  pts: torch.Tensor,
  obstacles: torch.Tensor,
  obstacle_radius: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
  """Cost [B, C] of point tracks ``pts`` [B, C, T, 2] against moving obstacles'
  centres ``obstacles`` [B, O, T', 2] (T' >= T is allowed; the first T are used)
  with radii [B, O]: an obstacle's first contact (gap below 0) at time t costs
  ``contact_weight`` x exp(-t / ``decay``), the clearance's intrusion costs
  ``margin_weight`` x its square x the same decay per step. Also returns [B, C] bool: some contact is predicted."""
  if obstacles.shape[1] == 0:
    zero = torch.zeros(pts.shape[:2], device=pts.device, dtype=pts.dtype)
    return zero, zero.bool()
  gap = contact_gap(pts, obstacles, obstacle_radius, cfg.robot_radius)
  n = gap.shape[-1]
  time = torch.arange(1, n + 1, device=pts.device, dtype=pts.dtype) * cfg.dt
  margin = cfg.margin + cfg.margin_growth * time
  intrude = (margin - gap).clamp(min=0.0)
  weight = torch.exp(-time / cfg.decay)
  contact = gap < 0
  cost = cfg.margin_weight * (intrude.square() * weight).sum(dim=(-1, -2))
  cost = cost + cfg.contact_weight * (contact.float() * weight).amax(dim=-1).sum(-1)
  return cost, contact.any(dim=-1).any(dim=-1)


def plan_reference(
  cfg: SpaceTimeCfg,
  field_fn,
  blocked_fn,
  pos: torch.Tensor,
  yaw: torch.Tensor,
  goal: torch.Tensor,
  v0: torch.Tensor,
  obstacles: torch.Tensor,
  obstacle_radius: torch.Tensor,
  here_blocked: torch.Tensor,
  prev_offset: torch.Tensor | None = None,
) -> dict[str, torch.Tensor]:
  """The best (path, timing) for every env.

  Args:
    cfg: Settings.
    field_fn: ``points [B, R, 2] -> [B, R]`` the planning field (inf: blocked).
    blocked_fn: ``points [B, R, 2] -> [B, R]`` bool: never to be stepped on.
    pos: [B, 2] robot position; yaw: [B] heading [rad]; goal: [B, 2]; all in the
      frame of the field's points.
    v0: [B] the robot's speed along its heading now [m/s].
    obstacles: [B, O, T, 2] the moving obstacles' centres at dt, 2 dt, ... (T at least
      horizon / dt), same frame; obstacle_radius: [B, O].
    here_blocked: [B] bool: the robot stands in a blocked cell (leaving it is fine).
    prev_offset: [B] the last step's chosen shift [m] (None: no preference).

  Returns:
    ``reference`` [B, T, 2] the chosen positions at dt, 2 dt, ... [m];
    ``cost`` [B] its cost (inf: every candidate enters blocked ground);
    ``contact`` [B] bool: even the chosen one predicts a contact;
    ``nominal_clear`` [B] bool: the path at the top constant speed without a
    shift predicts no obstacle within its clearance (nothing to plan round);
    ``offset`` [B] and ``wait`` [B] of the choice (diagnostics).
  """
  b = pos.shape[0]
  dev = pos.device
  n_steps = int(math.ceil(cfg.path_length / cfg.path_step))
  path = descend_path(field_fn, pos, goal, cfg.path_step, n_steps)  # [B, N, 2]
  offsets = torch.tensor(cfg.offsets, device=dev, dtype=pos.dtype)
  paths = offset_paths(path, offsets, cfg.ramp, yaw)  # [B, P, N, 2]
  s = timings(cfg, v0)  # [B, S, T]
  pts = points_at(paths, s)  # [B, P, S, T, 2]
  p_n, s_n, t_n = pts.shape[1], pts.shape[2], pts.shape[3]
  flat = pts.reshape(b, p_n * s_n, t_n, 2)

  # Static world: a path point on blocked ground refuses the whole side path.
  path_bad = blocked_fn(paths.reshape(b, -1, 2)).reshape(b, p_n, -1)
  path_bad = (path_bad & ~here_blocked[:, None, None]).any(dim=-1)  # [B, P]
  # Progress: the field at the end of the horizon.
  end_value = field_fn(flat[:, :, -1]).reshape(b, p_n, s_n)
  end_value = torch.where(torch.isfinite(end_value), end_value, 1e3)
  cost = end_value.clone()
  obs_cost, contact = obstacle_cost(cfg, flat, obstacles, obstacle_radius)
  cost = cost + obs_cost.reshape(b, p_n, s_n)
  contact = contact.reshape(b, p_n, s_n)
  cost = cost + cfg.offset_weight * offsets.abs()[None, :, None]
  if prev_offset is not None:
    change = (offsets[None, :] - prev_offset[:, None]).abs()  # [B, P]
    cost = cost + cfg.switch_weight * change[:, :, None]
  waits = waits_of(cfg, dev).to(pos.dtype)
  cost = cost + cfg.wait_weight * waits[None, None, :]
  cost = torch.where(path_bad[:, :, None], torch.full_like(cost, math.inf), cost)

  flat_cost = cost.reshape(b, -1)
  best = flat_cost.argmin(dim=-1)
  rows = torch.arange(b, device=dev)
  ref = flat[rows, best]  # [B, T, 2]
  p_i, s_i = best // s_n, best % s_n
  centre = p_n // 2 if 0.0 in cfg.offsets else None
  top = len(cfg.speeds) - 1
  if centre is None:
    nominal_clear = torch.zeros(b, dtype=torch.bool, device=dev)
  else:
    nominal_clear = obs_cost.reshape(b, p_n, s_n)[:, centre, top] <= 0.0
  return {
    "reference": ref,
    "cost": flat_cost[rows, best],
    "contact": contact.reshape(b, -1)[rows, best],
    "nominal_clear": nominal_clear,
    "offset": offsets[p_i],
    "wait": waits[s_i],
    "path": path,
  }
