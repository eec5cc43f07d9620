"""``MujocoCSimulation``: mjlab's ``Simulation`` whose ``step``, ``forward`` and
``reset`` run MuJoCo C on all cores (see the package docstring for the design)."""

from __future__ import annotations

import copy
import math
import os
from collections.abc import Callable

import mujoco
import mujoco_warp as mjwarp
import numpy as np
import torch
import warp as wp
from mjlab.sim.sim import Simulation, SimulationCfg

from focusnav.sim.bvh import MeshBoundsMixin
from focusnav.sim.mujoco_c.contacts import ContactList, register_source
from focusnav.sim.mujoco_c.fields import (
  CONTROL_IN,
  GEOMETRY_FIELDS,
  RESET_ZERO,
  STATE_IN,
  STATE_OUT,
  SUBSTEP_OUT,
  FieldBlock,
)
from focusnav.sim.mujoco_c.model_rows import RandomisedRows
from focusnav.sim.mujoco_c.pool import WorkerPool
from focusnav.sim.mujoco_c.sensing import SensorCasting
from focusnav.sim.mujoco_c.state import STATE_SPEC, StateLayout


class MujocoCSimulation(MeshBoundsMixin, Simulation):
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
    # in and out of the worker's data (see the package docstring).
    self._models = [copy.deepcopy(m) for _ in range(self.num_threads)]
    self._datas = [mujoco.MjData(mk) for mk in self._models]
    self._layout = StateLayout(m)
    scratch = mujoco.MjData(m)
    mujoco.mj_resetData(m, scratch)
    self._reset_state = self._layout.get(m, scratch)
    """[S] the integration state of a freshly reset MjData."""
    self._state = np.tile(self._reset_state, (num_envs, 1))
    """[N, S] float64 integration state of every env (mjSTATE_INTEGRATION)."""
    self._pool = WorkerPool(num_envs, self.num_threads)
    # Only geoms that can move need their poses copied back.
    static = m.body_weldid[m.geom_bodyid] == 0
    mocap = m.body_mocapid[m.geom_bodyid] >= 0
    moving = np.flatnonzero(~static | mocap)
    self._rows = {name: moving for name in STATE_OUT if name.startswith("geom_")}
    self._blocks = {
      "substep_out": FieldBlock(self._datas, SUBSTEP_OUT, self._rows),
      "state_out": FieldBlock(self._datas, STATE_OUT, self._rows),
    }
    self._staged = {
      name: np.zeros((num_envs, block.index.shape[1]))
      for name, block in self._blocks.items()
    }
    """[N, K] float64 per output block: what the workers took from each env."""
    names = {*STATE_IN, *CONTROL_IN, *STATE_OUT, *RESET_ZERO, "eq_active"}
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
    self._contacts = ContactList(self._wp_data, num_envs)
    self._randomised = RandomisedRows(m, self._models, num_envs)
    self._check_rows = True
    self._static_bvh: tuple | None = None
    self._casting = SensorCasting(self)
    self._bvh_fit = None
    register_source(self._wp_data, self)

  # -- workers -------------------------------------------------------------------

  @property
  def integration_state(self) -> np.ndarray:
    """[N, S] float64 integration state of every env (mjSTATE_INTEGRATION)."""
    return self._state

  def worker(self, k: int) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """Worker ``k``'s model and data."""
    return self._models[k], self._datas[k]

  def parallel(self, work: Callable[[int, int, int], None]) -> None:
    """``work(k, lo, hi)`` for every chunk [lo, hi) of envs on the workers (k: the
    worker, whose ``MjModel`` and ``MjData`` it uses)."""
    self._pool.run(work)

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

  def _copy_out(self, block: FieldBlock, values: np.ndarray) -> None:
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
    self._contacts.sync()

  # -- physics -------------------------------------------------------------------

  def _run(self, forward: bool) -> None:
    self._copy_in()
    # Model fields are re-read at forward() and at the first sub-step after it: mjlab
    # writes them in events and resets, which run between the decimation loop and
    # forward(); a write inside the loop takes effect at the next env step.
    if forward or self._check_rows or self._randomised.rows is None:
      rows = self._randomised.refresh(self._wp_model, self._expanded_fields)
    else:
      rows = self._randomised.rows
    self._check_rows = forward
    finite = np.isfinite(self._np["qpos"]).all(-1) & np.isfinite(self._np["qvel"]).all(
      -1
    )
    values, targets, others = self._randomised.plan(rows)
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
          contacts.per_env[i] = None
          continue
        if index is not None:
          mem[index] = values[i]  # env i's randomised float64 model fields
        for view, idx, vals in extra:
          view[idx] = vals[i]
        row = state[i]
        set_state(m, d, row, STATE_SPEC)
        physics(m, d)
        if not forward:
          get_state(m, d, row, STATE_SPEC)
        take(take_index, out=staged[i])
        if full:
          contacts.record(i, d)

    self._pool.run(work)
    self._copy_out(out, staged)
    if full:
      contacts.dirty = True

  def _sense_kernel(self) -> None:
    """mjlab's sensing kernels, with two changes on the CPU:

    - Shared-origin ray sensors (the student's LiDAR and depth camera) are cast on
      the workers (``focusnav.sim.mujoco_c.sensing``), not by MuJoCo Warp.
    - The BVH refit is skipped once the BVH has been fit if the rays still cast on
      Warp look for static geoms only (world-welded, not mocap, no randomised
      geometry): the foot-height scan sees the terrain alone, and the stale bounds
      of moving geoms are never tested by rays filtered to other groups.
    """
    ctx = self._sensor_context
    assert ctx is not None
    rc = ctx.render_context
    if ctx.has_cameras:
      super()._sense_kernel()
      self._bvh_fit = rc
      return
    on_warp = []
    for sensor in ctx.raycast_sensors:
      if self._casting.takes(sensor):
        self._casting.cast(sensor)
      else:
        on_warp.append(sensor)
    if not on_warp:
      return
    if not self._sees_static_only(rc, on_warp) or self._bvh_fit is not rc:
      mjwarp.refit_bvh(self.wp_model, self.wp_data, rc)
      self._bvh_fit = rc
    for sensor in on_warp:
      sensor.raycast_kernel(rc=rc)

  def _sees_static_only(self, rc, sensors) -> bool:
    """Whether every geom the rays of ``sensors`` can hit is static."""
    key = (id(rc), tuple(id(s) for s in sensors))
    if self._static_bvh is None or self._static_bvh[0] != key:
      m = self._mj_model
      ids = rc.enabled_geom_ids.numpy()
      groups: set[int] = set()
      for s in sensors:
        inc = s.cfg.include_geom_groups
        groups |= set(range(mujoco.mjNGROUP)) if inc is None else set(inc)
      ids = ids[
        np.isin(np.clip(m.geom_group[ids], 0, mujoco.mjNGROUP - 1), list(groups))
      ]
      body = m.geom_bodyid[ids]
      static = bool(
        ((m.body_weldid[body] == 0) & (m.body_mocapid[body] < 0)).all() and not m.nflex
      )
      self._static_bvh = (key, static)
    moved = {f for f in self.expanded_fields if f.startswith(GEOMETRY_FIELDS)}
    return self._static_bvh[1] and not moved

  def static_world(self, groups: tuple[int, ...], user: str):
    """The static geoms of ``groups`` as the CPU ray caster's ``StaticWorld`` (static
    cylinders tessellated to ``CURVED_TOLERANCE``), for vertical or any other rays of
    their own origins; None (with one warning naming ``user``) where it cannot take
    them: no embreex, geometry randomised per env, a geom type it does not support."""
    return self._casting.static_world(groups, user)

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
    for name in RESET_ZERO:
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
      self._contacts.clear(i)

  def close(self) -> None:
    self._pool.shutdown()
