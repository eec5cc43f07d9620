"""``focusnav view-scenario NAME``: a top-down picture of a scenario's world."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from focusnav.workflows.common import choose_backend, default_device


@dataclass
class ViewScenarioConfig:
  """Draw one env tile of a scenario from above: ground heights, static obstacles,
  the moving obstacles' tracks over a few seconds, start and goal."""

  seconds: float = 4.0
  """How long the moving obstacles are followed [s] (at most: until the robot, which
  is given zero actions, falls)."""
  env_index: int = 0
  num_envs: int = 1
  seed: int = 0
  out: str | None = None
  """PNG path; default runs/scenarios/<name>.png."""
  device: str | None = None
  backend: str | None = None
  """Physics backend; default mujoco-c on a CPU, warp on a GPU."""


def view_scenario(name: str, cfg: ViewScenarioConfig) -> Path:
  """Build scenario ``name``, follow it for ``cfg.seconds`` with a standing robot,
  and write the picture. Returns the PNG's path."""
  import torch
  from mjlab.envs import ManagerBasedRlEnv

  import focusnav.tasks  # noqa: F401  (the physics backend switch)
  from focusnav.evaluation.rollout import Track
  from focusnav.evaluation.topdown import plot_topdown, tile_heightmap
  from focusnav.tasks.nav.env_cfgs import GOAL, scenario_env_cfg
  from focusnav.terrains.presets import SCENARIOS

  env_cfg = scenario_env_cfg(name, num_envs=cfg.num_envs, num_rows=1)
  device = cfg.device or default_device()
  env_cfg.sim.backend = choose_backend(cfg.backend, device)
  env_cfg.seed = cfg.seed
  env = ManagerBasedRlEnv(env_cfg, device=device)
  try:
    env.reset()
    term = env.command_manager.get_term(GOAL)
    k = cfg.env_index
    names = list(term.cfg.obstacle_names)
    track = Track(obstacles_xy={n: [] for n in names})
    track.start_xy = term.start_w[k, :2].cpu().numpy().copy()
    track.goal_xy = term.goal_w[k, :2].cpu().numpy().copy()
    action = torch.zeros(
      env.num_envs, env.action_manager.total_action_dim, device=device
    )
    for _ in range(max(1, int(cfg.seconds / env.step_dt))):
      for n in names:
        track.obstacles_xy[n].append(env.scene[n].pos_w[k, :2].cpu().numpy().copy())
      _, _, terminated, timed_out, _ = env.step(action)
      if bool(terminated[k] | timed_out[k]):  # the episode is over: new trajectories
        break
    heights, pillars, extent = tile_heightmap(env, k, term.cfg.tile_half)
  finally:
    env.close()
  path = Path(cfg.out) if cfg.out else Path("runs/scenarios") / f"{name}.png"
  path.parent.mkdir(parents=True, exist_ok=True)
  title = f"{name}: {SCENARIOS[name].description}"
  plot_topdown(path, heights, pillars, extent, track, title)
  return path
