"""One env's physics as MuJoCo defines it: the ``mjSTATE_INTEGRATION`` vector, and
where each ``MjData`` field sits in it."""

from __future__ import annotations

import mujoco
import numpy as np

STATE_SPEC = int(mujoco.mjtState.mjSTATE_INTEGRATION)
"""What one env's physics is, for MuJoCo: ``mj_step`` from a data set to this state
is bitwise the same whatever the data held before (tested)."""

_STATE_FIELDS = {
  "mjSTATE_TIME": "time",
  "mjSTATE_QPOS": "qpos",
  "mjSTATE_QVEL": "qvel",
  "mjSTATE_ACT": "act",
  "mjSTATE_WARMSTART": "qacc_warmstart",
  "mjSTATE_CTRL": "ctrl",
  "mjSTATE_QFRC_APPLIED": "qfrc_applied",
  "mjSTATE_XFRC_APPLIED": "xfrc_applied",
  "mjSTATE_EQ_ACTIVE": "eq_active",
  "mjSTATE_MOCAP_POS": "mocap_pos",
  "mjSTATE_MOCAP_QUAT": "mocap_quat",
  "mjSTATE_USERDATA": "userdata",
}
"""mjtState components -> the MjData field they hold (others: no storage field)."""


class StateLayout:
  """Where each MjData field sits in the mjSTATE_INTEGRATION vector: its components
  in bit order, each ``mj_stateSize`` long. Checked against ``mj_getState`` on
  construction, so a MuJoCo that orders them otherwise fails loudly."""

  def __init__(self, m: mujoco.MjModel) -> None:
    self.size = mujoco.mj_stateSize(m, STATE_SPEC)
    self.slices: dict[str, slice] = {}
    start = 0
    for bit in range(int(mujoco.mjtState.mjNSTATE)):
      component = 1 << bit
      if not STATE_SPEC & component:
        continue
      n = mujoco.mj_stateSize(m, component)
      field = _STATE_FIELDS.get(mujoco.mjtState(component).name)
      if field is not None:
        self.slices[field] = slice(start, start + n)
      start += n
    if start != self.size:
      raise RuntimeError("mujoco-c backend: unexpected mjSTATE_INTEGRATION layout")
    self.time = self.slices["time"].start
    d = mujoco.MjData(m)
    for field in self.slices:
      if field not in ("time", "eq_active"):
        a = getattr(d, field)
        a[...] = np.arange(1, a.size + 1).reshape(a.shape) + 0.5
    d.time = 0.25
    got = np.empty(self.size)
    mujoco.mj_getState(m, d, got, STATE_SPEC)
    for field, sl in self.slices.items():
      want = np.asarray(getattr(d, field), dtype=np.float64).reshape(-1)
      if not np.array_equal(got[sl], want):
        raise RuntimeError(f"mujoco-c backend: {field} is not where expected in state")

  def get(self, m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    out = np.empty(self.size)
    mujoco.mj_getState(m, d, out, STATE_SPEC)
    return out

  def columns(self, names: tuple[str, ...]) -> np.ndarray:
    """State-vector columns of ``names`` (empty fields skipped), side by side."""
    return np.concatenate(
      [np.arange(self.slices[n].start, self.slices[n].stop) for n in names]
    )
