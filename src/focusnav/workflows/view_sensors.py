"""``focusnav view-sensors``: a picture of a student task's fused LiDAR + depth cloud."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from focusnav.workflows.common import choose_backend, default_device


@dataclass
class ViewSensorsConfig:
  """Render the fused LiDAR + depth cloud of a student task after a few steps."""

  steps: int = 10
  """Zero-action env steps before the picture (sensor frames fill in)."""
  env_index: int = 0
  num_envs: int = 1
  seed: int = 0
  backend: str | None = None
  """Physics backend; default mujoco-c on a CPU, warp on a GPU."""
  num_rows: int | None = None
  """Terrain rows (difficulty levels) of the world; None: the task's own."""
  out: str | None = None
  """PNG path; default runs/sensors/<task>-<time>.png."""
  device: str | None = None


def view_sensors(task: str, cfg: ViewSensorsConfig) -> Path:
  """Build ``task`` with ``cfg.num_envs`` envs, step, and draw env ``env_index``'s cloud."""
  import torch
  from mjlab.envs import ManagerBasedRlEnv
  from mjlab.tasks.registry import load_env_cfg

  import focusnav.tasks  # noqa: F401
  from focusnav.cloud_layout import unpack_cloud
  from focusnav.evaluation.sensor_view import plot_cloud

  env_cfg = load_env_cfg(task, play=True)
  if "student" not in env_cfg.observations:
    raise ValueError(f"{task} has no student sensors; use a FocusNav-Student-* task")
  device = cfg.device or default_device()
  env_cfg.scene.num_envs = cfg.num_envs
  env_cfg.seed = cfg.seed
  env_cfg.sim.backend = choose_backend(cfg.backend, device)
  generator = env_cfg.scene.terrain.terrain_generator
  if cfg.num_rows is not None and generator is not None:
    if cfg.num_rows < 1:
      raise ValueError(f"--num-rows must be >= 1, got {cfg.num_rows}")
    generator.num_rows = cfg.num_rows
    env_cfg.scene.terrain.max_init_terrain_level = cfg.num_rows - 1
  env = ManagerBasedRlEnv(env_cfg, device=device)
  try:
    obs, _ = env.reset()
    action = torch.zeros(
      env.num_envs, env.action_manager.total_action_dim, device=env.device
    )
    for i in range(cfg.steps):
      obs, *_ = env.step(action)
      print(f"\r[view-sensors] step {i + 1}/{cfg.steps}", end="", flush=True)
    print()
    points, mask, source = unpack_cloud(obs["student"]["cloud"][cfg.env_index].cpu())
    grid = env_cfg.grid
  finally:
    env.close()
  stamp = datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
  path = Path(cfg.out) if cfg.out else Path("runs/sensors") / f"{task}-{stamp}.png"
  return plot_cloud(
    points.numpy(),
    mask.numpy(),
    source.numpy(),
    grid,
    path,
    f"{task}: fused LiDAR + depth cloud after {cfg.steps} steps (env {cfg.env_index})",
  )
