"""Observations: the privileged maps I_e, I_t (§III-B/C), the student's fused point
cloud (§IV-A) and the ground truth of the auxiliary losses."""

from __future__ import annotations

import math
import weakref
from typing import TYPE_CHECKING

import torch
import torch.nn.functional as F

from focusnav.geom_groups import OBSTACLE_GROUPS

if TYPE_CHECKING:
  from mjlab.envs import ManagerBasedRlEnv
  from mjlab.managers.observation_manager import ObservationTermCfg


def elevation_and_traversability(
  top_z: torch.Tensor,
  obstacle: torch.Tensor,
  base_z: torch.Tensor,
  gap_depth: float = 0.5,
  gap_radius_cells: int = 3,
  elevation_clip: tuple[float, float] = (-2.0, 1.5),
) -> tuple[torch.Tensor, torch.Tensor]:
  """Build I_e and I_t from one vertical ray grid.

  Args:
    top_z: [B, H, W] height of the first surface under each cell centre (ground or
      obstacle top), world frame [m]; NaN where nothing was hit (void).
    obstacle: [B, H, W] True where that surface belongs to an obstacle.
    base_z: [B, 1, 1] robot base height, world frame [m].
    gap_depth: Ground this much lower than the highest ground within
      ``gap_radius_cells`` is a gap [m]. Obstacle tops are not ground here.
    gap_radius_cells: Half window of the gap test, in cells.
    elevation_clip: Range of the elevation relative to the base [m].

  Returns:
    I_e [B, H, W]: surface height relative to the base [m] (clipped; void = low clip).
    I_t [B, H, W]: 1.0 traversable, 0.0 non-traversable (obstacle, gap or void).
  """
  void = torch.isnan(top_z)
  gap = gap_cells(top_z, obstacle, gap_depth, gap_radius_cells)
  traversable = ~(void | obstacle | gap)
  elevation = torch.where(
    void, torch.full_like(top_z, elevation_clip[0]), top_z - base_z
  )
  return elevation.clamp(*elevation_clip), traversable.float()


def gap_cells(
  top_z: torch.Tensor, obstacle: torch.Tensor, gap_depth: float, radius_cells: int
) -> torch.Tensor:
  """[B, H, W] bool: ground at least ``gap_depth`` lower than the highest ground
  within ``radius_cells`` (obstacle tops are not ground; void is not a gap)."""
  void = torch.isnan(top_z)
  ground = torch.where(void | obstacle, torch.full_like(top_z, -1e3), top_z)
  local_max = window_max(ground, radius_cells)
  return ~void & ~obstacle & ((local_max - ground) > gap_depth)


def window_max(x: torch.Tensor, radius: int) -> torch.Tensor:
  """Max over the (2 radius + 1)^2 window around each cell of [B, H, W] (cells outside
  the grid ignored): ``max_pool2d`` with stride 1, as two passes of shifted maxima
  (faster than ``max_pool2d`` on CPU for these sizes)."""
  h, w = x.shape[-2:]
  padded = F.pad(x, (radius, radius, radius, radius), value=-math.inf)
  rows = padded[..., :h, :]
  for k in range(1, 2 * radius + 1):
    rows = torch.maximum(rows, padded[..., k : k + h, :])
  out = rows[..., :w]
  for k in range(1, 2 * radius + 1):
    out = torch.maximum(out, rows[..., k : k + w])
  return out


_SURFACE_CACHES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _surface_cache(sim, resolution: float):
  """One ``StaticSurfaceCache`` per simulation, shared by every map term (and by
  later simulations of the same static world: ``StaticSurfaceCache.of``)."""
  from focusnav.sensors.static_map import StaticSurfaceCache

  cache = _SURFACE_CACHES.get(sim)
  if cache is None or cache.resolution != resolution:
    cache = StaticSurfaceCache.of(sim, resolution)
    _SURFACE_CACHES[sim] = cache
  return cache


