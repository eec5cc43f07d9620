"""The physics backend choice in a task's simulation config (``--env.sim.backend``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from mjlab.sim.sim import SimulationCfg

Backend = Literal["warp", "mujoco-c"]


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
