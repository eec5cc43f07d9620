"""Goal command c_t = [p_x, p_y, e_yaw, t_remaining] (paper §III-B).

At episode start a goal is sampled in the robot's yaw frame, kept inside the env tile,
projected onto traversable ground along the robot-goal line (reachability layer), and
given a time budget T_max. The term also (re)samples the moving obstacles' trajectories,
some across the robot-goal line, and accumulates the episode metrics of ``docs/design.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch
from mjlab.managers.command_manager import CommandTerm, CommandTermCfg
from mjlab.utils.lab_api.math import quat_apply_inverse, yaw_quat

from focusnav.geom_groups import PILLAR_GROUP, TERRAIN_GROUP
from focusnav.obstacles.trajectories import sample_segments
from focusnav.protocol import SPEED_RANGE, TIME_SLACK, TURN_RATE, time_budget
from focusnav.sensors.raycast import BatchRaycaster
from focusnav.stability import stability_metric
from focusnav.tasks.nav.mdp.contacts import obstacle_contact
from focusnav.tasks.nav.mdp.reachability import (
  non_traversable_along_line,
  project_goal_index,
)
from focusnav.terrains.sub_terrains import CROWD_PATCHES

if TYPE_CHECKING:
  from mjlab.entity import Entity
  from mjlab.envs import ManagerBasedRlEnv

_NEVER = (1.0e9, 1.0e9)

METRIC_KEYS = (
  "success",
  "success_collision_free",
  "traverse_rate",
  "collision_frequency",
  "stability",
)
"""Episode metrics (paper §V-A); see ``GoalCommand._finish_episodes``."""

SLOW_SPEED = 0.1
"""Planar base speed below which the robot is not walking [m/s] (the motion
diagnostics of ``GoalCommand._accumulate_motion``)."""
TURNING_RATE = 0.3
"""Yaw rate above which a robot that is not walking turns in place [rad/s]."""
NEAR_MOVER = 1.0
"""Clearance to a moving obstacle's footprint below which a robot that neither walks
nor turns waits for it [m]."""
MOTION_KEYS = ("turning_s", "waiting_s", "stalled_s", "path_m")
"""Per-episode motion diagnostics (``episode_log``): time turning in place, waiting
near a moving obstacle, standing otherwise [s], and the distance walked [m]."""


def root_pose_from_qpos(asset: Entity) -> torch.Tensor:
  """[B, 7] root pose (pos, quat wxyz) read from qpos, valid right after a reset write."""
  return asset.data.data.qpos[:, asset.indexing.free_joint_q_adr]


def goal_in_yaw_frame(
  goal_w: torch.Tensor, root_pos_w: torch.Tensor, root_quat_w: torch.Tensor
) -> torch.Tensor:
  """[B, 2] goal relative to the robot in its yaw-aligned frame (p_xy of §III-B)."""
  rel = goal_w - root_pos_w
  rel[:, 2] = 0.0
  return quat_apply_inverse(yaw_quat(root_quat_w), rel)[:, :2]


def heading_error(p_xy: torch.Tensor) -> torch.Tensor:
  """[B] angle between the robot's x axis and p_xy (e_yaw of §III-B) [rad]."""
  return torch.atan2(p_xy[:, 1], p_xy[:, 0])