def base_yaw(quat: torch.Tensor) -> torch.Tensor:
  """[B] yaw [rad] of base orientations [B, 4] (w, x, y, z)."""
  return torch.atan2(
    2 * (quat[:, 0] * quat[:, 3] + quat[:, 1] * quat[:, 2]),
    1 - 2 * (quat[:, 2] ** 2 + quat[:, 3] ** 2),
  )


def subcell_offsets(k: int, cell: float) -> torch.Tensor:
  """[k * k, 2] offsets of a k x k lattice of points inside a cell of side ``cell``
  from its centre, in the cell's own frame: ((i + 0.5) / k - 0.5) x cell."""
  u = (torch.arange(k, dtype=torch.float32) + 0.5) / k - 0.5
  gx, gy = torch.meshgrid(u, u, indexing="ij")
  return torch.stack([gx.reshape(-1), gy.reshape(-1)], dim=-1) * cell


def footprint_covers(
  rel: torch.Tensor,
  half: torch.Tensor,
  cylinder: torch.Tensor,
  offsets: torch.Tensor | None = None,
) -> torch.Tensor:
  """Whether a footprint covers a cell: [...] bool.

  Args:
    rel: [..., 2] the cell's centre less the footprint's centre, world frame [m].
    half: [..., 2] the footprint's half extents (a disc's radius twice) [m],
      broadcastable to ``rel``.
    cylinder: [...] bool, a disc (else an axis-aligned box: the obstacles do not
      turn), broadcastable.
    offsets: [..., K, 2] sub-cell points from the cell's centre, world frame
      (``subcell_offsets`` rotated by the yaw): covered when any of them is inside;
      None: when the centre is.
  """
  if offsets is None:
    disc = rel.square().sum(-1) <= half[..., 0] ** 2
    box = (rel.abs() <= half).all(-1)
  else:
    pts = rel[..., None, :] + offsets
    disc = (pts.square().sum(-1) <= half[..., None, 0] ** 2).any(-1)
    box = (pts.abs() <= half[..., None, :]).all(-1).any(-1)
  return torch.where(cylinder, disc, box)


def _rotated_offsets(
  off: torch.Tensor, c: torch.Tensor, s: torch.Tensor
) -> torch.Tensor:
  """Yaw-frame offsets [K, 2] in the world frame of each env: [B, K, 2]."""
  off = off.to(c.device)
  c, s = c.view(-1, 1), s.view(-1, 1)
  return torch.stack(
    [c * off[:, 0] - s * off[:, 1], s * off[:, 0] + c * off[:, 1]], dim=-1
  )


def _any_obstacle(cache, xy, offsets, top, obstacle):
  """A cell whose K sub-cell points (``offsets`` [B, K, 2], world) land on a static
  obstacle anywhere is an obstacle, topped at the highest of those points' obstacle
  tops; other cells keep their centre's surface (gaps and void as before)."""
  b, h, w, _ = xy.shape
  pts = xy.view(b, h * w, 1, 2) + offsets[:, None]  # [B, H*W, K, 2]
  sub_top, sub_obs = cache.sample(pts)
  hit = sub_obs.any(-1).view(b, h, w)
  ob_top = torch.where(sub_obs, sub_top, torch.full_like(sub_top, -math.inf))
  ob_top = ob_top.amax(-1).view(b, h, w)
  new = hit & ~obstacle
  top = torch.where(new, ob_top, top)
  return top, obstacle | hit


class _MapMemo:
  """The last maps computed on a simulation and the state they were computed from.

  The maps are a function of the robot's root pose and the moving obstacles' positions
  (the static world is fixed), so a second map term on the same state, such as the
  student task's ``ground_truth`` traversability next to the teacher's ``maps``,
  reuses the first's result instead of computing it again.
  """

  def __init__(self) -> None:
    self.key: tuple | None = None
    self.state: list[torch.Tensor] = []
    self.maps: torch.Tensor | None = None

  def get(self, key: tuple, state: list[torch.Tensor]) -> torch.Tensor | None:
    if self.key != key or len(state) != len(self.state):
      return None
    if all(torch.equal(a, b) for a, b in zip(state, self.state, strict=True)):
      return self.maps
    return None

  def put(self, key: tuple, state: list[torch.Tensor], maps: torch.Tensor) -> None:
    self.key, self.state, self.maps = key, [t.clone() for t in state], maps


