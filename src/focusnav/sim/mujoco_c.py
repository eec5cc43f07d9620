"""A CPU physics backend for mjlab tasks: MuJoCo C, batched over envs on all cores.

On a machine without a GPU, mjlab steps physics through MuJoCo Warp's CPU path, which
runs on one core. ``MujocoCSimulation`` keeps mjlab's ``Simulation`` (its MuJoCo Warp
model and data stay the storage that entities, sensors and ray casting read through
their cached torch views) and replaces ``step`` and ``forward``: the state is copied
into one ``mujoco.MjData`` per env, ``mj_step`` / ``mj_forward`` run on a persistent
thread pool over contiguous chunks of envs (MuJoCo releases the GIL), and every field
mjlab reads is copied back (float64 -> float32, ``xmat`` [..., 9] -> [..., 3, 3]).

How it plugs into mjlab: ``install()`` swaps the ``Simulation`` name that
``mjlab.envs.manager_based_rl_env`` imported for ``BackendSimulation``, whose
constructor returns this class when the config says ``backend="mujoco-c"`` and
mjlab's own ``Simulation`` otherwise. No mjlab file is changed.

Supports: the FocusNav tasks as configured (moving mocap obstacles, ray sensors,
mjlab contact sensors via ``sensordata``, the contact-list sensor via the copied
contact list), per-env randomised model fields (each worker thread owns an ``MjModel``
copy and writes an env's randomised fields into it before stepping that env), resets
(MuJoCo Warp's reset kernel writes the storage, the next copy-in picks it up), and
NaN: MuJoCo C's auto-reset is disabled, so a diverging env keeps its NaN state and
mjlab's ``nan_detection`` terminates and resets that env only.

Refuses (with a message): a non-CPU device, mesh-variant scenes (per-world geometry).

Private mjlab names relied on (pinned in ``tests/test_mjlab_api.py``):
``mjlab.envs.manager_based_rl_env.Simulation``, ``Simulation._mj_model``,
``Simulation._wp_model`` / ``_wp_data``, ``Simulation.nan_guard``.
"""

from __future__ import annotations

import copy
import math
import os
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
"""State that mjlab writes only at resets and events: copied in for the envs whose
values differ from what the last copy-out wrote (the rest keep MuJoCo C's float64
state)."""

CONTROL_IN = ("ctrl", "mocap_pos", "mocap_quat", "xfrc_applied", "qfrc_applied")
"""Inputs mjlab may write every substep: always copied in."""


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
"""Copied out after each ``step``: what actuators and sensors read between substeps
(mjlab calls ``forward`` before computing observations, which copies ``STATE_OUT``)."""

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


