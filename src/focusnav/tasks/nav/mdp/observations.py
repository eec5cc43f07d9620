"""Observations: the privileged maps I_e, I_t (§III-B/C), the student's fused point
cloud (§IV-A) and the ground truth of the auxiliary losses."""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
import torch.nn.functional as F

from focusnav.models.config import BevGridCfg
from focusnav.terrains.geom_groups import OBSTACLE_GROUPS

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
  ground = torch.where(void | obstacle, torch.full_like(top_z, -1e3), top_z)
  k = 2 * gap_radius_cells + 1
  local_max = F.max_pool2d(ground.unsqueeze(1), k, stride=1, padding=gap_radius_cells)
  gap = ~void & ~obstacle & ((local_max.squeeze(1) - ground) > gap_depth)
  traversable = ~(void | obstacle | gap)
  elevation = torch.where(
    void, torch.full_like(top_z, elevation_clip[0]), top_z - base_z
  )
  return elevation.clamp(*elevation_clip), traversable.float()


class privileged_maps:
  """[B, 2, H, W] stacked (I_e, I_t), robot-centred and yaw-aligned.

  Channel 0 is the elevation relative to the pelvis [m]; channel 1 the
  traversability (1 = traversable). Cell (i, j) is at x = x_min + (i + 0.5) res
  forward, y = y_min + (j + 0.5) res left (see ``MapGridPatternCfg``). Obstacles are
  the geoms in ``OBSTACLE_GROUPS`` (pillars and moving obstacles at their current pose).
  """

  def __init__(self, cfg: ObservationTermCfg, env: ManagerBasedRlEnv) -> None:
    groups = torch.as_tensor(env.sim.mj_model.geom_group, device=env.device)
    self._is_obstacle = torch.isin(
      groups, torch.tensor(OBSTACLE_GROUPS, device=env.device)
    )

  def __call__(
    self,
    env: ManagerBasedRlEnv,
    sensor_name: str,
    shape: tuple[int, int],
    gap_depth: float = 0.5,
    gap_radius_cells: int = 3,
  ) -> torch.Tensor:
    sensor = env.scene[sensor_name]
    data = sensor.data
    ids = sensor.geom_ids
    top = torch.where(
      ids >= 0, data.hit_pos_w[..., 2], torch.full_like(data.distances, torch.nan)
    )
    obstacle = (ids >= 0) & self._is_obstacle[ids.clamp(min=0)]
    ie, it = elevation_and_traversability(
      top.view(-1, *shape),
      obstacle.view(-1, *shape),
      data.pos_w[:, 2].view(-1, 1, 1),
      gap_depth,
      gap_radius_cells,
    )
    return torch.stack([ie, it], dim=1)


# --- student and ground-truth terms ---------------------------------------------------

CLOUD_CHANNELS = ("x", "y", "z", "valid", "source")
"""Channels of the ``fused_point_cloud`` term."""


def fused_point_cloud(
  env: ManagerBasedRlEnv,
  lidar_name: str,
  depth_name: str,
  grid: BevGridCfg,
  lidar_max_points: int,
) -> torch.Tensor:
  """P_LC (eq. 5, §IV-A.2) as [B, P, 5]: (x, y, z) in the yaw frame with z relative to
  the base [m], valid (1/0) and source (0 LiDAR, 1 depth); P = lidar_max_points + H*W.
  """
  from focusnav.sensors.point_cloud import fuse_point_cloud
  from focusnav.sensors.student_sensors import depth_points_w

  lidar = env.scene[lidar_name].data
  depth_w, depth_ok = depth_points_w(env.scene[depth_name].data)
  robot = env.scene["robot"].data
  quat = robot.root_link_quat_w
  yaw = torch.atan2(
    2 * (quat[:, 0] * quat[:, 3] + quat[:, 1] * quat[:, 2]),
    1 - 2 * (quat[:, 2] ** 2 + quat[:, 3] ** 2),
  )
  cloud = fuse_point_cloud(
    lidar.cloud_w,
    lidar.cloud_valid,
    depth_w,
    depth_ok,
    robot.root_link_pos_w,
    yaw,
    grid,
    lidar_max_points,
  )
  return torch.cat(
    [
      cloud.points,
      cloud.mask.unsqueeze(-1).float(),
      cloud.source.unsqueeze(-1).float(),
    ],
    dim=-1,
  )


class traversability_map(privileged_maps):
  """[B, H, W] I_t alone, the target of L_t (eq. 7)."""

  def __call__(self, env: ManagerBasedRlEnv, **params) -> torch.Tensor:
    return super().__call__(env, **params)[:, 1]


def stability(env: ManagerBasedRlEnv) -> torch.Tensor:
  """[B, 1] S_m (eq. 13) of the current state, the label of L_g (eq. 14)."""
  from focusnav.stability import stability_metric

  data = env.scene["robot"].data
  return stability_metric(data.projected_gravity_b, data.root_link_ang_vel_b).unsqueeze(
    -1
  )