_MAP_MEMOS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


class privileged_maps:
  """[B, 2, H, W] stacked (I_e, I_t), robot-centred and yaw-aligned, on the env's grid
  (``env.cfg.grid``, ``focusnav.grid``).

  Channel 0 is the elevation relative to the pelvis [m]; channel 1 the
  traversability (1 = traversable). Cell (i, j) is at x = x_min + (i + 0.5) res
  forward, y = y_min + (j + 0.5) res left. Obstacles are the geoms in
  ``OBSTACLE_GROUPS`` (pillars and moving obstacles at their current pose).

  ``source="cache"`` (default) samples the first static surface under each cell centre
  from a ``StaticSurfaceCache`` and adds the moving obstacles (``obstacle_names``) at
  their current pose: the disc or box footprint, topped at its height, wherever it is
  above the ground. ``source="rays"`` casts one vertical ray per cell every step
  (``sensor_name``, a ``MapRayCastSensor`` with the grid's pattern); the two agree
  (``tests/test_env.py``), the cache is cheaper. With the cache, every map term of a
  simulation shares one computation per state (``_MapMemo``).
  """

  def __init__(self, cfg: ObservationTermCfg, env: ManagerBasedRlEnv) -> None:
    groups = torch.as_tensor(env.sim.mj_model.geom_group, device=env.device)
    self._is_obstacle = torch.isin(
      groups, torch.tensor(OBSTACLE_GROUPS, device=env.device)
    )
    self._cache = None
    self._centres = None
    self._shapes = None

  def _surface_from_rays(self, env, sensor_name, shape):
    sensor = env.scene[sensor_name]
    data = sensor.data
    ids = sensor.geom_ids
    top = torch.where(
      ids >= 0, data.hit_pos_w[..., 2], torch.full_like(data.distances, torch.nan)
    )
    obstacle = (ids >= 0) & self._is_obstacle[ids.clamp(min=0)]
    return top.view(-1, *shape), obstacle.view(-1, *shape), data.pos_w[:, 2]

  def _surface_from_cache(self, env, grid, obstacle_names, resolution, supersample=1):
    if self._cache is None:
      self._cache = _surface_cache(env.sim, resolution)
      self._centres = grid.cell_centers(env.device)  # [H, W, 2] yaw frame
    robot = env.scene["robot"].data
    pos = robot.root_link_pos_w
    yaw = base_yaw(robot.root_link_quat_w)
    c, s = yaw.cos()[:, None, None], yaw.sin()[:, None, None]
    cx, cy = self._centres[..., 0], self._centres[..., 1]
    xy = torch.stack(
      [
        pos[:, None, None, 0] + c * cx - s * cy,
        pos[:, None, None, 1] + s * cx + c * cy,
      ],
      dim=-1,
    )  # [B, H, W, 2] world
    top, obstacle = self._cache.sample(xy)
    offsets = None
    if supersample > 1:
      offsets = _rotated_offsets(subcell_offsets(supersample, grid.xy_resolution), c, s)
      top, obstacle = _any_obstacle(self._cache, xy, offsets, top, obstacle)
    if obstacle_names:
      top, obstacle = self._draw_obstacles(
        env, obstacle_names, grid, xy, top, obstacle, pos, c, s, offsets
      )
    return top, obstacle, pos[:, 2]

  def _draw_obstacles(
    self, env, names, grid, xy, top, obstacle, pos, c, s, sub_offsets=None
  ):
    """The moving obstacles' footprints, topped at their heights, where above the
    surface: a cell's height becomes the highest of its surface (void = none) and the
    tops of the obstacles covering it, and it is an obstacle if any of those tops is
    above its surface. A footprint covers a cell when it holds the cell's centre, or
    with ``sub_offsets`` [B, K, 2] (world-frame sub-cell offsets) any of its K points.
    Only a window of cells around each obstacle is tested (the footprint fits in
    it), all obstacles at once; ``top`` and ``obstacle`` [B, H, W] are updated in
    place and returned."""
    b, h, w = top.shape
    res = grid.xy_resolution
    dev = top.device
    obs = [env.scene[name] for name in names]
    if self._shapes is None:  # per obstacle: cylinder?, half extents x, y, height
      cyl, half, reach = [], [], 0.0
      for o in obs:
        size = o.cfg.size
        cyl.append(o.cfg.shape == "cylinder")
        half.append((size[0], size[0]) if cyl[-1] else (size[0], size[1]))
        reach = max(reach, size[0] if cyl[-1] else math.hypot(size[0], size[1]))
      k = math.ceil(reach / res) + 1
      offsets = torch.arange(-k, k + 1, device=dev)
      di, dj = torch.meshgrid(offsets, offsets, indexing="ij")
      self._shapes = (
        torch.tensor(cyl, device=dev)[None, :, None],  # [1, O, 1]
        torch.tensor(half, device=dev)[None, :, None, :],  # [1, O, 1, 2]
        torch.tensor([2 * o.cfg.size[-1] for o in obs], device=dev)[None, :],
        di.reshape(1, 1, -1),  # [1, 1, M]
        dj.reshape(1, 1, -1),
      )
    cyl, half, height, di, dj = self._shapes
    ob_pos = torch.stack([o.pos_w for o in obs], dim=1)  # [B, O, 3] world
    d = ob_pos[..., :2] - pos[:, None, :2]
    c, s = c.view(b, 1), s.view(b, 1)
    u = c * d[..., 0] + s * d[..., 1]  # [B, O] obstacle centres, yaw frame [m]
    v = -s * d[..., 0] + c * d[..., 1]
    i = torch.floor((u - grid.x_range[0]) / res).long()[..., None] + di
    j = torch.floor((v - grid.y_range[0]) / res).long()[..., None] + dj
    valid = (i >= 0) & (i < h) & (j >= 0) & (j < w)  # [B, O, M]
    flat = (i * w + j).clamp(0, h * w - 1)
    cell = torch.gather(
      xy.reshape(b, -1, 2), 1, flat.reshape(b, -1, 1).expand(-1, -1, 2)
    ).view(*valid.shape, 2)
    rel = cell - ob_pos[:, :, None, :2]  # [B, O, M, 2]
    sub = None if sub_offsets is None else sub_offsets[:, None, None]  # [B,1,1,K,2]
    keep = footprint_covers(rel, half, cyl, sub) & valid
    # The covered cells, as indices into the flattened [B * H * W] maps.
    g = (torch.arange(b, device=dev).view(b, 1, 1) * (h * w) + flat)[keep]
    ob_top = (ob_pos[..., 2] + height)[..., None].expand(keep.shape)[keep]
    top_1, obstacle_1 = top.view(-1), obstacle.view(-1)  # in place on the maps
    sub = top_1[g]  # the surface under each covered cell
    above = (ob_top > sub) | torch.isnan(sub)
    # Highest of surface and covering tops per cell. A void cell (NaN) is above for
    # every obstacle covering it, so every candidate is finite.
    top_1.scatter_reduce_(
      0, g, torch.where(above, ob_top, sub), "amax", include_self=False
    )
    obstacle_1[g[above]] = True
    return top, obstacle

  def __call__(
    self,
    env: ManagerBasedRlEnv,
    sensor_name: str = "",
    gap_depth: float = 0.5,
    gap_radius_cells: int = 3,
    source: str = "cache",
    obstacle_names: tuple[str, ...] = (),
    resolution: float = 0.05,
    supersample: int = 1,
  ) -> torch.Tensor:
    grid = env.cfg.grid
    if supersample > 1 and source != "cache":
      raise ValueError("supersampled maps need source='cache'")
    if source == "rays":
      top, obstacle, base_z = self._surface_from_rays(env, sensor_name, grid.map_shape)
      return self._maps(top, obstacle, base_z, gap_depth, gap_radius_cells)
    if source != "cache":
      raise ValueError(f"map source must be 'cache' or 'rays', got {source!r}")
    robot = env.scene["robot"].data
    state = [robot.root_link_pos_w, robot.root_link_quat_w]
    state += [env.scene[name].pos_w for name in obstacle_names]
    key = (gap_depth, gap_radius_cells, tuple(obstacle_names), resolution, supersample)
    memo = _MAP_MEMOS.setdefault(env.sim, _MapMemo())
    maps = memo.get(key, state)
    if maps is None:
      top, obstacle, base_z = self._surface_from_cache(
        env, grid, obstacle_names, resolution, supersample
      )
      maps = self._maps(top, obstacle, base_z, gap_depth, gap_radius_cells)
      memo.put(key, state, maps)
    return maps

  @staticmethod
  def _maps(top, obstacle, base_z, gap_depth, gap_radius_cells) -> torch.Tensor:
    ie, it = elevation_and_traversability(
      top, obstacle, base_z.view(-1, 1, 1), gap_depth, gap_radius_cells
    )
    return torch.stack([ie, it], dim=1)


