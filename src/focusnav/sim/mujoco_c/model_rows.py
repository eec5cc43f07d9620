"""Per-env randomised model fields on the MuJoCo C backend.

mjlab's domain randomisation expands model fields to one row per env in MuJoCo Warp's
model. Each worker owns an ``MjModel`` copy and writes an env's randomised entries into
it, in one indexed write, before stepping that env. Entries that stop being randomised
are restored to the compiled model's values.
"""

from __future__ import annotations

import mujoco
import numpy as np
import warp as wp

from focusnav.sim.mujoco_c.fields import flat_float64_view


class RandomisedRows:
  """The randomised model entries of every env and how workers write them.

  Args:
    mj_model: The compiled model (the template of unrandomised values).
    worker_models: One ``MjModel`` copy per worker.
    num_envs: N.
  """

  def __init__(
    self, mj_model: mujoco.MjModel, worker_models: list[mujoco.MjModel], num_envs: int
  ) -> None:
    self._mj_model = mj_model
    self._models = worker_models
    self._num_envs = num_envs
    self._arrays: dict[str, tuple[object, np.ndarray]] = {}
    self._templates: dict[str, np.ndarray] = {}
    self._seen: dict[str, np.ndarray] = {}
    self.rows: dict[str, tuple[np.ndarray, np.ndarray]] | None = None
    """Field -> (flat indices that differ, per-env values [N, K]) of the last
    ``refresh``; None before the first."""
    self._plan: tuple | None = None

  def refresh(
    self, wp_model, expanded_fields
  ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Read the expanded fields of ``wp_model``: for each, the flat indices that differ
    from the template model (across envs or from it) and their per-env values."""
    arrays = {}
    for name in expanded_fields:
      arr = getattr(wp_model, name)
      known = self._arrays.get(name)
      if known is None or known[0] is not arr:  # expanding replaces the array
        known = (arr, wp.to_torch(arr).numpy())
        self._arrays[name] = known
      if known[1].shape[0] == self._num_envs:
        arrays[name] = known[1]
    # Randomisation events write these at startup and resets: reuse the last rows
    # while nothing changed.
    if (
      self.rows is not None
      and set(arrays) == set(self._seen)
      and all(np.array_equal(v, self._seen[k]) for k, v in arrays.items())
    ):
      return self.rows
    out = {}
    for name, arr in arrays.items():
      flat = arr.reshape(self._num_envs, -1)
      template = self._templates.setdefault(
        name, np.asarray(getattr(self._mj_model, name), dtype=flat.dtype).reshape(-1)
      )
      differ = (flat != flat[:1]).any(axis=0) | (flat[0] != template)
      idx = np.flatnonzero(differ)
      if idx.size:
        out[name] = (idx, flat[:, idx].astype(np.float64))
    # Entries no longer randomised go back to the compiled model's values.
    for name, (idx, _) in (self.rows or {}).items():
      stale = np.setdiff1d(idx, out[name][0] if name in out else ())
      if stale.size:
        original = getattr(self._mj_model, name).reshape(-1)[stale]
        for mk in self._models:
          getattr(mk, name).reshape(-1)[stale] = original
    self._seen = {k: v.copy() for k, v in arrays.items()}
    self.rows = out
    return out

  def plan(self, rows):
    """How workers write env i's entries of ``rows`` into their ``MjModel``: float64
    fields as one indexed write into the model's memory ([N, K] values and, per
    worker, the flat view and index), other dtypes field by field. Returns
    (values, per-worker (memory, index), per-worker [(flat view, index, values)])."""
    if self._plan is not None and self._plan[0] is rows:
      return self._plan[1]
    f64, rest = [], []
    for n, (i, v) in rows.items():
      is_f64 = getattr(self._mj_model, n).dtype == np.float64
      (f64 if is_f64 else rest).append((n, i, v))
    values = np.concatenate([v for _, _, v in f64], axis=1) if f64 else None
    targets, others = [], []
    for mk in self._models:
      if f64:
        mem, base = flat_float64_view([getattr(mk, n) for n, _, _ in f64])
        index = np.concatenate(
          [(getattr(mk, n).ctypes.data - base) // 8 + i for n, i, _ in f64]
        )
        targets.append((mem, index))
      else:
        targets.append((None, None))
      others.append([(getattr(mk, n).reshape(-1), i, v) for n, i, v in rest])
    plan = (values, targets, others)
    self._plan = (rows, plan)
    return plan
