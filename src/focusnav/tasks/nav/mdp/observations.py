"""Privileged observations: elevation map I_e and traversability map I_t (§III-B/C)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
import torch.nn.functional as F

if TYPE_CHECKING:
  from mjlab.envs import ManagerBasedRlEnv


def _grid(sensor, shape: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
  """Hit heights [B, H, W] (NaN on a miss) and the sensor frame z [B, 1, 1]."""
  data = sensor.data
  hit_z = torch.where(
    data.distances >= 0,
    data.hit_pos_w[..., 2],
    torch.full_like(data.distances, torch.nan),
  )
  return hit_z.view(-1, *shape), data.pos_w[:, 2].view(-1, 1, 1)


def elevation_and_traversability(
  terrain_z: torch.Tensor,
  full_z: torch.Tensor,
  base_z: torch.Tensor,
  obstacle_height: float = 0.15,
  gap_depth: float = 0.5,
  gap_radius_cells: int = 3,
  elevation_clip: tuple[float, float] = (-2.0, 1.5),
) -> tuple[torch.Tensor, torch.Tensor]:
  """Build I_e and I_t from two vertical ray grids.

  Args:
    terrain_z: [B, H, W] ground height per cell (rays that see terrain only), NaN if
      no ground under the cell.
    full_z: [B, H, W] top height per cell (rays that also see static and moving
      obstacles), NaN on a miss.
    base_z: [B, 1, 1] robot base height, world frame.
    obstacle_height: A cell whose top is this much above its ground holds an obstacle.
    gap_depth: Ground this much lower than the highest ground within
      ``gap_radius_cells`` is a gap.
    gap_radius_cells: Half window of the gap test, in cells.
    elevation_clip: Range of the elevation relative to the base [m].

  Returns:
    I_e [B, H, W]: top height relative to the base [m] (clipped; missing = low clip).
    I_t [B, H, W]: 1.0 traversable, 0.0 non-traversable (obstacle, gap or void).
  """
  void = torch.isnan(terrain_z)
  ground = torch.where(void, torch.full_like(terrain_z, -1e3), terrain_z)
  top = torch.where(torch.isnan(full_z), ground, full_z)
  obstacle = (top - ground) > obstacle_height
  k = 2 * gap_radius_cells + 1
  local_max = F.max_pool2d(ground.unsqueeze(1), k, stride=1, padding=gap_radius_cells)
  gap = (local_max.squeeze(1) - ground) > gap_depth
  traversable = ~(void | obstacle | gap)
  elevation = (top - base_z).clamp(*elevation_clip)
  return elevation, traversable.float()


def privileged_maps(
  env: ManagerBasedRlEnv,
  terrain_sensor: str,
  full_sensor: str,
  shape: tuple[int, int],
  obstacle_height: float = 0.15,
  gap_depth: float = 0.5,
  gap_radius_cells: int = 3,
) -> torch.Tensor:
  """[B, 2, H, W] stacked (I_e, I_t), robot-centred and yaw-aligned.

  Channel 0 is the elevation relative to the pelvis [m]; channel 1 the
  traversability (1 = traversable). Cell (i, j) is at x = x_min + (i + 0.5) res
  forward, y = y_min + (j + 0.5) res left (see ``MapGridPatternCfg``).
  """
  terrain_z, base_z = _grid(env.scene[terrain_sensor], shape)
  full_z, _ = _grid(env.scene[full_sensor], shape)
  ie, it = elevation_and_traversability(
    terrain_z, full_z, base_z, obstacle_height, gap_depth, gap_radius_cells
  )
  return torch.stack([ie, it], dim=1)


def goal_command(env: ManagerBasedRlEnv, command_name: str) -> torch.Tensor:
  """[B, 4] c_t = [p_x, p_y, e_yaw, t_remaining]."""
  return env.command_manager.get_command(command_name)