# --- student and ground-truth terms ---------------------------------------------------


def fused_point_cloud(
  env: ManagerBasedRlEnv,
  lidar_name: str,
  depth_name: str,
  lidar_max_points: int,
) -> torch.Tensor:
  """P_LC (eq. 5, §IV-A.2) as [B, P, 5] in the ``focusnav.cloud_layout`` channels:
  (x, y, z) in the yaw frame with z relative to the base [m], valid, source; cropped
  to the env's grid; P = lidar_max_points + depth pixels.
  """
  from focusnav.sensors.point_cloud import fuse_point_cloud
  from focusnav.sensors.student_sensors import depth_points_w

  lidar = env.scene[lidar_name].data
  depth_w, depth_ok = depth_points_w(env.scene[depth_name].data)
  robot = env.scene["robot"].data
  cloud = fuse_point_cloud(
    lidar.cloud_w,
    lidar.cloud_valid,
    depth_w,
    depth_ok,
    robot.root_link_pos_w,
    base_yaw(robot.root_link_quat_w),
    env.cfg.grid,
    lidar_max_points,
  )
  return cloud.packed()


class traversability_map(privileged_maps):
  """[B, H, W] I_t alone, the target of L_t (eq. 7)."""

  def __call__(self, env: ManagerBasedRlEnv, **params) -> torch.Tensor:
    return super().__call__(env, **params)[:, 1]


