"""Ray-cast sensor for the privileged maps that also reports which geom each ray hit.

One cast against ground and obstacles serves both maps: the hit height gives I_e and
the hit geom's group tells obstacles from ground for I_t. mjlab's ``RayCastSensor``
keeps the hit geom ids in the private ``_ray_geomid`` buffer (pinned in
``tests/test_mjlab_api.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import warp as wp
from mjlab.sensor import RayCastSensor, RayCastSensorCfg


@dataclass
class MapRayCastSensorCfg(RayCastSensorCfg):
  """``RayCastSensorCfg`` whose sensor exposes ``geom_ids``."""

  def build(self) -> MapRayCastSensor:
    return MapRayCastSensor(self)


class MapRayCastSensor(RayCastSensor):
  @property
  def geom_ids(self) -> torch.Tensor:
    """[B, N] id of the geom each ray hit, -1 on a miss (same step as ``data``)."""
    distances = self.data.distances
    ids = wp.to_torch(self._ray_geomid).view(distances.shape)
    return torch.where(distances >= 0, ids, torch.full_like(ids, -1))