@dataclass(kw_only=True)
class GoalCommandCfg(CommandTermCfg):
  """Goal sampling, time budget, reachability and episode metrics."""

  resampling_time_range: tuple[float, float] = _NEVER
  """Goals are only sampled at episode start."""
  entity_name: str = "robot"
  distance_range: tuple[float, float] = (1.5, 6.0)
  """Goal distance from the robot at episode start [m]."""
  min_goal_distance: float = 1.0
  """A goal closer than this to the start after the reachability projection is
  drawn again [m] (a goal projected onto its start would succeed at once); capped at
  ``distance_range[0]``."""
  goal_redraws: int = 8
  """Redraws of such a goal before the last draw is kept."""
  heading_range: tuple[float, float] = (-math.pi, math.pi)
  """Goal bearing in the robot yaw frame [rad]."""
  speed_range: tuple[float, float] = SPEED_RANGE
  """v of T_max = L_geo / v + |bearing_0| / turn_rate + time_slack (protocol v2,
  ``focusnav.protocol.time_budget``), drawn per episode [m/s]."""
  turn_rate: float = TURN_RATE
  """omega_turn of T_max [rad/s]."""
  time_slack: float = TIME_SLACK
  """Extra time added to T_max [s]."""
  success_radius: float = 0.3
  """epsilon of §III-A: reached when |p_xy| < epsilon [m]."""
  tile_half: float = 5.0
  """Half side of an env tile [m]; goals and obstacles stay inside."""
  tile_margin: float = 0.5
  """Goals stay this far inside the tile edge [m]."""
  reachability: bool = True
  """Project goals in non-traversable cells back along the robot-goal line."""
  line_spacing: float = 0.1
  """Sample spacing along the robot-goal line for the reachability test [m]."""
  gap_depth: float = 0.5
  """Ground this much below its neighbourhood (within gap_radius) is a gap [m]."""
  gap_radius: float = 0.3
  """Neighbourhood half-width for the gap test [m]."""
  clearance: float = 0.3
  """Non-traversable samples are dilated by this robot footprint radius [m]."""
  step_over: float = 0.4
  """Gaps up to this wide are stepped over (protocol v2): they do not block the
  geodesic path of the traverse rate, the budget and the pilot (I_t still marks
  them non-traversable: no foot goes in) [m]."""
  obstacle_names: tuple[str, ...] = ()
  """Moving-obstacle entities whose trajectories are resampled with the goal."""
  obstacle_cross_prob: float = 0.5
  """Probability that an obstacle's segment crosses the robot-goal line."""
  crowd_names: tuple[str, ...] = ()
  """The people among ``obstacle_names``: on a crowd tile the first k of them walk (k
  its crowd size) and the other obstacles are parked; elsewhere the people are parked."""
  crowd_cross_prob: float = 0.75
  """Probability that a person's segment crosses the robot-goal line."""
  collision_sensor_names: tuple[str, ...] = ()
  """Contact sensors (robot vs obstacles) counted for the collision metric."""
  metric_cell: float = 0.1
  """Cell side of the tile grid on which the traverse rate's geodesic distances are
  planned [m] (100 x 100 cells per tile, planned at every reset)."""
  stability_k: tuple[float, float] | None = None
  """(k1, k2) of eq. 13; None uses the defaults of ``focusnav.stability``."""
  end_at_arrival: bool = False
  """Evaluation: an episode's metrics are final at arrival (success then; S_m, the
  collisions and the duration up to that step), and the ``goal_reached``
  termination (a time-out, not a failure) ends it on the next step. Training keeps
  eq. 2's final window and runs to T_max."""
  record_episodes: bool = False
  """Keep every finished episode's metrics in ``episode_log`` (evaluation; costs a
  device-to-host copy per reset, so it is off for training)."""
  episode_log_size: int = 10_000
  """Finished episodes kept in ``episode_log``."""

  def build(self, env: ManagerBasedRlEnv) -> GoalCommand:
    return GoalCommand(self, env)


