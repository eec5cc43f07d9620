"""Robot-obstacle contact read from the simulator's contact list in one batched pass.

MuJoCo contact sensors scan every contact once per sensor, and the world needs one per
obstacle entity plus one for the pillars (measured on CPU at 16 envs: five such sensors
cost 9 % of the env step). This sensor adds nothing to the model: after each step it
looks at the contact list once and flags the worlds where a robot geom touches a geom
of an obstacle group (pillars, moving obstacles), whatever obstacle it is.

It reads MuJoCo Warp's ``contact.geom``, ``contact.worldid`` and ``nacon`` through
mjlab's torch views; like a MuJoCo contact sensor it counts every contact in the list.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import mujoco_warp as mjwarp
import torch
from mjlab.entity import Entity
from mjlab.sensor import Sensor, SensorCfg

from focusnav.terrains.geom_groups import OBSTACLE_GROUPS


@dataclass
class ObstacleContactData:
  found: torch.Tensor
  """[B] bool: some robot geom touches some obstacle geom."""


@dataclass
class ObstacleContactSensorCfg(SensorCfg):
  """Contact between the geoms of ``entity`` and the geoms in ``obstacle_groups``."""

  entity: str = "robot"
  obstacle_groups: tuple[int, ...] = OBSTACLE_GROUPS

  def build(self) -> ObstacleContactSensor:
    return ObstacleContactSensor(self)


class ObstacleContactSensor(Sensor[ObstacleContactData]):
  def __init__(self, cfg: ObstacleContactSensorCfg) -> None:
    super().__init__()
    self.cfg = cfg
    self._entity_prefix = f"{cfg.entity}/"

  def edit_spec(self, scene_spec: mujoco.MjSpec, entities: dict[str, Entity]) -> None:
    if self.cfg.entity not in entities:
      raise ValueError(
        f"obstacle contact sensor '{self.cfg.name}': entity '{self.cfg.entity}' "
        f"not in the scene ({sorted(entities)})"
      )

  def initialize(
    self, mj_model: mujoco.MjModel, model: mjwarp.Model, data: mjwarp.Data, device: str
  ) -> None:
    del model
    body_names = [mj_model.body(b).name for b in mj_model.geom_bodyid]
    own = [name.startswith(self._entity_prefix) for name in body_names]
    groups = torch.as_tensor(mj_model.geom_group, device=device)
    self._own = torch.tensor(own, dtype=torch.bool, device=device)
    self._obstacle = torch.isin(
      groups, torch.tensor(self.cfg.obstacle_groups, device=device)
    )
    if not self._own.any():
      raise ValueError(
        f"obstacle contact sensor '{self.cfg.name}': entity '{self.cfg.entity}' "
        "has no geoms"
      )
    self._data = data
    self._num_envs = data.time.shape[0]
    self._device = device

  def _compute_data(self) -> ObstacleContactData:
    contact = self._data.contact
    geom = contact.geom[:]  # [C, 2]; only the first nacon entries are live.
    live = torch.arange(geom.shape[0], device=self._device) < self._data.nacon[0]
    geom = geom.clamp(min=0).long()
    own, obstacle = self._own[geom], self._obstacle[geom]
    hit = live & ((own[:, 0] & obstacle[:, 1]) | (own[:, 1] & obstacle[:, 0]))
    found = torch.zeros(self._num_envs, dtype=torch.int32, device=self._device)
    world = contact.worldid[:].long().clamp(0, self._num_envs - 1)
    found.index_add_(0, world, hit.int())
    return ObstacleContactData(found=found > 0)
