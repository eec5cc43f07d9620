"""How the backend plugs into mjlab: ``install()`` swaps the ``Simulation`` name that
``mjlab.envs.manager_based_rl_env`` imported for ``BackendSimulation``, whose
constructor returns ``MujocoCSimulation`` when the config says ``backend="mujoco-c"``
and mjlab's own ``Simulation`` (as ``WarpSimulation``) otherwise. No mjlab file is changed."""

from __future__ import annotations

from mjlab.sim.sim import Simulation, SimulationCfg

from focusnav.sim.bvh import MeshBoundsMixin
from focusnav.sim.mujoco_c import MujocoCSimulation


class WarpSimulation(MeshBoundsMixin, Simulation):
  """mjlab's MuJoCo Warp ``Simulation`` with complete mesh bounds in its scene BVH
  (``focusnav.sim.bvh``)."""


class BackendSimulation(Simulation):
  """What mjlab's env builds after ``install()``: the backend the config asks for."""

  def __new__(cls, num_envs: int, cfg: SimulationCfg, *args, **kwargs):
    backend = getattr(cfg, "backend", "warp")
    if backend == "mujoco-c":
      return MujocoCSimulation(num_envs, cfg, *args, **kwargs)
    if backend != "warp":
      raise ValueError(f"unknown physics backend {backend!r}; use warp or mujoco-c")
    return WarpSimulation(num_envs, cfg, *args, **kwargs)


def install() -> None:
  """Make mjlab's ``ManagerBasedRlEnv`` build ``BackendSimulation`` (idempotent)."""
  import mjlab.envs.manager_based_rl_env as rl_env

  rl_env.Simulation = BackendSimulation
