"""A CPU physics backend for mjlab tasks: MuJoCo C, batched over envs on all cores.

On a machine without a GPU, mjlab steps physics through MuJoCo Warp's CPU path, which
runs on one core. ``MujocoCSimulation`` keeps mjlab's ``Simulation`` (its MuJoCo Warp
model and data stay the storage that entities, sensors and ray casting read through
their cached torch views) and replaces ``step``, ``forward`` and ``reset``:

- One ``MjModel`` and one ``MjData`` per worker thread, not per env: each env's
  integration state (``mjSTATE_INTEGRATION``: time, qpos, qvel, act, warm start,
  controls, applied forces, mocap, ...) lives in a row of one [N, S] float64 array and
  is set into the worker's data before the env is stepped and read back after
  (``mj_setState`` / ``mj_getState``). MuJoCo defines that state as what makes
  ``mj_step`` reproducible bitwise, so this is exact (tested); and since mjlab runs
  its managers between sub-steps, every env is stepped once per sub-step: one data
  per env would be evicted from cache between its sub-steps, which made each
  ``mj_step`` about twice as slow as on a data in cache.
- ``mj_step`` / ``mj_forward`` run on a persistent thread pool (MuJoCo releases the
  GIL) plus the calling thread, each worker taking the next small contiguous chunk of
  envs when done with one (envs cost more or less with their contacts).
- Storage -> state: controls and mocap every call, the state only for the envs
  whose storage mjlab changed (resets, events), in vectorised numpy.
- Copied back (float64 -> float32, ``xmat`` [..., 9] -> [..., 3, 3]): a worker takes
  an env's outputs from its data right after stepping it, in one ``take`` over
  precomputed addresses (``_FieldBlock``). After each sub-step: what actuators and
  sensors read between sub-steps (``SUBSTEP_OUT``); after the last sub-step of
  mjlab's decimation loop (the count is learnt from the calls between ``forward``s)
  and after ``forward``: every field mjlab reads (``STATE_OUT``) and the env's
  contacts, so terminations and rewards see poses one sub-step stale exactly as on
  MuJoCo Warp.
- The contact list is written into MuJoCo Warp's layout on demand
  (``sync_contacts``, called by ``GroupContactSensor``), not on every sub-step.
- A scene BVH that holds static geoms only (the oracle's foot-height scan sees the
  terrain alone) is fit once rather than refit every step.

How it plugs into mjlab: ``install()`` swaps the ``Simulation`` name that
``mjlab.envs.manager_based_rl_env`` imported for ``BackendSimulation``, whose
constructor returns this class when the config says ``backend="mujoco-c"`` and
mjlab's own ``Simulation`` otherwise. No mjlab file is changed.

Supports: the FocusNav tasks as configured (moving mocap obstacles, ray sensors,
mjlab contact sensors via ``sensordata``, the contact-list sensor via the copied
contact list), per-env randomised model fields (each worker owns an ``MjModel`` copy
and writes an env's randomised fields into it, in one indexed write, before stepping
that env; they are re-read at ``forward`` and at the first sub-step after it, since
mjlab's events and resets write them between the decimation loop and ``forward``),
resets (MuJoCo Warp's ``reset_data`` done in torch on the storage, tested equal; the
env's state restarts from a reset ``MjData``'s), and NaN: MuJoCo C's auto-reset is disabled, so a diverging env
keeps its NaN state and mjlab's ``nan_detection`` terminates and resets that env only.

Refuses (with a message): a non-CPU device, mesh-variant scenes (per-world geometry).

Private mjlab / MuJoCo Warp names relied on (pinned in ``tests/test_mjlab_api.py``):
``mjlab.envs.manager_based_rl_env.Simulation``, ``Simulation._mj_model``,
``Simulation._wp_model`` / ``_wp_data``, ``Simulation.nan_guard``,
``Simulation._sensor_context`` / ``_sense_kernel``, ``RenderContext.enabled_geom_ids``.
"""

from __future__ import annotations

import copy
import ctypes
import math
import os
import weakref
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Literal

import mujoco
import numpy as np
import torch
import warp as wp
from mjlab.sim.sim import Simulation, SimulationCfg

Backend = Literal["warp", "mujoco-c"]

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


@dataclass
class NavSimulationCfg(SimulationCfg):
  """mjlab's ``SimulationCfg`` plus the choice of physics backend."""

  backend: Backend = "warp"
  """"warp" (MuJoCo Warp, GPU or CPU) or "mujoco-c" (MuJoCo C on CPU threads)."""
  num_threads: int = 0
  """Worker threads of the mujoco-c backend; 0 = all cores."""


