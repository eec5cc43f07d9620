"""The pilot's local planner: a privileged navigator that turns the goal into a
velocity command for the locomotion prior (pure torch, batched over envs).

This is the hierarchical velocity-command paradigm: a planner picks (v_x, v_y, w_z),
a blind locomotion policy tracks it. It sees what no student sees:

- the static world as the geodesic distance to the goal over the env's tile
  (``GoalCommand.geodesic_field``: terrain, pillars, gaps and void, blocked cells
  dilated by the robot's clearance, 0.1 m cells), planned once per episode;
- the moving obstacles' exact future positions (their segments, speeds and phases);
- the goal command c_t and the robot's pose.

Each control step it scores a fan of constant commands (a dynamic-window search:
forward, backing off, side steps, turns) by rolling a unicycle model forward over
``horizon`` seconds against the static world and ``obstacle_horizon`` seconds against
the moving obstacles:

- progress: the best geodesic distance left along the roll-out, a little worse the
  later it comes (the field, so pillars and dead ends are gone round, not into);
- heading: the heading error to the path left at the roll-out's end; side steps;
- static safety: a roll-out that enters a blocked cell is discarded;
- dynamic safety: the clearance to every moving obstacle at its predicted position
  at each roll-out time; closer than ``obstacle_margin`` costs, an early contact
  costs more;
- smoothness: a small cost on the change from the last command.

Where moving obstacles stand in the path's way, a space-time layer
(``focusnav.locomotion.spacetime``) first picks where along which side path to be
when; the fan then tracks that reference instead of scoring the obstacles itself.

Near the goal, and while it turns onto a path behind it, the pilot walks straight
where it wants to go, backward and sideways as the prior can (``holonomic_command``),
where that walk is clear of the static world and the moving obstacles.

Commands that turn hard at speed are refused (the prior topples), and forward speed
is capped: low while the path is behind (it turns on a tight arc, walking slowly),
``approach_speed`` near
the goal, ``uphill_speed`` where the ground ahead climbs (when set), else the top speed (a time-budget rule clipped to [``min_speed``, 1], with
``min_speed`` 1 by default: the prior walks slower than most budgets ask). The
chosen command is then rate-limited (the prior is tracked better without jumps) and
clipped to the prior's command range; inside ``stop_radius`` it stands (a zero
command).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from dataclasses import field as dc_field

import torch

from focusnav.locomotion.search import SearchCfg
from focusnav.locomotion.spacetime import SpaceTimeCfg, contact_gap, plan_reference


@dataclass
class PilotCfg:
  """The local planner's settings (where the issue of the pilot is silent: chosen
  on flat-static / flat-dynamic episodes)."""

  horizon: float = 1.6
  """Roll-out length scored against the static world [s]."""
  obstacle_horizon: float = 3.2
  """Roll-out length scored against the moving obstacles [s] (at least
  ``horizon``): long enough to let a crossing obstacle pass, or to go behind it."""
  rollout_dt: float = 0.2
  """Roll-out step [s]."""
  speeds: tuple[float, ...] = (0.0, 0.15, 0.3, 0.45, 0.6, 0.75, 0.9, 1.0)
  """Forward speeds tried [m/s] (0: stop and let an obstacle pass)."""
  yaw_rates: tuple[float, ...] = (-1.0, -0.6, -0.3, -0.1, 0.0, 0.1, 0.3, 0.6, 1.0)
  """Yaw rates tried [rad/s]."""
  lateral: tuple[float, ...] = (-0.25, 0.0, 0.25)
  """Lateral speeds tried [m/s] (side steps out of an obstacle's way)."""
  min_speed: float = 1.0
  """Lowest top speed the time budget sets [m/s]."""
  max_speed: float = 1.0
  """Highest forward speed [m/s] (the prior's range ends at 1)."""
  budget_margin: float = 1.25
  """Top speed = margin x geodesic distance left / time left (clipped)."""
  extra_clearance: float = 0.2
  """Static obstacles are kept this much farther than the field's clearance where
  there is room (``planning_field``) [m]."""
  robot_radius: float = 0.35
  """The robot's footprint against moving obstacles [m]."""
  obstacle_margin: float = 0.3
  """Clearance beyond contact below which an obstacle costs [m]."""
  obstacle_weight: float = 4.0
  """Cost per metre of intrusion into the margin (squared, summed over time)."""
  contact_horizon: float = 0.8
  """Roll-out time within which a predicted contact costs 20 [s] (later ones cost
  through the margin only: there is time to react)."""
  turn_in_place: float = 1.0
  """Heading error to the path beyond which forward speed is capped at
  ``turn_speed`` [rad]."""
  turn_speed: float = 0.3
  """Forward speed cap while the path is behind [m/s]: the prior turns while it
  walks slowly (up to 1 - coupling x 0.3 = 0.85 rad/s here), so it turns on a tight
  arc instead of stopping to turn."""
  heading_weight: float = 1.5
  """Cost per radian of heading error to the path left at the roll-out's end."""
  lateral_weight: float = 1.0
  """Cost per m/s of lateral speed (side steps only where they buy clearance)."""
  smooth_weight: float = 0.15
  """Cost per unit change of the command."""
  accel: float = 1.0
  """Forward / lateral acceleration limit of the issued command [m/s^2]."""
  yaw_accel: float = 2.0
  """Yaw acceleration limit of the issued command [rad/s^2]."""
  tracking: tuple[float, float, float] = (0.7, 0.5, 0.95)
  """How much of each commanded component the prior achieves on flat ground
  (measured: 0.71 m/s at v_x = 1, 0.13 m/s at v_y = 0.25, 1.0 rad/s at w_z = 1 in
  place); the roll-outs model the robot with it."""
  response_lag: tuple[float, float, float] | None = None
  """First-order time constants of the robot's (v_x, v_y, w_z) response to the
  issued command [s]: where set, the fan's roll-outs start from the robot's
  measured velocity and follow the rate-limited command with these lags
  (``lagged_rollout``); None: the command at ``tracking`` from the first instant
  (pilot version 2). Measured from standing (``focusnav bench pilot``'s command
  response): 63 % of the steady speed after 0.36-0.50 s forward, 0.08 s sideways and
  in yaw."""
  turn_speed_coupling: float = 0.5
  """|w_z| <= 1 - coupling x v_x / max_speed: no hard turns at speed."""
  time_weight: float = 0.15
  """Cost per second of roll-out time at which the best point is reached [m/s]."""
  approach_radius: float = 0.8
  """Within this distance of the goal the speed is capped at ``approach_speed`` [m]."""
  approach_speed: float = 0.5
  arrive_radius: float = 0.25
  """A roll-out that comes this close to the goal arrives [m]."""
  stop_radius: float = 0.3
  """Stand (zero command) within this distance of the goal [m]."""
  lookahead: float = 0.6
  """Distance down the field at which the path's heading is read [m]."""
  spacetime: SpaceTimeCfg | None = dc_field(default_factory=SpaceTimeCfg)
  """Where along the path to be when, against the moving obstacles
  (``focusnav.locomotion.spacetime``); None: the fan alone scores them."""
  search: SearchCfg | None = None
  """The space-time search (``focusnav.locomotion.search``): the earliest way to
  the goal among the moving obstacles, whose plan the fan tracks where the path is
  not clear (``--policy pilot:search``); None: the space-time layer's reference."""
  track_weight: float = 3.0
  """Cost per metre of mean distance between a fan roll-out and the space-time
  reference, where the reference plans round an obstacle."""
  planned_margin_weight: float = 0.0
  """Share of the fan's own obstacle margin cost kept where it tracks a reference
  (0: dropped, the reference has planned round the obstacles)."""
  ref_heading_min: float = 0.3
  """The fan faces the reference's point at ``horizon`` when that point is farther
  than this [m] (else, waiting, it faces along the path)."""
  dock_radius: float = 1.0
  """Within this distance of the goal the pilot walks straight at it, forward,
  backward and sideways at once (``dock_command``), where that walk is clear; 0:
  the fan to the end [m]."""
  dock_speed: float = 0.55
  """The speed the docking walk aims for (what the robot does) [m/s]."""
  walk_lateral: float = 0.5
  """Largest lateral command of the holonomic walks (docking, the walk back to a
  path behind; the prior walks 0.24 m/s at 0.5)."""
  dock_yaw: float = 0.8
  """Largest yaw rate of the docking walk, which turns towards the goal [rad/s]."""
  backward_tracking: float = 0.8
  """How much of a backward command the prior achieves (measured: 0.75 at -0.3,
  0.82 at -0.5 m/s)."""
  turn_walk_speed: float = 0.25
  """While the path is more than ``turn_in_place`` off the heading, the robot walks
  towards it at this speed (backward and sideways, ``holonomic_command``) as it
  turns at the full rate, where that walk is clear; 0: the fan's slow arc [m/s]."""
  dock_clearance: float = 0.15
  """The docking walk is refused where it comes within this of a moving obstacle's
  contact over ``horizon`` [m]."""
  uphill_speed: float | None = None
  """Forward speed cap while the ground ahead rises steeper than ``uphill_grade``
  (``ground_grade``) [m/s]; None: no cap (pilot version 2). The prior alone holds a
  22-degree climb at a forward command of 0.45 and falls in half of them at 0.6."""
  uphill_grade: float = 0.2
  """Rise per metre of the ground ahead (``ground_grade``) beyond which
  ``uphill_speed`` caps the forward speed (0.2: 11 degrees)."""
  grade_reach: float = 1.25
  """How far ahead of the robot, along its heading, the rise is read [m]: far
  enough to slow down (from 1 to 0.45 at ``accel``) before the climb."""
  grade_window: float = 0.5
  """Length of each stretch whose rise is read [m] (``ground_grade``)."""
  slope_yaw: float = 0.4
  """On ground steeper than ``uphill_grade`` in any direction (where
  ``uphill_speed`` is set), the holonomic walks (docking, the walk back) turn at
  most this fast [rad/s] and walk at most ``uphill_speed`` along each axis."""

  def __post_init__(self) -> None:
    st = self.spacetime
    if st is not None and abs(st.dt - self.rollout_dt) > 1e-9:
      raise ValueError(
        f"spacetime.dt ({st.dt}) must equal rollout_dt ({self.rollout_dt}): both "
        "read the obstacles' tracks at the same times"
      )
    if self.response_lag is not None and (
      len(self.response_lag) != 3 or min(self.response_lag) < 0.0
    ):
      raise ValueError(
        f"response_lag must be three time constants >= 0, got {self.response_lag}"
      )
    if self.uphill_speed is not None and not 0.0 < self.uphill_speed <= 1.0:
      raise ValueError(f"uphill_speed must be in (0, 1], got {self.uphill_speed}")
    if not 0.0 < self.grade_window <= self.grade_reach:
      raise ValueError(
        f"grade_window must be in (0, grade_reach], got {self.grade_window}"
      )


def candidate_commands(cfg: PilotCfg, device=None) -> torch.Tensor:
  """[K, 3] (v_x, v_y, w_z) of the search fan."""
  v = torch.tensor(cfg.speeds, device=device)
  vy = torch.tensor(cfg.lateral, device=device)
  w = torch.tensor(cfg.yaw_rates, device=device)
  gv, gy, gw = torch.meshgrid(v, vy, w, indexing="ij")
  return torch.stack([gv, gy, gw], dim=-1).reshape(-1, 3)


def unicycle_rollout(
  pos: torch.Tensor, yaw: torch.Tensor, cmd: torch.Tensor, dt: float, steps: int
) -> torch.Tensor:
  """Positions of constant commands (exact arcs on each step's midpoint heading).

  Args:
    pos: [B, 2] start, world frame [m].
    yaw: [B] start heading [rad].
    cmd: [B, K, 3] (v_x, v_y, w_z) in the yaw frame.
    dt: step [s]; steps: how many.

  Returns:
    [B, K, steps, 2] positions after each step.
  """
  t = torch.arange(1, steps + 1, device=pos.device, dtype=pos.dtype) * dt  # [T]
  mid = yaw[:, None, None] + cmd[..., 2:3] * (t - 0.5 * dt)  # [B, K, T]
  c, s = mid.cos(), mid.sin()
  vx, vy = cmd[..., 0:1], cmd[..., 1:2]
  dx = (vx * c - vy * s) * dt
  dy = (vx * s + vy * c) * dt
  return pos[:, None, None, :] + torch.stack([dx.cumsum(-1), dy.cumsum(-1)], dim=-1)


def lagged_rollout(
  pos: torch.Tensor,
  yaw: torch.Tensor,
  velocity: torch.Tensor,
  cmd: torch.Tensor,
  prev_cmd: torch.Tensor,
  ratio: torch.Tensor,
  lag: torch.Tensor,
  rate: torch.Tensor,
  dt: float,
  steps: int,
) -> torch.Tensor:
  """Positions of candidate commands as the robot follows them: the issued command
  ramps from ``prev_cmd`` towards each candidate at the pilot's rate limits, and
  the robot's velocity follows ``ratio`` x the issued command with a first-order
  lag per axis, from its measured velocity.

  Per axis, over step k (t in [t_{k-1}, t_k], a = exp(-dt / lag)):
  target_k = ratio x issued(t_k), v_k = target_k + (v_{k-1} - target_k) a, and the
  step's mean velocity is target_k + (v_{k-1} - target_k) (lag / dt) (1 - a) (the
  exact mean of the first-order response; lag 0 gives target_k). The heading
  advances by the mean yaw rate; the step's displacement is the mean (v_x, v_y)
  turned by the step's midpoint heading (``unicycle_rollout``'s rule).

  Args:
    pos: [B, 2] start [m]; yaw: [B] start heading [rad].
    velocity: [B, 3] the robot's (v_x, v_y, w_z) now, yaw frame [m/s, rad/s].
    cmd: [B, K, 3] the candidates (v_x, v_y, w_z) as commanded.
    prev_cmd: [B, 3] the last issued command.
    ratio: [3] how much of each commanded component the robot achieves.
    lag: [3] the first-order time constants [s] (>= 0).
    rate: [3] the issued command's rate limits [per s].
    dt: step [s]; steps: how many.

  Returns:
    [B, K, steps, 2] positions after each step.
  """
  t = torch.arange(1, steps + 1, device=pos.device, dtype=pos.dtype) * dt  # [T]
  step = (cmd - prev_cmd[:, None])[:, :, None, :]  # [B, K, 1, 3]
  reach = rate * t[:, None]  # [T, 3]
  issued = prev_cmd[:, None, None] + torch.maximum(torch.minimum(step, reach), -reach)
  target = issued * ratio  # [B, K, T, 3]
  a = torch.exp(-dt / lag.clamp(min=1e-9))
  mean_w = lag / dt * (1.0 - a)  # [3] weight of the lag in the step's mean
  v = velocity[:, None].expand(-1, cmd.shape[1], -1)
  heading = yaw[:, None].expand(-1, cmd.shape[1])
  out = []
  xy = pos[:, None].expand(-1, cmd.shape[1], -1)
  for k in range(steps):
    tgt = target[:, :, k]
    mean = tgt + (v - tgt) * mean_w
    v = tgt + (v - tgt) * a
    mid = heading + 0.5 * dt * mean[..., 2]
    heading = heading + dt * mean[..., 2]
    c, s = mid.cos(), mid.sin()
    step_xy = torch.stack(
      [mean[..., 0] * c - mean[..., 1] * s, mean[..., 0] * s + mean[..., 1] * c], dim=-1
    )
    xy = xy + step_xy * dt
    out.append(xy)
  return torch.stack(out, dim=2)


def field_lookup(
  field: torch.Tensor, xy_rel: torch.Tensor, tile_half: float, cell: float
) -> torch.Tensor:
  """Geodesic field [B, M, M] at points [B, ..., 2] relative to the tile's centre:
  bilinear between the finite cell values around each point; inf where all four are
  blocked and outside the tile."""
  b, m = field.shape[0], field.shape[-1]
  shape = xy_rel.shape[:-1]
  pts = xy_rel.reshape(b, -1, 2)
  u = (pts + tile_half) / cell - 0.5  # continuous cell index of the centres
  i0 = u.floor()
  f = u - i0  # [B, P, 2]
  i0 = i0.long()
  inside = ((u >= -0.5) & (u <= m - 0.5)).all(dim=-1)
  # Each corner by one gather on the flattened field (faster than indexing by
  # rows and columns, and than gathering the four at once for large batches).
  flat = field.reshape(b, m * m)
  fx, fy = f[..., 0], f[..., 1]
  ix0, ix1 = i0[..., 0].clamp(0, m - 1), (i0[..., 0] + 1).clamp(0, m - 1)
  iy0, iy1 = i0[..., 1].clamp(0, m - 1), (i0[..., 1] + 1).clamp(0, m - 1)
  out = torch.zeros_like(fx)
  weight = torch.zeros_like(fx)
  corners = (
    (ix0, iy0, (1 - fx) * (1 - fy)),
    (ix0, iy1, (1 - fx) * fy),
    (ix1, iy0, fx * (1 - fy)),
    (ix1, iy1, fx * fy),
  )
  for ix, iy, w in corners:
    v = flat.gather(1, ix * m + iy)
    ok = torch.isfinite(v)
    w = w * ok
    out = out + torch.where(ok, v, 0.0) * w
    weight = weight + w
  value = out / weight.clamp(min=1e-9)
  value = torch.where((weight > 1e-6) & inside, value, torch.full_like(value, math.inf))
  return value.reshape(*shape)


def blocked_lookup(
  blocked: torch.Tensor, xy_rel: torch.Tensor, tile_half: float, cell: float
) -> torch.Tensor:
  """[B, ...] bool: the cell of ``blocked`` [B, M, M] containing each point [B, ..., 2]
  (relative to the tile's centre) is blocked, or the point is off the tile."""
  b, m = blocked.shape[0], blocked.shape[-1]
  shape = xy_rel.shape[:-1]
  pts = xy_rel.reshape(b, -1, 2)
  idx = ((pts + tile_half) / cell).floor().long()
  off = ((idx < 0) | (idx >= m)).any(dim=-1)
  idx = idx.clamp(0, m - 1)
  rows = torch.arange(b, device=blocked.device)[:, None]
  return (blocked[rows, idx[..., 0], idx[..., 1]] | off).reshape(*shape)


MARGIN_PENALTY = 10.0
"""Metres added to the field inside the extra margin (``planning_field``)."""


def planning_field(
  field: torch.Tensor, goal_cell: torch.Tensor, extra: float, cell: float
) -> torch.Tensor:
  """[K, M, M] the field the pilot plans on: the geodesic distance to the goal with
  the blocked cells (inf in ``field``, already dilated by the robot's clearance)
  grown by ``extra`` metres more, since the prior's steps wander off the planned arc
  and the arms swing wider than the clearance. Cells only ``field`` reaches (inside
  the extra margin, or cut off by it) keep ``field`` plus ``MARGIN_PENALTY``:
  usable, never preferred. ``goal_cell`` [K, 2] (row, col) stays free."""
  from focusnav.planning.geodesic import geodesic_distance
  from focusnav.planning.waypoints import dilate

  blocked = dilate(~torch.isfinite(field), extra / cell)
  rows = torch.arange(field.shape[0], device=field.device)
  blocked[rows, goal_cell[:, 0], goal_cell[:, 1]] = False
  wide = geodesic_distance(blocked, goal_cell, cell)
  return torch.where(torch.isfinite(wide), wide, field + MARGIN_PENALTY)


def ground_grade(
  height: torch.Tensor,
  pos_rel: torch.Tensor,
  direction: torch.Tensor,
  tile_half: float,
  cell: float,
  reach: float,
  window: float,
) -> torch.Tensor:
  """[B] the steepest rise per metre of the ground ahead of the robot: the largest
  (h(p + s u) - h(p + (s - window) u)) / window over s = window, window + 0.25, ...,
  ``reach`` (and ``reach``), u the unit vector of ``direction`` [B] (world frame
  [rad]) and h the tile's ground height ``height`` [B, M, M] (row = x, column = y;
  NaN where there is none) read bilinearly from ``pos_rel`` [B, 2] (tile frame [m]).
  A stretch with a missing height counts 0; so does the robot's own (so the grade
  is >= 0 only where some stretch climbs; -inf never comes out)."""
  h = torch.where(torch.isnan(height), torch.full_like(height, math.inf), height)
  n = int(math.floor((reach - window) / 0.25 + 1e-6))
  ends = [window + 0.25 * i for i in range(n + 1)]
  if ends[-1] < reach - 1e-6:
    ends.append(reach)
  s = torch.tensor([0.0] + ends, device=pos_rel.device, dtype=pos_rel.dtype)
  starts = torch.tensor([e - window for e in ends], device=s.device, dtype=s.dtype)
  u = torch.stack([direction.cos(), direction.sin()], dim=-1)  # [B, 2]
  pts = pos_rel[:, None] + torch.cat([s, starts])[None, :, None] * u[:, None]
  z = field_lookup(h, pts, tile_half, cell)  # [B, 2 S - 1]
  k = len(s)
  rise = (z[:, 1:k] - z[:, k:]) / window  # [B, S - 1]
  rise = torch.where(torch.isfinite(rise), rise, torch.zeros_like(rise))
  return rise.max(dim=-1).values.clamp(min=0.0)


def ground_steepness(
  height: torch.Tensor, pos_rel: torch.Tensor, tile_half: float, cell: float
) -> torch.Tensor:
  """[B] the slope of the ground under the robot, as rise per metre: the norm of
  the central differences of ``height`` [B, M, M] (NaN: none) 0.25 m either side of
  ``pos_rel`` [B, 2] along x and y; 0 where a height is missing."""
  h = torch.where(torch.isnan(height), torch.full_like(height, math.inf), height)
  d = torch.tensor(
    [[0.25, 0.0], [-0.25, 0.0], [0.0, 0.25], [0.0, -0.25]],
    device=pos_rel.device,
    dtype=pos_rel.dtype,
  )
  z = field_lookup(h, pos_rel[:, None] + d, tile_half, cell)  # [B, 4]
  grad = torch.stack([z[:, 0] - z[:, 1], z[:, 2] - z[:, 3]], dim=-1) / 0.5
  out = grad.norm(dim=-1)
  return torch.where(torch.isfinite(out), out, torch.zeros_like(out))


def path_heading(
  field: torch.Tensor,
  pos_rel: torch.Tensor,
  goal_rel: torch.Tensor,
  tile_half: float,
  cell: float,
  lookahead: float,
) -> torch.Tensor:
  """[B] world heading of the path at the robot [rad]: towards the lowest field value
  on a ring of radius ``lookahead`` around it (the goal itself when nearer)."""
  angles = torch.linspace(-math.pi, math.pi, 33, device=field.device)[:-1]
  ring = torch.stack([angles.cos(), angles.sin()], dim=-1) * lookahead  # [R, 2]
  pts = pos_rel[:, None, :] + ring  # [B, R, 2]
  value = field_lookup(field, pts, tile_half, cell)
  best = value.argmin(dim=-1)
  ahead = pts[torch.arange(len(best), device=field.device), best]
  to_goal = goal_rel - pos_rel
  near = to_goal.norm(dim=-1) < lookahead
  target = torch.where(near[:, None], goal_rel, ahead)
  d = target - pos_rel
  return torch.atan2(d[:, 1], d[:, 0])


def wrap(a: torch.Tensor) -> torch.Tensor:
  """Angle to [-pi, pi)."""
  return torch.remainder(a + math.pi, 2 * math.pi) - math.pi


def holonomic_command(
  cfg: PilotCfg,
  yaw: torch.Tensor,
  direction: torch.Tensor,
  speed: float,
  turn: torch.Tensor,
  max_yaw: float,
) -> tuple[torch.Tensor, torch.Tensor]:
  """A walk along ``direction`` [B, 2] (world frame, unit) at ``speed`` [m/s]
  (what the robot does) whatever the heading, turning by ``turn`` [B] [rad] on the
  way: forward, backward and sideways at once.

  The prior walks every direction at its own ratio of the command (``tracking``,
  ``backward_tracking``), so the command along the direction in the yaw frame is
  divided by those ratios, then scaled down as a whole (the direction kept) to the
  forward range and ``walk_lateral``. The yaw rate is ``turn`` per second, at most
  ``max_yaw`` and the turn-speed coupling's limit.

  Returns:
    ``cmd`` [B, 3] (v_x, v_y, w_z) and ``velocity`` [B, 2] the robot's modelled
    velocity, world frame [m/s].
  """
  c, s = yaw.cos(), yaw.sin()
  ux = c * direction[:, 0] + s * direction[:, 1]
  uy = -s * direction[:, 0] + c * direction[:, 1]
  fwd_ratio = torch.where(
    ux >= 0,
    torch.full_like(ux, cfg.tracking[0]),
    torch.full_like(ux, cfg.backward_tracking),
  )
  cx = speed * ux / fwd_ratio
  cy = speed * uy / cfg.tracking[1]
  scale = torch.minimum(
    cfg.max_speed / cx.abs().clamp(min=1e-9),
    cfg.walk_lateral / cy.abs().clamp(min=1e-9),
  ).clamp(max=1.0)
  cx, cy = cx * scale, cy * scale
  limit = (1.0 - cfg.turn_speed_coupling * cx.clamp(min=0.0) / cfg.max_speed).clamp(
    max=max_yaw
  )
  w = torch.maximum(torch.minimum(turn, limit), -limit)
  velocity = direction * (speed * scale)[:, None]
  return torch.stack([cx, cy, w], dim=-1), velocity


def dock_command(
  cfg: PilotCfg, pos_rel: torch.Tensor, yaw: torch.Tensor, goal_rel: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
  """The docking walk (``holonomic_command``): straight at the goal at
  ``dock_speed``, turning towards it at up to ``dock_yaw``. ``pos_rel``,
  ``goal_rel`` [B, 2] tile frame [m]; ``yaw`` [B] world [rad]."""
  d = goal_rel - pos_rel
  direction = d / d.norm(dim=-1, keepdim=True).clamp(min=1e-6)
  bearing = wrap(torch.atan2(d[:, 1], d[:, 0]) - yaw)
  return holonomic_command(cfg, yaw, direction, cfg.dock_speed, bearing, cfg.dock_yaw)


def clear_line(
  cfg: PilotCfg,
  pos_rel: torch.Tensor,
  velocity: torch.Tensor,
  t: torch.Tensor,
  stop: torch.Tensor,
  blocked: torch.Tensor,
  here_blocked: torch.Tensor,
  tile_half: float,
  cell: float,
  obstacles: torch.Tensor,
  obstacle_radius: torch.Tensor,
  clearance: float,
) -> torch.Tensor:
  """[B] bool: a straight walk at ``velocity`` [B, 2] (world [m/s]) from ``pos_rel``
  [B, 2], held after ``stop`` [B] seconds, enters no blocked cell (leaving one the
  robot stands in is allowed) over the fan's ``horizon``, and keeps ``clearance``
  [m] beyond contact with every moving obstacle ([B, O, T, 2] at the times ``t`` [T]
  [s]) over all those times."""
  tt = t[None].clamp(max=stop[:, None])  # [B, T]
  line = pos_rel[:, None] + velocity[:, None] * tt[..., None]  # [B, T, 2]
  within = t <= cfg.horizon + 1e-6  # the static world: over the fan's horizon
  hit = blocked_lookup(blocked, line[:, within], tile_half, cell).any(dim=-1)
  clear = ~(hit & ~here_blocked)
  if obstacles.shape[1] > 0:
    gap = contact_gap(line[:, None], obstacles, obstacle_radius, cfg.robot_radius)
    clear &= (gap >= clearance).flatten(1).all(dim=-1)
  return clear


def plan_command(
  cfg: PilotCfg,
  pos_rel: torch.Tensor,
  yaw: torch.Tensor,
  goal_rel: torch.Tensor,
  field: torch.Tensor,
  tile_half: float,
  cell: float,
  obstacles: torch.Tensor,
  obstacle_radius: torch.Tensor,
  time_left: torch.Tensor,
  prev_cmd: torch.Tensor,
  control_dt: float,
  candidates: torch.Tensor | None = None,
  blocked: torch.Tensor | None = None,
  memory: dict | None = None,
  reference: torch.Tensor | None = None,
  use_reference: torch.Tensor | None = None,
  grade: torch.Tensor | None = None,
  steep: torch.Tensor | None = None,
  velocity: torch.Tensor | None = None,
) -> torch.Tensor:
  """The pilot's command for every env.

  Args:
    cfg: Settings.
    pos_rel: [B, 2] robot position relative to its tile's centre [m].
    yaw: [B] robot heading, world frame [rad].
    goal_rel: [B, 2] goal relative to the tile's centre [m].
    field: [B, M, M] geodesic distance to the goal over the tile [m] (inf: blocked).
    tile_half, cell: The field's half side and cell [m].
    obstacles: [B, O, T, 2] moving obstacles' centres relative to the tile's centre
      at the roll-out times (``rollout_dt``, 2 ``rollout_dt``, ...; T steps, up to
      ``obstacle_horizon``) [m]; far away when parked. O may be 0.
    obstacle_radius: [B, O] their footprint radii [m].
    time_left: [B] time budget left [s].
    prev_cmd: [B, 3] the last issued command.
    control_dt: The policy period [s] (for the rate limits).
    candidates: [K, 3] the fan (``candidate_commands``), to reuse across calls.
    blocked: [B, M, M] where never to step (default: where ``field`` is inf).
    memory: The space-time layer's choice of the last step, kept by the caller
      across steps (``offset`` [B]); updated in place. None: no memory.
    reference: [B, T, 2] positions to be at, at ``rollout_dt``, 2 ``rollout_dt``,
      ... (tile frame [m]; T at least ``horizon / rollout_dt`` and the space-time
      layer's steps): the space-time search's plan. Tracked where ``use_reference``
      [B] and the path is not clear of the moving obstacles; elsewhere as without.
    grade: [B] the rise per metre of the ground ahead (``ground_grade``): beyond
      ``uphill_grade`` the forward speed is capped at ``uphill_speed`` (where set).
    steep: [B] the slope under the robot (``ground_steepness``): beyond
      ``uphill_grade`` the holonomic walks are slowed (``slope_yaw``).
    velocity: [B, 3] the robot's (v_x, v_y, w_z), yaw frame [m/s, rad/s]: where
      ``response_lag`` is set, the fan's roll-outs start from it
      (``lagged_rollout``) and so do the space-time layer's timings.

  Returns:
    [B, 3] (v_x, v_y, w_z), inside [-1, 1] each.
  """
  dev = pos_rel.device
  b = pos_rel.shape[0]
  steps = int(round(cfg.horizon / cfg.rollout_dt))
  long_steps = max(steps, int(round(cfg.obstacle_horizon / cfg.rollout_dt)))
  cand = candidate_commands(cfg, dev) if candidates is None else candidates
  k = cand.shape[0]
  remaining = field_lookup(field, pos_rel[:, None, :], tile_half, cell)[:, 0]
  to_goal = (goal_rel - pos_rel).norm(dim=-1)
  remaining = torch.where(torch.isfinite(remaining), remaining, to_goal)

  if blocked is None:
    blocked = ~torch.isfinite(field)
  # Leaving a blocked cell one stands in (pushed there) is allowed: only entering
  # new blocked ground is refused.
  here_blocked = blocked_lookup(blocked, pos_rel[:, None], tile_half, cell)[:, 0]
  heading = path_heading(field, pos_rel, goal_rel, tile_half, cell, cfg.lookahead)

  # Where the path itself is not clear of the moving obstacles, the space-time layer
  # picks where along which side path to be when; the fan then tracks that reference
  # and faces along it, instead of scoring the obstacles itself (it keeps its check
  # of early contacts).
  planned = torch.zeros(b, dtype=torch.bool, device=dev)
  ref = None
  path_ref = None  # [B, >= steps, 2] the reference to follow where planned
  nominal_clear = torch.zeros(b, dtype=torch.bool, device=dev)
  if obstacles.shape[1] > 0 and cfg.spacetime is not None:
    st = plan_reference(
      cfg.spacetime,
      lambda p: field_lookup(field, p, tile_half, cell),
      lambda p: blocked_lookup(blocked, p, tile_half, cell),
      pos_rel,
      yaw,
      goal_rel,
      # The speed along the heading now: measured where the roll-outs model the
      # response (``response_lag``), else the last command's at ``tracking``.
      velocity[:, 0]
      if cfg.response_lag is not None and velocity is not None
      else prev_cmd[:, 0] * cfg.tracking[0],
      obstacles,
      obstacle_radius,
      here_blocked,
      None if memory is None else memory.get("offset"),
    )
    planned = ~st["nominal_clear"] & torch.isfinite(st["cost"])
    nominal_clear = st["nominal_clear"]
    if memory is not None:
      memory.update(offset=st["offset"], wait=st["wait"], planned=planned)
    path_ref = st["reference"]
  if reference is not None and obstacles.shape[1] > 0:
    # The space-time search's plan (``focusnav.locomotion.search``) replaces the
    # layer's where there is one and something is in the way.
    if use_reference is None:
      use_reference = torch.ones(b, dtype=torch.bool, device=dev)
    use = use_reference & ~nominal_clear
    path_ref = (
      reference
      if path_ref is None
      else torch.where(use[:, None, None], reference[:, : path_ref.shape[1]], path_ref)
    )
    planned = use | (planned & ~use_reference)
  if path_ref is not None:
    ref = path_ref[:, None, :steps]  # [B, 1, T, 2]
    # Face the reference's point a horizon ahead when it moves (not while it waits).
    ahead = path_ref[:, steps - 1] - pos_rel
    moves = ahead.norm(dim=-1) > cfg.ref_heading_min
    ref_heading = torch.atan2(ahead[:, 1], ahead[:, 0])
    # While the path is behind, turn towards the path itself (a side path's heading
    # flips as the choice does).
    aligned = wrap(heading - yaw).abs() < cfg.turn_in_place
    heading = torch.where(planned & moves & aligned, ref_heading, heading)

  # Top speed from the budget; forward speed capped while the path is behind.
  top = (cfg.budget_margin * remaining / time_left.clamp(min=0.5)).clamp(
    cfg.min_speed, cfg.max_speed
  )
  err = wrap(heading - yaw)
  turning = err.abs() > cfg.turn_in_place
  cap = torch.where(turning, top.clamp(max=cfg.turn_speed), top)  # [B]
  # Slow on the approach, so that the last turn onto the goal fits in its radius.
  cap = torch.where(
    to_goal < cfg.approach_radius, cap.clamp(max=cfg.approach_speed), cap
  )
  if cfg.uphill_speed is not None and grade is not None:
    # Climbing: slow, which the prior holds (it falls on steep climbs at speed).
    cap = torch.where(grade > cfg.uphill_grade, cap.clamp(max=cfg.uphill_speed), cap)

  cmd = cand.unsqueeze(0).expand(b, k, 3)
  track = torch.tensor(cfg.tracking, device=dev, dtype=cmd.dtype)
  if cfg.response_lag is not None and velocity is not None:
    # Where the robot goes: from its velocity now, behind the rate-limited command.
    rate = torch.tensor([cfg.accel, cfg.accel, cfg.yaw_accel], device=dev)
    lag = torch.tensor(cfg.response_lag, device=dev, dtype=cmd.dtype)
    long_traj = lagged_rollout(
      pos_rel, yaw, velocity, cmd, prev_cmd, track, lag, rate, cfg.rollout_dt,
      long_steps,
    )  # fmt: skip
  else:
    long_traj = unicycle_rollout(pos_rel, yaw, cmd * track, cfg.rollout_dt, long_steps)
  traj = long_traj[:, :, :steps]
  # Progress: the best geodesic distance left along the roll-out (passing the goal
  # is not penalised for what comes after), a little worse the later it comes; a
  # roll-out that comes within ``arrive_radius`` of the goal arrives.
  value = field_lookup(field, traj, tile_half, cell)  # [B, K, T]
  value = torch.where(torch.isfinite(value), value, torch.full_like(value, 1e3))
  near = (traj - goal_rel[:, None, None]).norm(dim=-1)
  value = torch.where(near < cfg.arrive_radius, torch.zeros_like(value), value)
  t = torch.arange(1, steps + 1, device=dev, dtype=value.dtype) * cfg.rollout_dt
  cost = (value + cfg.time_weight * t).min(dim=-1).values
  bad = blocked_lookup(blocked, traj, tile_half, cell).any(dim=-1)
  bad = bad & ~here_blocked[:, None]
  if ref is not None:
    n_ref = ref.shape[2]
    gap_ref = (traj[:, :, :n_ref] - ref).norm(dim=-1).mean(dim=-1)  # [B, K]
    cost = torch.where(planned[:, None], cfg.track_weight * gap_ref, cost)

  if obstacles.shape[1] > 0:
    gap = contact_gap(long_traj, obstacles, obstacle_radius, cfg.robot_radius)
    n_obs = gap.shape[-1]  # [B, K, O, T]
    intrude = (cfg.obstacle_margin - gap).clamp(min=0.0)
    decay = torch.linspace(1.0, 0.2, n_obs, device=dev)  # the far future may change
    margin_cost = cfg.obstacle_weight * (intrude.square() * decay).sum(dim=(-1, -2))
    cost = cost + torch.where(
      planned[:, None], cfg.planned_margin_weight * margin_cost, margin_cost
    )
    t_obs = torch.arange(1, n_obs + 1, device=dev, dtype=value.dtype) * cfg.rollout_dt
    soon = t_obs <= cfg.contact_horizon + 1e-6
    contact = (gap[..., soon] < 0).any(dim=-1).any(dim=-1)
    # A contact that the robot is already in at the first step cannot be avoided by
    # any command: penalise it, do not discard every candidate.
    cost = cost + 20.0 * contact.float()

  # Heading: face along the path by the end of the roll-out; side steps cost.
  left = wrap(err[:, None] - cmd[..., 2] * cfg.tracking[2] * cfg.horizon)
  cost = cost + cfg.heading_weight * left.abs()
  cost = cost + cfg.lateral_weight * cmd[..., 1].abs()
  cost = cost + cfg.smooth_weight * (cmd - prev_cmd[:, None]).abs().sum(dim=-1)
  over = cand[:, 0].unsqueeze(0) > cap[:, None] + 1e-6
  # Fast and turning hard together topples the prior (measured: 4 falls in 8 envs
  # at (1, 0, 1) in 6 s, none at (0, 0, 1) or (0.5, 0, 0.6)).
  turn_limit = 1.0 - cfg.turn_speed_coupling * cand[:, 0] / cfg.max_speed
  over = over | (cand[:, 2].abs() > turn_limit + 1e-6).unsqueeze(0)
  cost = torch.where(bad | over, torch.full_like(cost, math.inf), cost)
  # Everything refused (boxed in): stand and turn towards the path.
  best = cost.argmin(dim=-1)
  chosen = cand[best].clone()
  stuck = ~torch.isfinite(cost.min(dim=-1).values)
  turn = torch.zeros_like(chosen)
  turn[:, 2] = err.clamp(-0.6, 0.6)
  chosen = torch.where(stuck[:, None], turn, chosen)
  holonomic = torch.zeros_like(stuck)  # [B] the step's command is a holonomic walk
  if cfg.turn_walk_speed > 0:
    # Turning onto a path behind: walk towards it (backward, sideways) while
    # turning, where that walk is clear, instead of turning on the spot.
    path_dir = torch.stack([heading.cos(), heading.sin()], dim=-1)
    walk, velocity = holonomic_command(
      cfg, yaw, path_dir, cfg.turn_walk_speed, err.sign(), max_yaw=1.0
    )  # turning at the full rate
    # Only where nothing moving is in the path's way (the space-time layer is not
    # planning round it), and clear by the fan's margin over its obstacle horizon:
    # backing into a crossing person's track knocks the robot over.
    stop = torch.full_like(to_goal, math.inf)
    t_long = torch.arange(1, long_steps + 1, device=dev, dtype=t.dtype) * cfg.rollout_dt
    ok = (turning & ~planned) & clear_line(
      cfg, pos_rel, velocity, t_long, stop, blocked, here_blocked, tile_half, cell,
      obstacles, obstacle_radius, cfg.obstacle_margin,
    )  # fmt: skip
    chosen = torch.where((ok & ~stuck)[:, None], walk, chosen)
    holonomic |= ok & ~stuck
  if cfg.dock_radius > 0:
    # Near the goal: straight at it (any direction the prior walks), where that walk
    # is clear of the static world and of the moving obstacles over the horizon.
    dock, velocity = dock_command(cfg, pos_rel, yaw, goal_rel)
    ok = (to_goal < cfg.dock_radius) & clear_line(
      cfg, pos_rel, velocity, t, to_goal / velocity.norm(dim=-1).clamp(min=1e-6),
      blocked, here_blocked, tile_half, cell, obstacles, obstacle_radius,
      cfg.dock_clearance,
    )  # fmt: skip
    chosen = torch.where(ok[:, None], dock, chosen)
    holonomic |= ok
  if cfg.uphill_speed is not None and steep is not None:
    # On a slope the blind prior falls when it walks sideways while turning fast:
    # the docking walk and the walk back slow to a walk it holds.
    on_slope = (steep > cfg.uphill_grade) & holonomic
    lin = chosen[:, :2].abs().max(dim=-1).values.clamp(min=1e-6)
    scale = (cfg.uphill_speed / lin).clamp(max=1.0)
    slow = torch.cat(
      [
        chosen[:, :2] * scale[:, None],
        chosen[:, 2:].clamp(-cfg.slope_yaw, cfg.slope_yaw),
      ],
      dim=-1,
    )
    chosen = torch.where(on_slope[:, None], slow, chosen)
  # Stand at the goal.
  chosen = torch.where(
    (to_goal < cfg.stop_radius)[:, None], torch.zeros_like(chosen), chosen
  )

  # Rate limits, then the prior's range.
  lim = (
    torch.tensor([cfg.accel, cfg.accel, cfg.yaw_accel], device=dev, dtype=chosen.dtype)
    * control_dt
  )
  out = prev_cmd + (chosen - prev_cmd).clamp(-lim, lim)
  out = torch.where((to_goal < cfg.stop_radius)[:, None], torch.zeros_like(out), out)
  return out.clamp(-1.0, 1.0)