class GoalCommand(CommandTerm):
  cfg: GoalCommandCfg

  def __init__(self, cfg: GoalCommandCfg, env: ManagerBasedRlEnv):
    super().__init__(cfg, env)
    self.robot: Entity = env.scene[cfg.entity_name]
    n, dev = self.num_envs, self.device
    self.goal_w = torch.zeros(n, 3, device=dev)
    """[B, 3] goal position, world frame [m] (z = ground height)."""
    self.start_w = torch.zeros(n, 3, device=dev)
    """[B, 3] robot position at episode start, world frame [m]."""
    self.t_max = torch.ones(n, device=dev)
    """[B] time budget T_max [s]."""
    self.turn_time = torch.zeros(n, device=dev)
    """[B] the part of T_max granted for turning towards the goal at the start,
    |initial bearing| / omega_turn [s] (the no-moving check grants it too)."""
    self.distance0 = torch.ones(n, device=dev)
    """[B] straight-line distance to the (projected) goal at episode start [m]."""
    self.budget_speed = torch.full((n,), float(cfg.speed_range[0]), device=dev)
    """[B] the episode's v of the time budget [m/s]."""
    self.start_yaw = torch.zeros(n, device=dev)
    """[B] the robot's yaw at episode start, world frame [rad]."""
    self.has_path = torch.ones(n, dtype=torch.bool, device=dev)
    """[B] whether the static world gives the episode's goal a path from the start
    (``_plan_tile``; ``geodesic0`` is the straight line where it does not)."""
    self._started = torch.zeros(n, dtype=torch.bool, device=dev)
    """[B] whether the env's episode was ever sampled (an env stepped before its
    first reset runs no episode)."""
    self.projected = torch.zeros(n, dtype=torch.bool, device=dev)
    """[B] whether the reachability layer moved this episode's goal."""
    self._command = torch.zeros(n, 4, device=dev)
    self._num_line = int(math.ceil(cfg.distance_range[1] / cfg.line_spacing)) + 1
    self._raycaster: BatchRaycaster | None = None
    self._geom_group = torch.as_tensor(
      env.sim.mj_model.geom_group, device=dev, dtype=torch.long
    )
    # Episode metric accumulators.
    self.reached = torch.zeros(n, dtype=torch.bool, device=dev)
    self._steps = torch.zeros(n, device=dev)
    self._stability_sum = torch.zeros(n, device=dev)
    self._collision_events = torch.zeros(n, device=dev)
    self._colliding = torch.zeros(n, dtype=torch.bool, device=dev)
    self._motion = torch.zeros(n, len(MOTION_KEYS), device=dev)
    """[B, 4] the running ``MOTION_KEYS`` of the episode."""
    self.last_distance = torch.ones(n, device=dev)
    """[B] distance to the goal at the last observed step [m]."""
    self.last_xy = torch.zeros(n, 2, device=dev)
    """[B, 2] robot position at the last observed step, world frame [m]."""
    self.geodesic0 = torch.ones(n, device=dev)
    """[B] geodesic distance from the start to the goal on the static world [m]
    (``distance0`` where no path exists)."""
    self._field: torch.Tensor | None = None
    """[B, M, M] geodesic distance to this episode's goal over the env's tile [m]."""
    self.tile_center_w = torch.zeros(n, 2, device=dev)
    """[B, 2] centre of the tile ``_field`` covers, world frame [m]: the env's origin
    when its episode started (an evaluation moves the origin to the next episode's
    tile before the finished episode's metrics are read)."""
    self._metric_grid = None
    for key in METRIC_KEYS:
      self.metrics[key] = torch.zeros(n, device=dev)
    self._ground_casters: dict[int, BatchRaycaster] = {}
    self._ground_world = None
    """The C backend's static world for the obstacles' ground (``_cpu_ground``)."""
    self._ground_world_asked = False
    self._tile_crowd: torch.Tensor | None = None
    """[rows, cols] people per terrain tile (crowd tiles), or [1, 1] zero."""
    for name in cfg.obstacle_names:  # obstacles stand on the static world
      env.scene[name].surface = self._static_ground
      env.scene[name].lookahead = env.cfg.decimation
    self.episode_log: list[dict[str, float]] = []
    """Finished episodes (success, traverse_rate, collision_frequency, stability, ...)."""

  # --- command ---------------------------------------------------------------

  @property
  def command(self) -> torch.Tensor:
    """[B, 4] c_t = [p_x, p_y, e_yaw, t_remaining] (yaw frame, m, rad, s)."""
    return self._command

  @property
  def time_remaining(self) -> torch.Tensor:
    """[B] T_max - t [s], clipped at 0."""
    return self.time_left.clamp(min=0.0)

  @property
  def time_elapsed(self) -> torch.Tensor:
    """[B] time since the episode started [s]."""
    return self.t_max - self.time_left

  def compute(self, dt, env_ids: torch.Tensor | None = None) -> None:
    """Count time down without time-based resampling (goals change only on reset).

    Episode metrics accumulate only on real env steps (``env_ids`` None) and only for
    envs that advanced (``dt`` > 0; freshly reset envs get dt = 0).
    """
    if env_ids is None:
      self.time_left -= dt
      advanced = torch.as_tensor(dt, device=self.device).expand(self.num_envs) > 0
      self._accumulate(advanced)
      if self.cfg.record_episodes:
        self._accumulate_motion(advanced, dt)
    else:
      self.time_left[env_ids] -= dt
    self._update_command(env_ids)

  def _update_command(self, env_ids: torch.Tensor | None) -> None:
    data = self.robot.data
    p_xy = goal_in_yaw_frame(self.goal_w, data.root_link_pos_w, data.root_link_quat_w)
    self._command[:, :2] = p_xy
    self._command[:, 2] = heading_error(p_xy)
    self._command[:, 3] = self.time_remaining

  # --- sampling --------------------------------------------------------------

  def _resample_command(self, env_ids: torch.Tensor) -> None:
    cfg = self.cfg
    k = len(env_ids)
    pose = root_pose_from_qpos(self.robot)[env_ids]
    start = pose[:, :3]
    yaw_q = yaw_quat(pose[:, 3:7])
    yaw = 2.0 * torch.atan2(yaw_q[:, 3], yaw_q[:, 0])
    center = self._env.scene.env_origins[env_ids, :2]
    self.start_w[env_ids] = start
    self.start_yaw[env_ids] = yaw
    self.last_xy[env_ids] = start[:, :2]
    self._started[env_ids] = True
    self._place_goals(env_ids, *self._draw_goals(env_ids, start, yaw, center))
    self._plan_tile(env_ids)
    # A goal the static world gives no path to (walled in by dilated pillars, a
    # trench too wide to step over) cannot be reached by any policy: draw again, up
    # to ``goal_redraws`` times (the last draw stands).
    for _ in range(cfg.goal_redraws):
      cut = ~self.has_path[env_ids]
      if not bool(cut.any()):
        break
      sel = cut.nonzero().squeeze(-1)
      ids = env_ids[sel]
      self._place_goals(ids, *self._draw_goals(ids, start[sel], yaw[sel], center[sel]))
      self._plan_tile(ids)
    self.budget_speed[env_ids] = torch.empty(k, device=self.device).uniform_(
      *cfg.speed_range
    )
    self._set_budget(env_ids, keep_elapsed=False)  # reads geodesic0
    self._resample_obstacles(env_ids, start, self.goal_w[env_ids, :2], center)

  def _draw_goals(
    self,
    env_ids: torch.Tensor,
    start: torch.Tensor,
    yaw: torch.Tensor,
    center: torch.Tensor,
  ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Goals for envs ``env_ids`` [K] from their start [K, 3], yaw [K] and tile
    centre [K, 2]: (xy [K, 2], ground z [K], projected [K]) inside the tile, off
    non-traversable ground, at least ``min_goal_distance`` from the start (redrawn
    up to ``goal_redraws`` times; the last draw stands)."""
    cfg = self.cfg
    k = len(env_ids)
    goal_xy = torch.zeros(k, 2, device=self.device)
    goal_z = torch.zeros(k, device=self.device)
    projected = torch.zeros(k, dtype=torch.bool, device=self.device)
    todo = torch.arange(k, device=self.device)
    # A goal that projects (nearly) onto its start would succeed at once.
    min_dist = min(cfg.min_goal_distance, cfg.distance_range[0])
    for attempt in range(cfg.goal_redraws + 1):
      n = len(todo)
      dist = torch.empty(n, device=self.device).uniform_(*cfg.distance_range)
      bearing = yaw[todo] + torch.empty(n, device=self.device).uniform_(
        *cfg.heading_range
      )
      direction = torch.stack([torch.cos(bearing), torch.sin(bearing)], dim=-1)
      dist = torch.minimum(
        dist, self._distance_to_tile_edge(start[todo, :2], direction, center[todo])
      )
      xy, z, moved = self._reachable_goal(start[todo], direction, dist, env_ids[todo])
      goal_xy[todo], goal_z[todo], projected[todo] = xy, z, moved
      short = (xy - start[todo, :2]).norm(dim=-1) < min_dist
      todo = todo[short]
      if len(todo) == 0 or attempt == cfg.goal_redraws:
        break
    return goal_xy, goal_z, projected

  def _place_goals(
    self,
    env_ids: torch.Tensor,
    goal_xy: torch.Tensor,
    goal_z: torch.Tensor,
    projected: torch.Tensor,
  ) -> None:
    """Set the goals of envs ``env_ids`` and the distances that follow from them
    (``start_w`` set)."""
    self.goal_w[env_ids, :2] = goal_xy
    self.goal_w[env_ids, 2] = goal_z
    self.projected[env_ids] = projected
    d0 = (goal_xy - self.start_w[env_ids, :2]).norm(dim=-1).clamp(min=1e-3)
    self.distance0[env_ids] = d0
    self.last_distance[env_ids] = d0

  def _set_budget(self, env_ids: torch.Tensor, keep_elapsed: bool) -> None:
    """T_max of envs ``env_ids`` from their start, goal, geodesic0 and v (protocol
    v2), and the time left: T_max less the time already spent in the episode
    (``keep_elapsed``) or all of it (a new episode)."""
    cfg = self.cfg
    rel = self.goal_w[env_ids, :2] - self.start_w[env_ids, :2]
    bearing = torch.atan2(rel[:, 1], rel[:, 0]) - self.start_yaw[env_ids]
    elapsed = self.time_elapsed[env_ids] if keep_elapsed else 0.0
    wrapped = torch.atan2(torch.sin(bearing), torch.cos(bearing))
    self.turn_time[env_ids] = wrapped.abs() / cfg.turn_rate
    t_max = time_budget(
      self.geodesic0[env_ids],
      bearing,
      self.budget_speed[env_ids],
      self._env.step_dt,
      cfg.turn_rate,
      cfg.time_slack,
    )
    self.t_max[env_ids] = t_max
    self.time_left[env_ids] = t_max - elapsed

  def _distance_to_tile_edge(
    self, start_xy: torch.Tensor, direction: torch.Tensor, center: torch.Tensor
  ) -> torch.Tensor:
    """[K] how far one can go from start along direction and stay inside the tile."""
    half = self.cfg.tile_half - self.cfg.tile_margin
    safe = torch.where(
      direction.abs() < 1e-6, torch.full_like(direction, 1e-6), direction
    )
    bound = torch.where(safe > 0, center + half, center - half)
    t = ((bound - start_xy) / safe).clamp(min=0.0)
    return t.min(dim=-1).values

  def _reachable_goal(
    self,
    start: torch.Tensor,
    direction: torch.Tensor,
    dist: torch.Tensor,
    env_ids: torch.Tensor,
  ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Cast vertical rays along the robot-goal line; return goal xy [K, 2], z, moved."""
    cfg = self.cfg
    m = self._num_line
    steps = torch.arange(m, device=self.device) * cfg.line_spacing
    last = (dist / cfg.line_spacing).floor().long().clamp(max=m - 1)
    along = torch.minimum(steps.unsqueeze(0), dist.unsqueeze(-1))
    pts = start[:, None, :2] + along.unsqueeze(-1) * direction[:, None, :]
    z0 = start[:, 2:3] + 3.0
    ground_z, obstacle = self._probe(env_ids, pts, z0)
    if cfg.reachability:
      bad = non_traversable_along_line(
        ground_z,
        obstacle,
        cfg.gap_depth,
        round(cfg.gap_radius / cfg.line_spacing),
        round(cfg.clearance / cfg.line_spacing),
      )
      idx = project_goal_index(bad, last)
    else:
      idx = last
    moved = idx < last
    rows = torch.arange(len(env_ids), device=self.device)
    goal_xy = torch.where(
      moved.unsqueeze(-1), pts[rows, idx], start[:, :2] + dist.unsqueeze(-1) * direction
    )
    # No ground under the goal (a gap, the void): the ground of the nearest sample
    # before it along the line that has one, else (none at all) the env's own start
    # height; never another env's.
    order = torch.arange(m, device=self.device).expand_as(ground_z)
    found = torch.isfinite(ground_z) & (order <= idx[:, None])
    nearest = torch.where(found, order, torch.full_like(order, -1)).amax(dim=1)
    behind = torch.where(
      nearest >= 0, ground_z[rows, nearest.clamp(min=0)], start[:, 2]
    )
    goal_z = torch.where(
      torch.isfinite(ground_z[rows, idx]), ground_z[rows, idx], behind
    )
    return goal_xy, goal_z, moved

  def _probe(
    self, env_ids: torch.Tensor, pts_xy: torch.Tensor, z0: torch.Tensor
  ) -> tuple[torch.Tensor, torch.Tensor]:
    """Ground height (NaN if none) and pillar presence under points [K, M, 2]."""
    if self._raycaster is None:
      self._raycaster = BatchRaycaster(
        self._env.sim,
        self._num_line,
        (TERRAIN_GROUP, PILLAR_GROUP),
        max_distance=10.0,
        static=True,
      )
    dist, geomid = self._raycaster.cast_down(env_ids, pts_xy, z0)
    hit = dist >= 0
    ground_z = torch.where(hit, z0 - dist, torch.full_like(dist, float("nan")))
    group = self._geom_group[geomid.clamp(min=0)]
    obstacle = hit & (group == PILLAR_GROUP)
    return ground_z, obstacle

  def _static_surface(self, xy_w: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """First static surface under world points [..., 2]: (height, is an obstacle)."""
    from focusnav.tasks.nav.mdp.observations import _surface_cache

    return _surface_cache(self._env.sim, 0.05).sample(xy_w)

  def _static_ground(self, xy_w: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """First static surface under world points of all envs [B, N, 2], by vertical rays
    (exact, unlike the cache's nearest sample; MuJoCo Warp's, or on the C backend
    Embree's, ``_cpu_ground``): (height [B, N], NaN where there is none; is a static
    obstacle [B, N])."""
    from focusnav.tasks.nav.mdp.observations import _surface_cache

    b, n = xy_w.shape[:2]
    cache = _surface_cache(self._env.sim, 0.05)
    z_top = cache.z_top
    world = self._cpu_ground()
    if world is not None:  # on this thread, no Warp launch
      pts = xy_w.detach().reshape(-1, 2).cpu().numpy().astype(np.float64)
      origins = np.concatenate([pts, np.full((pts.shape[0], 1), z_top)], axis=1)
      dirs = np.zeros_like(origins)
      dirs[:, 2] = -1.0
      t, geom = world.cast(origins, dirs, cache.depth)  # inf, -1 on a miss
      dist = torch.from_numpy(np.where(np.isfinite(t), t, -1.0)).float().view(b, n)
      dist, geomid = dist.to(xy_w.device), torch.from_numpy(geom).to(xy_w.device)
      geomid = geomid.view(b, n)
    else:
      caster = self._ground_casters.get(n)
      if caster is None:
        caster = BatchRaycaster(
          self._env.sim, n, (TERRAIN_GROUP, PILLAR_GROUP), cache.depth, static=True
        )
        self._ground_casters[n] = caster
      origins = torch.cat([xy_w, torch.full_like(xy_w[..., :1], z_top)], dim=-1)
      dirs = torch.zeros_like(origins)
      dirs[..., 2] = -1.0
      dist, geomid = caster.cast(origins, dirs)  # -1, -1 on a miss
    hit = dist >= 0
    top = torch.where(hit, z_top - dist, torch.full_like(dist, math.nan))
    return top, hit & (self._geom_group[geomid.clamp(min=0)] == PILLAR_GROUP)

  def cast_ground_on_warp(self, on: bool = True) -> None:
    """Cast the obstacles' ground through MuJoCo Warp's rays on the C backend too
    (``focusnav bench backend`` compares the two paths in one env); ``on=False``
    goes back to the backend's own static world."""
    self._ground_world_asked, self._ground_world = on, None

  def _cpu_ground(self):
    """The C backend's ``StaticWorld`` of the terrain and pillars (Embree, pillars
    within ``CURVED_TOLERANCE`` of their surface), or None: MuJoCo Warp's rays."""
    if not self._ground_world_asked:
      self._ground_world_asked = True
      offer = getattr(self._env.sim, "static_world", None)
      if offer is not None:
        groups = (TERRAIN_GROUP, PILLAR_GROUP)
        self._ground_world = offer(groups, "the moving obstacles' ground")
    return self._ground_world

  def set_goal(self, env_ids: torch.Tensor, goal_xy: torch.Tensor) -> None:
    """Put the goal of envs ``env_ids`` at world ``goal_xy`` [K, 2] (scripted episodes,
    perception frames): the distances of the metrics and the time budget follow it
    (T_max from ``start_w``, ``start_yaw`` and the episode's v; the time already
    spent is kept)."""
    start = self.start_w[env_ids]
    self.goal_w[env_ids, :2] = goal_xy
    d0 = (goal_xy - start[:, :2]).norm(dim=-1).clamp(min=1e-3)
    self.distance0[env_ids] = d0
    self.last_distance[env_ids] = d0
    self._plan_tile(env_ids)
    self._set_budget(env_ids, keep_elapsed=True)
    self._update_command(None)

  def _tile_cells(self) -> tuple[torch.Tensor, int]:
    """[M, M, 2] cell centres of the metric grid relative to a tile's centre, and M."""
    if self._metric_grid is None:
      cell = self.cfg.metric_cell
      m = int(round(2 * self.cfg.tile_half / cell))
      c = (torch.arange(m, device=self.device) + 0.5) * cell - self.cfg.tile_half
      gx, gy = torch.meshgrid(c, c, indexing="ij")
      self._metric_grid = (torch.stack([gx, gy], dim=-1), m)
    return self._metric_grid

  def _plan_tile(self, env_ids: torch.Tensor) -> None:
    """Geodesic distance to the goal over each env's tile and ``geodesic0``.

    Planned on the static world (terrain, pillars, gaps and void, sampled from the
    static surface cache, dilated by the robot's ``clearance``); moving obstacles are
    transient and left out. This is the "planned travel distance" of the traverse rate.
    """
    from focusnav.planning import dilate, geodesic_distance, wide_regions
    from focusnav.tasks.nav.mdp.observations import gap_cells

    cfg = self.cfg
    offsets, m = self._tile_cells()
    if self._field is None:
      self._field = torch.full((self.num_envs, m, m), math.inf, device=self.device)
    centre = self._env.scene.env_origins[env_ids, :2]
    self.tile_center_w[env_ids] = centre
    xy = centre[:, None, None, :] + offsets  # [K, M, M, 2] world
    top, obstacle = self._static_surface(xy)
    gap = gap_cells(
      top, obstacle, cfg.gap_depth, max(1, round(cfg.gap_radius / cfg.metric_cell))
    )
    # Obstacles, void and the gaps too wide to step over block the path; a narrow
    # trench is crossed (I_t still marks it).
    wide_gap = wide_regions(gap, cfg.step_over / cfg.metric_cell)
    stop = torch.isnan(top) | obstacle | wide_gap
    blocked = dilate(stop, cfg.clearance / cfg.metric_cell)
    goal = self._tile_cell(env_ids, self.goal_w[env_ids, :2])
    rows = torch.arange(len(env_ids), device=self.device)
    blocked[rows, goal[:, 0], goal[:, 1]] = False
    self._field[env_ids] = geodesic_distance(blocked, goal, cfg.metric_cell)
    geo0 = self._geodesic_to_goal(env_ids, self.start_w[env_ids, :2], fallback=False)
    self.has_path[env_ids] = torch.isfinite(geo0)
    self.geodesic0[env_ids] = torch.where(
      torch.isfinite(geo0), geo0, self.distance0[env_ids]
    ).clamp(min=1e-3)

  def geodesic_field(self, env_ids: torch.Tensor) -> torch.Tensor:
    """[K, M, M] geodesic distance to the episode's goal over each env's tile [m] (row
    = x, column = y; ``focusnav.planning.geodesic.distance_from_field``)."""
    assert self._field is not None, "no episode has started"
    return self._field[env_ids]

  def _tile_cell(self, env_ids: torch.Tensor, xy_w: torch.Tensor) -> torch.Tensor:
    """[K, 2] long (row, col) of world points [K, 2] on their env's metric grid."""
    _, m = self._tile_cells()
    rel = xy_w - self.tile_center_w[env_ids] + self.cfg.tile_half
    return (rel / self.cfg.metric_cell).floor().long().clamp(0, m - 1)

  def _geodesic_to_goal(
    self, env_ids: torch.Tensor, xy_w: torch.Tensor, fallback: bool = True
  ) -> torch.Tensor:
    """[K] geodesic distance from world points [K, 2] to their env's goal [m]: the
    smallest (distance of a nearby cell + straight line to its centre) over the cells
    within the robot's clearance of the point (which itself may be blocked); where
    no cell nearby reaches the goal, the straight-line distance (``fallback``) or
    inf."""
    from focusnav.planning.geodesic import distance_from_field

    assert self._field is not None
    centre = self.tile_center_w[env_ids]
    return distance_from_field(
      self._field[env_ids],
      xy_w - centre,
      self.goal_w[env_ids, :2] - centre,
      self.cfg.tile_half,
      self.cfg.metric_cell,
      self.cfg.clearance,
      fallback,
    )

  def crowd_size(self, env_ids: torch.Tensor) -> torch.Tensor:
    """[K] people on the tiles of envs ``env_ids`` (0 off crowd tiles)."""
    if self._tile_crowd is None:
      terrain = self._env.scene.terrain
      patches = terrain.flat_patches.get(CROWD_PATCHES) if terrain else None
      if patches is None or terrain.terrain_origins is None:
        self._tile_crowd = torch.zeros(1, 1, dtype=torch.long, device=self.device)
      else:  # patch slots a tile left unused hold its spawn origin
        away = (patches[..., :2] - terrain.terrain_origins[:, :, None, :2]).norm(dim=-1)
        self._tile_crowd = (away > 0.5).sum(dim=-1)  # [rows, cols]
    if self._tile_crowd.numel() == 1:
      return self._tile_crowd.view(1).expand(len(env_ids))
    terrain = self._env.scene.terrain
    return self._tile_crowd[
      terrain.terrain_levels[env_ids], terrain.terrain_types[env_ids]
    ]

  def _resample_obstacles(self, env_ids, start, goal_xy, center) -> None:
    people = self.crowd_size(env_ids)
    crowd = people > 0
    rank = 0
    for name in self.cfg.obstacle_names:
      obstacle = self._env.scene[name]
      is_person = name in self.cfg.crowd_names
      a, b = sample_segments(
        start[:, :2],
        goal_xy,
        center,
        self.cfg.tile_half,
        obstacle.cfg.radius,
        cross_prob=self.cfg.crowd_cross_prob
        if is_person
        else self.cfg.obstacle_cross_prob,
      )
      speed = torch.empty(len(env_ids), device=self.device).uniform_(
        *obstacle.cfg.speed_range
      )
      # The bottom stands on the ground under it (``obstacle.surface``); this is the
      # height where no ground is found.
      obstacle.set_trajectory(env_ids, a, b, speed, start[:, 2] - 1.0)
      if is_person:
        idle = people <= rank
        rank += 1
      else:
        idle = crowd
      if bool(idle.any()):
        obstacle.park(env_ids[idle])

  # --- metrics ---------------------------------------------------------------

  def _update_metrics(self) -> None:
    """Unused: metrics accumulate in ``_accumulate``, called from ``compute``."""

  def _accumulate(
    self,
    mask: torch.Tensor,
    can_arrive: torch.Tensor | None = None,
    state: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None,
  ) -> None:
    """Add this step's state to the episode metrics of envs in ``mask`` [B] bool
    (with ``end_at_arrival``, not of envs that arrived at an earlier step); only
    envs in ``can_arrive`` [B] (default ``mask``) may count it as an arrival.
    ``state``: (base xy [B, 2] world, projected gravity [B, 3] and angular velocity
    [B, 3] in the base frame), default the robot's data."""
    if self.cfg.end_at_arrival:
      mask = mask & ~self.reached
    arrive = mask if can_arrive is None else mask & can_arrive
    if state is None:
      data = self.robot.data
      state = (
        data.root_link_pos_w[:, :2],
        data.projected_gravity_b,
        data.root_link_ang_vel_b,
      )
    xy, gravity_b, ang_vel_b = state
    dist = (self.goal_w[:, :2] - xy).norm(dim=-1)
    self.last_distance = torch.where(mask, dist, self.last_distance)
    self.last_xy = torch.where(mask.unsqueeze(-1), xy, self.last_xy)
    self.reached |= arrive & (dist < self.cfg.success_radius)
    k = self.cfg.stability_k or ()
    s_m = stability_metric(gravity_b, ang_vel_b, *k)
    self._stability_sum += torch.where(mask, s_m, torch.zeros_like(s_m))
    self._steps += mask.float()
    colliding = obstacle_contact(self._env, self.cfg.collision_sensor_names) & mask
    self._collision_events += (colliding & ~self._colliding).float()
    self._colliding = torch.where(mask, colliding, self._colliding)

  def _accumulate_motion(self, mask: torch.Tensor, dt) -> None:
    """Add this step to the motion diagnostics (``MOTION_KEYS``) of envs in ``mask``
    [B] over a step of ``dt`` [s] (scalar or [B]; with ``end_at_arrival``, until
    arrival): a robot slower than
    ``SLOW_SPEED`` turns in place (yaw rate above ``TURNING_RATE``), waits (a
    moving obstacle's footprint within ``NEAR_MOVER``) or stalls (neither)."""
    if self.cfg.end_at_arrival:
      mask = mask & ~self.reached
    data = self.robot.data
    speed = data.root_link_lin_vel_w[:, :2].norm(dim=-1)
    slow = speed < SLOW_SPEED
    turning = slow & (data.root_link_ang_vel_w[:, 2].abs() > TURNING_RATE)
    near = torch.zeros_like(slow)
    xy = data.root_link_pos_w[:, :2]
    for name in self.cfg.obstacle_names:
      obstacle = self._env.scene[name]
      active = obstacle.ground_z > -10.0  # parked ones sit far below the world
      gap = (obstacle.pos_w[:, :2] - xy).norm(dim=-1) - obstacle.cfg.radius
      near |= active & (gap < NEAR_MOVER)
    waiting = slow & ~turning & near
    stalled = slow & ~turning & ~near
    dt = torch.as_tensor(dt, device=self.device, dtype=speed.dtype).expand_as(speed)
    step = torch.stack([turning, waiting, stalled], dim=-1).to(speed.dtype)
    step = torch.cat([step, speed[:, None]], dim=-1) * dt[:, None]
    self._motion += torch.where(mask[:, None], step, torch.zeros_like(step))

  def observe_terminal(self, env_ids: torch.Tensor) -> None:
    """Add the terminal state of envs ``env_ids`` [K], about to be reset, to their
    episode metrics (``GoalTerminalState``, mjlab's pre-reset hook): mjlab resets a
    finished env before commands update, so without it an arrival at the last step
    (the state at T_max) would not count, nor would a fall's last state."""
    if len(env_ids) == 0:
      return
    # The state from qpos / qvel: the derived quantities (body positions, velocities)
    # are one physics substep old here, before the step's closing forward().
    robot = self.robot
    pose = root_pose_from_qpos(robot)
    xy, quat = pose[:, :2], pose[:, 3:7]
    ang_vel_b = robot.data.data.qvel[:, robot.indexing.free_joint_v_adr][:, 3:6]
    down = torch.tensor([0.0, 0.0, -1.0], device=self.device).expand(len(quat), 3)
    gravity_b = quat_apply_inverse(quat, down)
    mask = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
    mask[env_ids] = True
    # A NaN state (the simulator's failure) says nothing: not added.
    mask &= torch.isfinite(pose).all(dim=-1) & torch.isfinite(ang_vel_b).all(dim=-1)
    # A failure's last state (a fall, an illegal contact) counts, but not as an arrival.
    failing = self._env.termination_manager.terminated
    self._accumulate(mask, can_arrive=mask & ~failing, state=(xy, gravity_b, ang_vel_b))

  def reset(self, env_ids: torch.Tensor | slice | None) -> dict[str, float]:
    assert isinstance(env_ids, torch.Tensor)
    # Every env that stepped ran an episode, one that ended on its first step too
    # (a spawn blow-up, an illegal contact): it is recorded, as a failure.
    stepped = self._env.episode_length_buf[env_ids] > 0
    ran = env_ids[stepped & self._started[env_ids]]
    if len(ran) > 0:
      self._finish_episodes(ran)
    self.reached[env_ids] = False
    self._steps[env_ids] = 0
    self._stability_sum[env_ids] = 0
    self._collision_events[env_ids] = 0
    self._colliding[env_ids] = False
    self._motion[env_ids] = 0
    return super().reset(env_ids)

  def _finish_episodes(self, ids: torch.Tensor) -> None:
    failed = self._env.termination_manager.terminated[ids]
    reached = self.reached[ids]
    if self.cfg.end_at_arrival:  # what happens after arrival does not count
      failed = failed & ~reached
    success = reached & ~failed
    remaining = self._geodesic_to_goal(ids, self.last_xy[ids])
    progress = (1.0 - remaining / self.geodesic0[ids]).clamp(0.0, 1.0)
    traverse = torch.where(success, torch.ones_like(progress), progress)
    # The episode's env steps (the terminal one included: ``observe_terminal`` adds
    # its state); an episode final at arrival lasted up to its arrival step.
    steps = self._env.episode_length_buf[ids].to(self._steps.dtype)
    if self.cfg.end_at_arrival:
      steps = torch.where(reached, self._steps[ids], steps)
    duration = steps.clamp(min=1) * self._env.step_dt
    collision = 100.0 * self._collision_events[ids] / duration
    stability = self._stability_sum[ids] / self._steps[ids].clamp(min=1)
    values = {
      "success": success.float(),
      "success_collision_free": (success & (self._collision_events[ids] == 0)).float(),
      "traverse_rate": traverse,
      "collision_frequency": collision,
      "stability": stability,
    }
    for key, v in values.items():
      self.metrics[key][ids] = v
    if not self.cfg.record_episodes:
      return
    rows = torch.stack(
      [
        *values.values(),
        ids.to(duration.dtype),
        duration,
        self._collision_events[ids],
        self.t_max[ids],
        self.distance0[ids],
        self.geodesic0[ids],
        failed.float(),
        self.last_xy[ids, 0],
        self.last_xy[ids, 1],
        *self._motion[ids].unbind(-1),
      ],
      dim=-1,
    ).tolist()
    keys = [
      *values,
      "env",
      *("duration_s", "collisions", "t_max_s", "distance0_m", "geodesic0_m", "failed"),
      "end_x",
      "end_y",
      *MOTION_KEYS,
    ]
    for row in rows:
      record = dict(zip(keys, row, strict=True))
      record["env"] = int(record["env"])
      record["end_xy"] = [round(record.pop("end_x"), 4), round(record.pop("end_y"), 4)]
      self.episode_log.append(record)
    del self.episode_log[: -self.cfg.episode_log_size]