def nav_sim_cfg(base: SimulationCfg, backend: Backend = "warp") -> NavSimulationCfg:
  """``NavSimulationCfg`` with every field of ``base``."""
  fields = {f: getattr(base, f) for f in base.__dataclass_fields__}
  return NavSimulationCfg(**fields, backend=backend)


def _flat_float64_view(arrays: list[np.ndarray]) -> tuple[np.ndarray, int]:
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


class _FieldBlock:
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
    self.memory, base = _flat_float64_view([a for per_env in arrays for a in per_env])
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


class MujocoCSimulation(Simulation):
  """mjlab ``Simulation`` whose ``step`` and ``forward`` run MuJoCo C on all cores."""

  def __init__(self, num_envs: int, cfg: SimulationCfg, *args, **kwargs) -> None:
    device = kwargs.get("device", args[1] if len(args) > 1 else "cuda:0")
    if not str(device).startswith("cpu"):
      raise ValueError(
        f"the mujoco-c backend runs on the CPU; got device {device!r} "
        "(use --env.sim.backend warp on a GPU)"
      )
    if kwargs.get("variant_info"):
      raise ValueError("the mujoco-c backend does not support mesh-variant scenes")
    super().__init__(num_envs, cfg, *args, **kwargs)
    m = self._mj_model
    # Keep a diverging env's NaN (mjlab's nan_detection resets it) instead of letting
    # MuJoCo silently reset it to qpos0.
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    threads = getattr(cfg, "num_threads", 0) or os.cpu_count() or 1
    self.num_threads = max(1, min(threads, num_envs))
    # One MjModel and one MjData per worker; each env's integration state is swapped
    # in and out of the worker's data (see the module docstring).
    self._models = [copy.deepcopy(m) for _ in range(self.num_threads)]
    self._datas = [mujoco.MjData(mk) for mk in self._models]
    self._layout = _StateLayout(m)
    scratch = mujoco.MjData(m)
    mujoco.mj_resetData(m, scratch)
    self._reset_state = self._layout.get(m, scratch)
    """[S] the integration state of a freshly reset MjData."""
    self._state = np.tile(self._reset_state, (num_envs, 1))
    """[N, S] float64 integration state of every env (mjSTATE_INTEGRATION)."""
    # Contiguous chunks of envs, about 64 per thread, handed out on demand: envs cost
    # more or less with their contacts, and a static split idles one thread at each of
    # the five syncs per env step.
    size = max(1, math.ceil(num_envs / (64 * self.num_threads)))
    self._chunks = [(a, min(a + size, num_envs)) for a in range(0, num_envs, size)]
    # The calling thread works too; the pool runs the other workers.
    self._pool = ThreadPoolExecutor(
      max(1, self.num_threads - 1), thread_name_prefix="mujoco-c"
    )
    # Only geoms that can move need their poses copied back.
    static = m.body_weldid[m.geom_bodyid] == 0
    mocap = m.body_mocapid[m.geom_bodyid] >= 0
    moving = np.flatnonzero(~static | mocap)
    self._rows = {name: moving for name in STATE_OUT if name.startswith("geom_")}
    self._blocks = {
      "substep_out": _FieldBlock(self._datas, SUBSTEP_OUT, self._rows),
      "state_out": _FieldBlock(self._datas, STATE_OUT, self._rows),
    }
    self._staged = {
      name: np.zeros((num_envs, block.index.shape[1]))
      for name, block in self._blocks.items()
    }
    """[N, K] float64 per output block: what the workers took from each env."""
    names = {*STATE_IN, *CONTROL_IN, *STATE_OUT, *_RESET_ZERO, "eq_active"}
    self._views = {
      name: wp.to_torch(getattr(self._wp_data, name))
      for name in names
      if hasattr(self._wp_data, name)
    }
    self._np = {name: view.numpy() for name, view in self._views.items()}
    """numpy views of the same storage (cheaper than torch for these small copies)."""
    self._state_cols = self._layout.columns(STATE_IN)
    self._control_written: dict[str, np.ndarray] = {}
    """CONTROL_IN values last copied into the states (skipped while equal)."""
    self._written = np.full((num_envs, self._state_cols.size), math.nan)
    """[N, K] the STATE_IN values the last copy-out left in the storage."""
    self._time_written = np.full(num_envs, math.nan, dtype=np.float32)
    self._loop_steps = 0
    """step() calls between the last two forward() calls (0: not seen yet)."""
    self._steps_since_forward = 0
    self._contacts: list[tuple[np.ndarray, ...] | None] = [None] * num_envs
    """Per env (geom [C, 2], dist [C], pos [C, 3]) of its last full copy-out."""
    self._contacts_dirty = True
    self._contact_geom = wp.to_torch(self._wp_data.contact.geom)
    self._contact_world = wp.to_torch(self._wp_data.contact.worldid)
    self._contact_dist = wp.to_torch(self._wp_data.contact.dist)
    self._contact_pos = wp.to_torch(self._wp_data.contact.pos)
    self._nacon = wp.to_torch(self._wp_data.nacon)
    self._naconmax = self._contact_geom.shape[0]
    self._model_arrays: dict[str, tuple[object, np.ndarray]] = {}
    self._templates: dict[str, np.ndarray] = {}
    self._rows_seen: dict[str, np.ndarray] = {}
    self._rows_cache: dict[str, tuple[np.ndarray, np.ndarray]] | None = None
    self._check_rows = True
    self._row_plan: tuple | None = None
    self._static_bvh: tuple | None = None
    self._bvh_fit = None
    _CONTACT_SOURCES[id(self._wp_data)] = self

  # -- sync ----------------------------------------------------------------------

  def _storage_block(self, names: tuple[str, ...]) -> np.ndarray:
    """[N, K] float64: the (non-empty) fields of the storage side by side."""
    return np.concatenate(
      [self._np[n].reshape(self.num_envs, -1) for n in names if self._np[n].size],
      axis=1,
      dtype=np.float64,
    )

  def _copy_in(self) -> None:
    """Storage -> the envs' integration states: controls, mocap and applied forces
    where they changed since the last copy, the state for the envs whose storage
    mjlab changed (resets, events), time where it differs."""
    state = self._storage_block(STATE_IN)
    changed = (state != self._written).any(axis=1) | ~np.isfinite(state).all(axis=1)
    ids = np.flatnonzero(changed)
    if ids.size:
      self._state[np.ix_(ids, self._state_cols)] = state[ids]
    for name in CONTROL_IN:  # rarely-changing inputs (forces, mocap quat) skip fast
      src, last = self._np[name], self._control_written.get(name)
      if src.size and (last is None or not np.array_equal(src, last)):
        self._state[:, self._layout.slices[name]] = src.reshape(self.num_envs, -1)
        self._control_written[name] = src.copy()
    time = self._np["time"]
    moved = np.flatnonzero(time != self._time_written)
    if moved.size:
      self._state[moved, self._layout.time] = time[moved]

  def _copy_out(self, block: _FieldBlock, values: np.ndarray) -> None:
    """Taken outputs [N, K] -> storage: one (float64 -> float32) copy per field."""
    for name in block.names:
      dst = self._np[name]
      part = values[:, block.slices[name]]
      if name in self._rows:
        rows = self._rows[name]
        dst[:, rows] = part.reshape(self.num_envs, len(rows), *dst.shape[2:])
      else:
        dst[...] = part.reshape(dst.shape)
    self._np["time"][:] = self._state[:, self._layout.time]
    self._time_written = self._np["time"].copy()
    self._written = self._storage_block(STATE_IN)

  def sync_contacts(self) -> None:
    """Write the contact list of all envs into MuJoCo Warp's layout (world ids
    included), as left by the last full copy-out (the last sub-step of mjlab's loop,
    or ``forward``). Readers call this first (``focusnav.sim.sync_contacts``)."""
    if not self._contacts_dirty:
      return
    self._contacts_dirty = False
    live = [(i, c) for i, c in enumerate(self._contacts) if c is not None]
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
    self._contact_geom[:total] = torch.from_numpy(
      np.concatenate([c[0] for _, c in live])
    )
    world = np.repeat(np.array([i for i, _ in live], dtype=np.int32), counts)
    self._contact_world[:total] = torch.from_numpy(world)
    self._contact_dist[:total] = torch.from_numpy(
      np.concatenate([c[1] for _, c in live])
    )
    self._contact_pos[:total] = torch.from_numpy(
      np.concatenate([c[2] for _, c in live])
    )

  def _expanded_model_rows(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Model fields that domain randomisation expanded per env: for each, the flat
    indices that differ from the template model (across envs or from it) and their
    per-env values [N, K]."""
    arrays = {}
    for name in self._expanded_fields:
      arr = getattr(self._wp_model, name)
      known = self._model_arrays.get(name)
      if known is None or known[0] is not arr:  # expanding replaces the array
        known = (arr, wp.to_torch(arr).numpy())
        self._model_arrays[name] = known
      if known[1].shape[0] == self.num_envs:
        arrays[name] = known[1]
    # Randomisation events write these at startup and resets: reuse the last rows
    # while nothing changed.
    if (
      self._rows_cache is not None
      and set(arrays) == set(self._rows_seen)
      and all(np.array_equal(v, self._rows_seen[k]) for k, v in arrays.items())
    ):
      return self._rows_cache
    out = {}
    for name, arr in arrays.items():
      flat = arr.reshape(self.num_envs, -1)
      template = self._templates.setdefault(
        name, np.asarray(getattr(self._mj_model, name), dtype=flat.dtype).reshape(-1)
      )
      differ = (flat != flat[:1]).any(axis=0) | (flat[0] != template)
      idx = np.flatnonzero(differ)
      if idx.size:
        out[name] = (idx, flat[:, idx].astype(np.float64))
    # Entries no longer randomised go back to the compiled model's values.
    for name, (idx, _) in (self._rows_cache or {}).items():
      stale = np.setdiff1d(idx, out[name][0] if name in out else ())
      if stale.size:
        original = getattr(self._mj_model, name).reshape(-1)[stale]
        for mk in self._models:
          getattr(mk, name).reshape(-1)[stale] = original
    self._rows_seen = {k: v.copy() for k, v in arrays.items()}
    self._rows_cache = out
    return out

  def _model_row_plan(self, rows):
    """How workers write env i's randomised model fields into their ``MjModel``:
    float64 fields as one indexed write into the model's memory ([N, K] values and,
    per worker, the flat view and index), other dtypes field by field."""
    if self._row_plan is not None and self._row_plan[0] is rows:
      return self._row_plan[1]
    f64, rest = [], []
    for n, (i, v) in rows.items():
      is_f64 = getattr(self._mj_model, n).dtype == np.float64
      (f64 if is_f64 else rest).append((n, i, v))
    values = np.concatenate([v for _, _, v in f64], axis=1) if f64 else None
    targets, others = [], []
    for mk in self._models:
      if f64:
        mem, base = _flat_float64_view([getattr(mk, n) for n, _, _ in f64])
        index = np.concatenate(
          [(getattr(mk, n).ctypes.data - base) // 8 + i for n, i, _ in f64]
        )
        targets.append((mem, index))
      else:
        targets.append((None, None))
      others.append([(getattr(mk, n).reshape(-1), i, v) for n, i, v in rest])
    plan = (values, targets, others)
    self._row_plan = (rows, plan)
    return plan

  # -- physics -------------------------------------------------------------------

  def _run(self, forward: bool) -> None:
    self._copy_in()
    # Model fields are re-read at forward() and at the first sub-step after it: mjlab
    # writes them in events and resets, which run between the decimation loop and
    # forward(); a write inside the loop takes effect at the next env step.
    if forward or self._check_rows or self._rows_cache is None:
      rows = self._expanded_model_rows()
    else:
      rows = self._rows_cache
    self._check_rows = forward
    finite = np.isfinite(self._np["qpos"]).all(-1) & np.isfinite(self._np["qvel"]).all(
      -1
    )
    values, targets, others = self._model_row_plan(rows)
    # After the last sub-step of mjlab's decimation loop, terminations and rewards
    # read poses too (stale by one sub-step, as on MuJoCo Warp): copy everything then.
    # Earlier sub-steps copy what actuators and sensors read between sub-steps.
    if not forward:
      self._steps_since_forward += 1
    full = (
      forward or self._loop_steps == 0 or self._steps_since_forward >= self._loop_steps
    )
    out = self._blocks["state_out" if full else "substep_out"]
    staged = self._staged["state_out" if full else "substep_out"]
    state, contacts = self._state, self._contacts

    set_state, get_state = mujoco.mj_setState, mujoco.mj_getState
    physics = mujoco.mj_forward if forward else mujoco.mj_step

    def work(k: int, lo: int, hi: int) -> None:
      m, d = self._models[k], self._datas[k]
      mem, index = targets[k]
      extra = others[k]
      take, take_index = out.memory.take, out.index[k]
      for i in range(lo, hi):
        if not finite[i]:  # NaN out; mjlab's nan_detection resets the env
          staged[i] = math.nan
          contacts[i] = None
          continue
        if index is not None:
          mem[index] = values[i]  # env i's randomised float64 model fields
        for view, idx, vals in extra:
          view[idx] = vals[i]
        row = state[i]
        set_state(m, d, row, _STATE_SPEC)
        physics(m, d)
        if not forward:
          get_state(m, d, row, _STATE_SPEC)
        take(take_index, out=staged[i])
        if full:
          if d.ncon:
            c = d.contact
            contacts[i] = (c.geom.copy(), c.dist.copy(), c.pos.copy())
          else:
            contacts[i] = None

    self._parallel(work)
    self._copy_out(out, staged)
    if full:
      self._contacts_dirty = True

  def _sense_kernel(self) -> None:
    """mjlab's sensing kernels, minus the BVH refit once the BVH has been fit if it
    holds static geoms only (world-welded, not mocap, no randomised geometry): the
    foot-height scan of the oracle task sees the terrain alone, so the per-step refit
    would rewrite the same bounds for every geom of every env."""
    ctx = self._sensor_context
    assert ctx is not None
    rc = ctx.render_context
    if ctx.has_cameras or not self._bvh_is_static(rc) or self._bvh_fit is not rc:
      super()._sense_kernel()
      self._bvh_fit = rc
      return
    for sensor in ctx.raycast_sensors:
      sensor.raycast_kernel(rc=rc)

  def _bvh_is_static(self, rc) -> bool:
    if self._static_bvh is None or self._static_bvh[0] is not rc:
      m = self._mj_model
      ids = rc.enabled_geom_ids.numpy()
      body = m.geom_bodyid[ids]
      static = bool(
        ((m.body_weldid[body] == 0) & (m.body_mocapid[body] < 0)).all() and not m.nflex
      )
      self._static_bvh = (rc, static)
    moved = {f for f in self.expanded_fields if f.startswith(_GEOMETRY_FIELDS)}
    return self._static_bvh[1] and not moved

  def _parallel(self, work) -> None:
    """``work(k, lo, hi)`` for every chunk [lo, hi) of envs, by ``num_threads``
    workers (k: the worker, whose ``MjModel`` and ``MjData`` it uses): this thread and
    the pool's, each taking the next chunk when done with one."""
    chunks = iter(self._chunks)  # next() on it is atomic under the GIL

    def worker(k: int) -> None:
      for lo, hi in chunks:
        work(k, lo, hi)

    futures = [self._pool.submit(worker, k) for k in range(1, self.num_threads)]
    worker(0)
    for f in futures:
      f.result()

  def step(self) -> None:
    with self.nan_guard.watch(self.data):
      self._run(forward=False)

  def forward(self) -> None:
    if self._steps_since_forward:
      self._loop_steps = self._steps_since_forward  # sub-steps per env step, learnt
    self._steps_since_forward = 0
    self._run(forward=True)

  def reset(self, env_ids: torch.Tensor | slice | None = None) -> None:
    """MuJoCo Warp's ``reset_data`` for the selected envs, on the storage in torch
    (state to ``qpos0`` and zeros, mocap to the model's body poses); their integration
    state restarts from a reset ``MjData``'s and the next step copies the storage in."""
    if env_ids is None:
      env_ids = slice(None)
    ids = torch.arange(self.num_envs)[env_ids]
    if ids.numel() == 0:
      return
    v = self._views
    qpos0 = wp.to_torch(self._wp_model.qpos0)
    v["qpos"][ids] = qpos0[ids % qpos0.shape[0]].to(v["qpos"].dtype)
    for name in _RESET_ZERO:
      if name in v and v[name].numel():
        v[name][ids] = 0
    if "eq_active" in v and v["eq_active"].numel():
      v["eq_active"][ids] = wp.to_torch(self._wp_model.eq_active0).to(
        v["eq_active"].dtype
      )
    m = self._mj_model
    bodies = np.flatnonzero(m.body_mocapid >= 0)
    if bodies.size:
      slots = torch.as_tensor(m.body_mocapid[bodies])
      for field, model_field in (
        ("mocap_pos", "body_pos"),
        ("mocap_quat", "body_quat"),
      ):
        src = wp.to_torch(getattr(self._wp_model, model_field))
        rows = src[ids % src.shape[0]][:, torch.as_tensor(bodies)]
        v[field][ids[:, None], slots[None, :]] = rows.to(v[field].dtype)
    envs = ids.numpy()
    self._state[envs] = self._reset_state
    self._control_written.clear()  # the reset rows need the controls again
    self._written[envs] = math.nan  # copy its state in before the next step
    self._time_written[envs] = math.nan
    for i in envs.tolist():
      self._contacts[i] = None
    self._contacts_dirty = True

  def physics_only(self, nsubsteps: int, lockstep: bool = False) -> None:
    """``nsubsteps`` x ``mj_step`` + ``mj_forward`` per env, no copies to mjlab's
    storage (benchmark). Per env back to back by default; ``lockstep=True`` runs each
    sub-step for all envs before the next, the order an env steps in since mjlab runs
    its managers between sub-steps."""
    state = self._state

    def per_env(k: int, lo: int, hi: int) -> None:
      m, d = self._models[k], self._datas[k]
      for i in range(lo, hi):
        mujoco.mj_setState(m, d, state[i], _STATE_SPEC)
        for _ in range(nsubsteps):
          mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        mujoco.mj_getState(m, d, state[i], _STATE_SPEC)

    def one(fn, keep: bool):
      def work(k: int, lo: int, hi: int) -> None:
        m, d = self._models[k], self._datas[k]
        for i in range(lo, hi):
          mujoco.mj_setState(m, d, state[i], _STATE_SPEC)
          fn(m, d)
          if keep:
            mujoco.mj_getState(m, d, state[i], _STATE_SPEC)

      return work

    if lockstep:
      for _ in range(nsubsteps):
        self._parallel(one(mujoco.mj_step, keep=True))
      self._parallel(one(mujoco.mj_forward, keep=False))
    else:
      self._parallel(per_env)

  def close(self) -> None:
    self._pool.shutdown(wait=False)


