"""Ray pattern for the privileged maps: one vertical ray over every cell of the grid.

An mjlab ``RayCastSensor`` accepts any pattern with ``generate_rays``. This one places
one downward ray over the centre of every cell of a ``BevGridCfg`` (the task binds the
env's grid to it), flattened row-major as i * W + j (``focusnav.grid``). Pure code.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from focusnav.grid import BevGridCfg


@dataclass
class MapGridPatternCfg:
  """Downward rays over the cells of the privileged map grid."""

  grid: BevGridCfg = field(default_factory=BevGridCfg)
  """The map grid; in a task, the env's ``grid`` (bound by ``NavEnvCfg``)."""
  origin_height: float = 2.5
  """Ray origins sit this far above the sensor frame (the pelvis) [m], above pillar tops."""

  def generate_rays(self, mj_model, device: str) -> tuple[torch.Tensor, torch.Tensor]:
    """(local_offsets [H*W, 3], local_directions [H*W, 3]) in the sensor frame."""
    del mj_model
    xy = self.grid.cell_centers(device).reshape(-1, 2)
    offsets = torch.cat([xy, torch.full_like(xy[:, :1], self.origin_height)], dim=-1)
    dirs = torch.zeros_like(offsets)
    dirs[:, 2] = -1.0
    return offsets, dirs
