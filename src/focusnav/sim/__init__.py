"""Physics backends under mjlab's ``Simulation``: MuJoCo Warp (mjlab's) and MuJoCo C."""

from focusnav.sim.mujoco_c import (
  BackendSimulation,
  MujocoCSimulation,
  NavSimulationCfg,
  install,
  nav_sim_cfg,
  sync_contacts,
)

__all__ = [
  "BackendSimulation",
  "MujocoCSimulation",
  "NavSimulationCfg",
  "install",
  "nav_sim_cfg",
  "sync_contacts",
]
