"""Robot-obstacle contact, shared by the collision penalty and the collision metric."""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:
  from mjlab.envs import ManagerBasedRlEnv


def obstacle_contact(
  env: ManagerBasedRlEnv, sensor_names: tuple[str, ...]
) -> torch.Tensor:
  """[B] bool: the robot touches an obstacle seen by any of the contact sensors."""
  contact = torch.zeros(env.num_envs, dtype=torch.bool, device=env.device)
  for name in sensor_names:
    found = env.scene[name].data.found > 0  # [B] or [B, P]
    contact |= found.reshape(env.num_envs, -1).any(dim=-1)
  return contact
