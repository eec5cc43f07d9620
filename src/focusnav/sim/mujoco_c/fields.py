"""Which ``MjData`` fields travel between mjlab's storage and the workers' data, and
``FieldBlock``: many float64 fields of a data read in one numpy ``take``."""

from __future__ import annotations

import ctypes

import mujoco
import numpy as np

STATE_IN = ("qpos", "qvel", "act", "qacc_warmstart")
"""State that mjlab writes only at resets and events: copied into the integration
state of the envs whose storage differs from what the last copy-out wrote (the rest
keep their float64 state)."""

CONTROL_IN = ("ctrl", "mocap_pos", "mocap_quat", "xfrc_applied", "qfrc_applied")
"""Inputs mjlab may write every sub-step: copied in whenever they changed."""


SUBSTEP_OUT = (
  "qpos",
  "qvel",
  "act",
  "qacc",
  "qacc_warmstart",
  "actuator_force",
  "actuator_length",
  "actuator_velocity",
  "qfrc_actuator",
  "sensordata",
)
"""Copied out after each ``step`` inside mjlab's decimation loop: what actuators and
sensors read between sub-steps. The last sub-step of the loop and ``forward`` copy all
of ``STATE_OUT``."""

STATE_OUT = (
  *SUBSTEP_OUT,
  "cvel",
  "subtree_com",
  "xpos",
  "xquat",
  "xmat",
  "xipos",
  "ximat",
  "site_xpos",
  "site_xmat",
  "geom_xpos",
  "geom_xmat",
  "cam_xpos",
  "cam_xmat",
  "ten_length",
  "ten_velocity",
)
"""Copied out after ``forward``: the physics outputs that mjlab's entity data, the
sensors and the ray casting read (``EntityData`` fields, ``sensordata``, poses)."""

GEOMETRY_FIELDS = (
  "geom_pos",
  "geom_quat",
  "geom_size",
  "geom_aabb",
  "geom_rbound",
  "body_pos",
  "body_quat",
  "hfield_",
  "mesh_",
)
"""Model fields whose per-env randomisation moves or resizes static geoms."""

RESET_ZERO = (
  "qvel",
  "qacc_warmstart",
  "qfrc_applied",
  "qacc",
  "ctrl",
  "act",
  "act_dot",
  "xfrc_applied",
  "sensordata",
  "userdata",
  "time",
  "energy",
  "M",
)
"""Fields MuJoCo Warp's ``reset_data`` zeroes per world (and ``reset`` here too)."""


def flat_float64_view(arrays: list[np.ndarray]) -> tuple[np.ndarray, int]:
  """A flat float64 array over the address range the given (contiguous float64)
  arrays span, and its base address. Index it only inside those arrays."""
  for a in arrays:
    if a.dtype != np.float64 or not a.flags.c_contiguous:
      raise TypeError("mujoco-c backend: MuJoCo array is not contiguous float64")
  base = min(a.ctypes.data for a in arrays)
  if any((a.ctypes.data - base) % 8 for a in arrays):
    raise RuntimeError("mujoco-c backend: MuJoCo arrays are not 8-byte aligned")
  size = (max(a.ctypes.data + a.nbytes for a in arrays) - base) // 8
  mem = np.ctypeslib.as_array(
    ctypes.cast(base, ctypes.POINTER(ctypes.c_double)), shape=(size,)
  )
  return mem, base


class FieldBlock:
  """A set of float64 fields of some ``MjData`` (the workers'), read in one numpy
  operation each.

  Every ``MjData`` of one model lays its arrays out the same way inside its own
  buffer, and that memory stays put for the life of the object. A flat float64 view
  over the address range the buffers span, indexed by each data's element addresses
  ([D, K], computed once), reads a dozen or two fields in one ``take`` instead of one
  copy per field. Only the indexed elements (all inside live ``MjData`` arrays) are
  ever read.
  """

  def __init__(
    self,
    datas: list[mujoco.MjData],
    names: tuple[str, ...],
    rows: dict[str, np.ndarray] | None = None,
  ) -> None:
    rows = rows or {}
    self.names = tuple(n for n in names if getattr(datas[0], n).size)
    """The non-empty fields, in column order."""
    arrays = [[getattr(d, n) for n in self.names] for d in datas]
    self.memory, base = flat_float64_view([a for per_env in arrays for a in per_env])
    """Flat float64 view over the datas' buffers (index it with ``index`` only)."""
    self._keep = datas  # the buffers must outlive the view
    self.slices: dict[str, slice] = {}
    """Columns of each field in a taken [K] row."""
    self.shapes: dict[str, tuple[int, ...]] = {}
    """Per-data shape of each field's columns (selected rows only for ``rows``)."""
    cols, start = [], 0
    for j, name in enumerate(self.names):
      first = arrays[0][j]
      elems = np.arange(first.size).reshape(first.shape)
      if name in rows:
        elems = elems[rows[name]]
      self.shapes[name] = elems.shape
      offsets = np.array([(per_env[j].ctypes.data - base) // 8 for per_env in arrays])
      cols.append(offsets[:, None] + elems.reshape(1, -1))
      self.slices[name] = slice(start, start + elems.size)
      start += elems.size
    self.index = np.concatenate(cols, axis=1)
    """[D, K] element index of every data's columns in the flat view."""

  def take(self, k: int, out: np.ndarray) -> None:
    """Data ``k``'s values into ``out`` [K] (run by worker k right after stepping an
    env in it)."""
    self.memory.take(self.index[k], out=out)
