"""Contact between a robot's bodies and a set of geom groups, read from the contact list.

MuJoCo contact sensors scan every contact once per sensor, and the world needed one per
obstacle entity, one for the pillars and one per fall-detecting body, a noticeable
share of the CPU step (``docs/benchmarks.md``). This sensor adds nothing to the model: after each step it looks at the contact list once and flags the worlds where a
geom of the chosen bodies touches a geom of the chosen groups (obstacle groups: pillars
and moving obstacles; the terrain group: ground contact).

It reads MuJoCo Warp's ``contact.geom``, ``contact.worldid`` and ``nacon`` through
mjlab's torch views; like a MuJoCo contact sensor it counts every contact in the list.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import mujoco
import mujoco_warp as mjwarp
import torch
from mjlab.entity import Entity
from mjlab.sensor import Sensor, SensorCfg

from focusnav.geom_groups import OBSTACLE_GROUPS
from focusnav.sim.mujoco_c.contacts import sync_contacts


@dataclass
class GroupContactData:
  found: torch.Tensor
  """[B, 1] bool: some geom of the bodies touches some geom of the groups."""
  force_history: None = None
  """Not tracked (mjlab's ``illegal_contact`` then reads ``found``)."""


@dataclass
class GroupContactSensorCfg(SensorCfg):
  """Contact between bodies of ``entity`` and the geoms in ``groups``."""

  entity: str = "robot"
  body_pattern: str = ".*"
  """Regex (full match) on the entity's body names, e.g. ``pelvis|torso_link``."""
  groups: tuple[int, ...] = OBSTACLE_GROUPS
  """Geom groups on the other side of the contact."""

  def build(self) -> GroupContactSensor:
    return GroupContactSensor(self)


class GroupContactSensor(Sensor[GroupContactData]):
  def __init__(self, cfg: GroupContactSensorCfg) -> None:
    super().__init__()
    self.cfg = cfg

  def edit_spec(self, scene_spec: mujoco.MjSpec, entities: dict[str, Entity]) -> None:
    if self.cfg.entity not in entities:
      raise ValueError(
        f"contact sensor '{self.cfg.name}': entity '{self.cfg.entity}' "
        f"not in the scene ({sorted(entities)})"
      )

  def initialize(
    self, mj_model: mujoco.MjModel, model: mjwarp.Model, data: mjwarp.Data, device: str
  ) -> None:
    del model
    prefix = f"{self.cfg.entity}/"
    pattern = re.compile(self.cfg.body_pattern)
    own = []
    for body in mj_model.geom_bodyid:
      name = mj_model.body(body).name
      own.append(
        name.startswith(prefix) and bool(pattern.fullmatch(name[len(prefix) :]))
      )
    self._own = torch.tensor(own, dtype=torch.bool, device=device)
    if not self._own.any():
      raise ValueError(
        f"contact sensor '{self.cfg.name}': no geoms on bodies of '{self.cfg.entity}' "
        f"matching '{self.cfg.body_pattern}'"
      )
    groups = torch.as_tensor(mj_model.geom_group, device=device)
    self._other = torch.isin(groups, torch.tensor(self.cfg.groups, device=device))
    self._data = data
    self._num_envs = data.time.shape[0]
    self._device = device

  def _compute_data(self) -> GroupContactData:
    sync_contacts(self._data)  # the mujoco-c backend writes the list on demand
    contact = self._data.contact
    geom = contact.geom[:]  # [C, 2]; only the first nacon entries are live.
    live = torch.arange(geom.shape[0], device=self._device) < self._data.nacon[0]
    geom = geom.clamp(min=0).long()
    own, other = self._own[geom], self._other[geom]
    hit = live & ((own[:, 0] & other[:, 1]) | (own[:, 1] & other[:, 0]))
    found = torch.zeros(self._num_envs, dtype=torch.int32, device=self._device)
    world = contact.worldid[:].long().clamp(0, self._num_envs - 1)
    found.index_add_(0, world, hit.int())
    return GroupContactData(found=(found > 0).unsqueeze(-1))