class ground_truth_waypoints(privileged_maps):
  """[B, N, 2] the ground-truth waypoints q_1..q_N of eq. 9, yaw frame [m]: the
  shortest path on I_t (the robot's clearance added, moving obstacles at their
  current pose) from the robot towards the goal of c_t, resampled at equal arc length
  over the first ``horizon`` metres (default the grid's forward reach), q_1 nearest
  the robot (``focusnav.planning.plan_waypoints``)."""

  def __call__(
    self,
    env: ManagerBasedRlEnv,
    command_name: str,
    num_waypoints: int = 5,
    clearance: float = 0.25,
    horizon: float | None = None,
    **params,
  ) -> torch.Tensor:
    from focusnav.planning import plan_waypoints

    traversable = super().__call__(env, **params)[:, 1] > 0.5
    goal = env.command_manager.get_command(command_name)[:, :2]
    plan = plan_waypoints(
      traversable, goal, env.cfg.grid, num_waypoints, horizon, clearance
    )
    return plan.waypoints


def stability(env: ManagerBasedRlEnv) -> torch.Tensor:
  """[B, 1] S_m (eq. 13) of the current state, the label of L_g (eq. 14)."""
  from focusnav.stability import stability_metric

  data = env.scene["robot"].data
  return stability_metric(data.projected_gravity_b, data.root_link_ang_vel_b).unsqueeze(
    -1
  )
