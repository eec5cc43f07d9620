"""The contact list of the MuJoCo C backend, written into MuJoCo Warp's layout on
demand (``sync_contacts``) rather than on every sub-step."""

from __future__ import annotations

import weakref

import numpy as np
import torch
import warp as wp


class ContactList:
  """Per env (geom [C, 2], dist [C], pos [C, 3]) as left by the last full copy-out,
  and their transfer into a MuJoCo Warp ``Data``'s contact arrays (world ids
  included)."""

  def __init__(self, wp_data, num_envs: int) -> None:
    self.per_env: list[tuple[np.ndarray, ...] | None] = [None] * num_envs
    self.dirty = True
    """Whether ``per_env`` changed since the last ``sync``."""
    self._geom = wp.to_torch(wp_data.contact.geom)
    self._world = wp.to_torch(wp_data.contact.worldid)
    self._dist = wp.to_torch(wp_data.contact.dist)
    self._pos = wp.to_torch(wp_data.contact.pos)
    self._nacon = wp.to_torch(wp_data.nacon)
    self._naconmax = self._geom.shape[0]

  def record(self, i: int, d) -> None:
    """Keep env ``i``'s contacts from the ``MjData`` it was just stepped in."""
    if d.ncon:
      c = d.contact
      self.per_env[i] = (c.geom.copy(), c.dist.copy(), c.pos.copy())
    else:
      self.per_env[i] = None

  def clear(self, i: int) -> None:
    self.per_env[i] = None
    self.dirty = True

  def sync(self) -> None:
    """Write every env's contacts into the MuJoCo Warp arrays (once per change)."""
    if not self.dirty:
      return
    self.dirty = False
    live = [(i, c) for i, c in enumerate(self.per_env) if c is not None]
    counts = np.array([len(c[1]) for _, c in live], dtype=np.int64)
    total = int(counts.sum())
    if total > self._naconmax:
      raise RuntimeError(
        f"mujoco-c backend: {total} contacts exceed the contact buffer "
        f"({self._naconmax}); raise sim.nconmax"
      )
    self._nacon[0] = total
    if total == 0:
      return
    self._geom[:total] = torch.from_numpy(np.concatenate([c[0] for _, c in live]))
    world = np.repeat(np.array([i for i, _ in live], dtype=np.int32), counts)
    self._world[:total] = torch.from_numpy(world)
    self._dist[:total] = torch.from_numpy(np.concatenate([c[1] for _, c in live]))
    self._pos[:total] = torch.from_numpy(np.concatenate([c[2] for _, c in live]))


_SOURCES: weakref.WeakValueDictionary = weakref.WeakValueDictionary()
"""id of a MuJoCo Warp ``Data`` -> the ``MujocoCSimulation`` that fills it."""


def register_source(wp_data, sim) -> None:
  """``sim`` fills the contact list of ``wp_data`` (``sync_contacts`` finds it)."""
  _SOURCES[id(wp_data)] = sim


def sync_contacts(data) -> None:
  """Make the contact list of ``data`` (mjlab's data bridge or MuJoCo Warp ``Data``)
  current. On the mujoco-c backend the list is written only on demand; on the warp
  backend this does nothing."""
  struct = getattr(data, "_struct", data)
  sim = _SOURCES.get(id(struct))
  if sim is not None and sim._wp_data is struct:
    sim.sync_contacts()