_STATE_SPEC = int(mujoco.mjtState.mjSTATE_INTEGRATION)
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


class _StateLayout:
  """Where each MjData field sits in the mjSTATE_INTEGRATION vector: its components
  in bit order, each ``mj_stateSize`` long. Checked against ``mj_getState`` on
  construction, so a MuJoCo that orders them otherwise fails loudly."""

  def __init__(self, m: mujoco.MjModel) -> None:
    self.size = mujoco.mj_stateSize(m, _STATE_SPEC)
    self.slices: dict[str, slice] = {}
    start = 0
    for bit in range(int(mujoco.mjtState.mjNSTATE)):
      component = 1 << bit
      if not _STATE_SPEC & component:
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
    mujoco.mj_getState(m, d, got, _STATE_SPEC)
    for field, sl in self.slices.items():
      want = np.asarray(getattr(d, field), dtype=np.float64).reshape(-1)
      if not np.array_equal(got[sl], want):
        raise RuntimeError(f"mujoco-c backend: {field} is not where expected in state")

  def get(self, m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    out = np.empty(self.size)
    mujoco.mj_getState(m, d, out, _STATE_SPEC)
    return out

  def columns(self, names: tuple[str, ...]) -> np.ndarray:
    """State-vector columns of ``names`` (empty fields skipped), side by side."""
    return np.concatenate(
      [np.arange(self.slices[n].start, self.slices[n].stop) for n in names]
    )


_GEOMETRY_FIELDS = (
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

_RESET_ZERO = (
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

_CONTACT_SOURCES: weakref.WeakValueDictionary = weakref.WeakValueDictionary()
"""id of a MuJoCo Warp ``Data`` -> the ``MujocoCSimulation`` that fills it."""


def sync_contacts(data) -> None:
  """Make the contact list of ``data`` (mjlab's data bridge or MuJoCo Warp ``Data``)
  current. On the mujoco-c backend the list is written only on demand; on the warp
  backend this does nothing."""
  struct = getattr(data, "_struct", data)
  sim = _CONTACT_SOURCES.get(id(struct))
  if sim is not None and sim._wp_data is struct:
    sim.sync_contacts()


class BackendSimulation(Simulation):
  """What mjlab's env builds after ``install()``: the backend the config asks for."""

  def __new__(cls, num_envs: int, cfg: SimulationCfg, *args, **kwargs):
    backend = getattr(cfg, "backend", "warp")
    if backend == "mujoco-c":
      return MujocoCSimulation(num_envs, cfg, *args, **kwargs)
    if backend != "warp":
      raise ValueError(f"unknown physics backend {backend!r}; use warp or mujoco-c")
    return Simulation(num_envs, cfg, *args, **kwargs)


def install() -> None:
  """Make mjlab's ``ManagerBasedRlEnv`` build ``BackendSimulation`` (idempotent)."""
  import mjlab.envs.manager_based_rl_env as rl_env

  rl_env.Simulation = BackendSimulation
