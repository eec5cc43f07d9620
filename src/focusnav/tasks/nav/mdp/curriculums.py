"""Terrain curriculum on navigation outcome."""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:
  from mjlab.envs import ManagerBasedRlEnv


def terrain_levels_nav(
  env: ManagerBasedRlEnv, env_ids: torch.Tensor, command_name: str
) -> dict[str, torch.Tensor]:
  """Promote envs that reached their goal, demote those that covered < half the way."""
  terrain = env.scene.terrain
  term = env.command_manager.get_term(command_name)
  if env.common_step_counter == 0 or terrain is None or terrain.terrain_origins is None:
    return {}
  move_up = term.reached[env_ids]
  progress = 1.0 - term.last_distance[env_ids] / term.distance0[env_ids]
  move_down = (progress < 0.5) & ~move_up
  terrain.update_env_origins(env_ids, move_up, move_down)
  return {"mean_level": terrain.terrain_levels.float().mean()}