_MODEL_FIELDS = (
  "geom_friction",
  "body_ipos",
  "body_mass",
  "body_subtreemass",
  "body_invweight0",
  "dof_invweight0",
  "actuator_acc0",
)
"""Model fields domain randomisation usually expands (views made up front; others on
first use)."""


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
    self._models = [copy.deepcopy(m) for _ in range(self.num_threads)]
    self._datas = [mujoco.MjData(m) for _ in range(num_envs)]
    bounds = np.linspace(0, num_envs, self.num_threads + 1).round().astype(int)
    self._chunks = [
      (int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True)
    ]
    self._pool = ThreadPoolExecutor(self.num_threads, thread_name_prefix="mujoco-c")
    # Only geoms that can move need their poses copied back.
    static = m.body_weldid[m.geom_bodyid] == 0
    mocap = m.body_mocapid[m.geom_bodyid] >= 0
    self._moving_geoms_np = np.flatnonzero(~static | mocap)
    self._moving_geoms = torch.as_tensor(self._moving_geoms_np)
    names = {*STATE_IN, *CONTROL_IN, *STATE_OUT}
    self._views = {name: wp.to_torch(getattr(self._wp_data, name)) for name in names}
    # numpy views into each MjData / worker MjModel, made once (their memory is fixed).
    self._dviews = {
      name: [getattr(d, name) for d in self._datas]
      for name in {*STATE_IN, *CONTROL_IN, *STATE_OUT}
    }
    self._mviews = [
      {
        name: getattr(mk, name).reshape(-1)
        for name in _MODEL_FIELDS
        if hasattr(mk, name)
      }
      for mk in self._models
    ]
    self._written = {
      name: torch.full_like(self._views[name], math.nan) for name in STATE_IN
    }
    # float64 staging buffers [N, ...] of the outputs (geom fields: moving geoms only);
    # a skipped (non-finite) env keeps its last values there.
    self._buf = {}
    for name in STATE_OUT:
      first = self._dviews[name][0]
      if first.size == 0:
        continue
      if name.startswith("geom_"):
        first = first[self._moving_geoms_np]
      self._buf[name] = np.stack([first] * num_envs).astype(np.float64)
    self._time = wp.to_torch(self._wp_data.time)
    self._contact_geom = wp.to_torch(self._wp_data.contact.geom)
    self._contact_world = wp.to_torch(self._wp_data.contact.worldid)
    self._contact_dist = wp.to_torch(self._wp_data.contact.dist)
    self._contact_pos = wp.to_torch(self._wp_data.contact.pos)
    self._nacon = wp.to_torch(self._wp_data.nacon)
    self._naconmax = self._contact_geom.shape[0]
    self._templates: dict[str, torch.Tensor] = {}
    self._rows_seen: dict[str, torch.Tensor] = {}
    self._rows_cache: dict[str, tuple[np.ndarray, np.ndarray]] | None = None

  # -- sync ----------------------------------------------------------------------

  def _copy_in(self) -> None:
    for name in STATE_IN:
      view = self._views[name]
      if view.numel() == 0:
        continue
      changed = (view != self._written[name]).flatten(1).any(dim=1)
      changed |= ~torch.isfinite(view).flatten(1).all(dim=1)
      ids = torch.nonzero(changed).flatten().tolist()
      if not ids:
        continue
      src = view[ids].double().numpy()
      for row, i in enumerate(ids):
        dst = self._dviews[name][i]
        dst[:] = src[row].reshape(dst.shape)
    for name in CONTROL_IN:
      src = self._views[name].double().numpy()
      if src.size == 0:
        continue
      for i, dst in enumerate(self._dviews[name]):
        dst[:] = src[i].reshape(dst.shape)
    t = self._time.double().numpy()
    for i, d in enumerate(self._datas):
      d.time = float(t[i])

  def _gather(self, i: int, names: tuple[str, ...]) -> None:
    """Env ``i``'s outputs into the float64 staging buffers (run by the workers, so
    these small copies overlap the other workers' physics)."""
    for name in names:
      buf = self._buf.get(name)
      if buf is None:
        continue
      src = self._dviews[name][i]
      buf[i] = src[self._moving_geoms_np] if name.startswith("geom_") else src

  def _copy_out(self, names: tuple[str, ...]) -> None:
    """Staging buffers -> MuJoCo Warp's arrays: one conversion per field."""
    for name in names:
      buf = self._buf.get(name)
      if buf is None:
        continue
      dst = self._views[name]
      if name.startswith("geom_"):
        shape = (self.num_envs, len(self._moving_geoms_np), *dst.shape[2:])
        dst[:, self._moving_geoms] = torch.from_numpy(buf).to(dst.dtype).view(shape)
      else:
        dst.copy_(torch.from_numpy(buf).to(dst.dtype).view(dst.shape))
    times = np.fromiter((d.time for d in self._datas), float, self.num_envs)
    self._time.copy_(torch.from_numpy(times))
    for name in STATE_IN:
      self._written[name].copy_(self._views[name])
    self._copy_contacts()

  def _copy_contacts(self) -> None:
    """The contact list in MuJoCo Warp's layout: all envs' contacts, world ids."""
    counts = [d.ncon for d in self._datas]
    total = sum(counts)
    if total > self._naconmax:
      raise RuntimeError(
        f"mujoco-c backend: {total} contacts exceed the contact buffer "
        f"({self._naconmax}); raise sim.nconmax"
      )
    self._nacon[0] = total
    if total == 0:
      return
    live = [
      (i, d.contact)
      for i, (d, n) in enumerate(zip(self._datas, counts, strict=True))
      if n
    ]
    self._contact_geom[:total] = torch.from_numpy(
      np.concatenate([c.geom for _, c in live])
    )
    world = np.concatenate([np.full(len(c.geom), i, dtype=np.int32) for i, c in live])
    self._contact_world[:total] = torch.from_numpy(world)
    self._contact_dist[:total] = torch.from_numpy(
      np.concatenate([c.dist for _, c in live])
    )
    self._contact_pos[:total] = torch.from_numpy(
      np.concatenate([c.pos for _, c in live])
    )

  def _expanded_model_rows(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Model fields that domain randomisation expanded per env: for each, the flat
    indices that differ from the template model (across envs or from it) and their
    per-env values [N, K]."""
    arrays = {
      name: wp.to_torch(getattr(self._wp_model, name)) for name in self._expanded_fields
    }
    arrays = {k: v for k, v in arrays.items() if v.shape[0] == self.num_envs}
    # Randomisation events write these at startup and resets: reuse the last rows
    # while nothing changed.
    if (
      self._rows_cache is not None
      and all(
        k in self._rows_seen and torch.equal(v, self._rows_seen[k])
        for k, v in arrays.items()
      )
      and set(arrays) == set(self._rows_seen)
    ):
      return self._rows_cache
    out = {}
    for name, arr in arrays.items():
      flat = arr.detach().reshape(self.num_envs, -1)
      template = self._templates.setdefault(
        name,
        torch.as_tensor(getattr(self._mj_model, name), dtype=flat.dtype).reshape(-1),
      )
      differ = (flat != flat[:1]).any(dim=0) | (flat[0] != template)
      idx = torch.nonzero(differ).flatten()
      if idx.numel():
        out[name] = (idx.numpy(), flat[:, idx].double().numpy())
    self._rows_seen = {k: v.clone() for k, v in arrays.items()}
    self._rows_cache = out
    return out

  # -- physics -------------------------------------------------------------------

  def _run(self, fn, out: tuple[str, ...]) -> None:
    self._copy_in()
    rows = self._expanded_model_rows()
    finite = (
      torch.isfinite(self._views["qpos"]).all(-1)
      & torch.isfinite(self._views["qvel"]).all(-1)
    ).tolist()

    def work(k: int) -> None:
      m = self._models[k]
      lo, hi = self._chunks[k]
      for i in range(lo, hi):
        if not finite[i]:
          continue  # keep the NaN state for nan_detection
        for name, (idx, values) in rows.items():
          views = self._mviews[k]
          if name not in views:
            views[name] = getattr(m, name).reshape(-1)
          views[name][idx] = values[i]
        fn(m, self._datas[i])
        self._gather(i, out)

    list(self._pool.map(work, range(self.num_threads)))
    self._copy_out(out)
    for i, ok in enumerate(finite):
      if not ok:
        self._views["qvel"][i] = math.nan

  def step(self) -> None:
    with self.nan_guard.watch(self.data):
      self._run(mujoco.mj_step, SUBSTEP_OUT)

  def forward(self) -> None:
    self._run(mujoco.mj_forward, STATE_OUT)

  def physics_only(self, nsubsteps: int) -> None:
    """``nsubsteps`` x ``mj_step`` + ``mj_forward`` per env, no copies (benchmark)."""

    def work(k: int) -> None:
      m = self._models[k]
      lo, hi = self._chunks[k]
      for i in range(lo, hi):
        for _ in range(nsubsteps):
          mujoco.mj_step(m, self._datas[i])
        mujoco.mj_forward(m, self._datas[i])

    list(self._pool.map(work, range(self.num_threads)))

  def close(self) -> None:
    self._pool.shutdown(wait=False)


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
