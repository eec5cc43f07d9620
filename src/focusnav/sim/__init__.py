"""Physics backends under mjlab's ``Simulation``: MuJoCo Warp (mjlab's) and MuJoCo C."""

from focusnav.sim.config import Backend, NavSimulationCfg, nav_sim_cfg
from focusnav.sim.mujoco_c import MujocoCSimulation, sync_contacts
from focusnav.sim.switch import BackendSimulation, install

__all__ = [
  "Backend",
  "BackendSimulation",
  "MujocoCSimulation",
  "NavSimulationCfg",
  "install",
  "nav_sim_cfg",
  "sync_contacts",
]
