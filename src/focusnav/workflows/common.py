"""Pieces every workflow needs: the device, the task ids, the env and the runner."""

from __future__ import annotations

import os

import torch


def default_device() -> str:
  """``cuda:LOCAL_RANK`` when CUDA is available (one process per GPU under torchrun),
  else ``cpu``."""
  if torch.cuda.is_available():
    return f"cuda:{int(os.environ.get('LOCAL_RANK', '0'))}"
  return "cpu"


def choose_backend(backend: str | None, device: str) -> str:
  """``backend`` if given, else the faster physics backend for ``device``: MuJoCo C on
  a CPU, MuJoCo Warp on a GPU."""
  return backend or ("mujoco-c" if device == "cpu" else "warp")


def task_ids() -> list[str]:
  """The registered FocusNav task ids (training and ``-Play`` variants)."""
  from mjlab.tasks.registry import list_tasks

  import focusnav.tasks  # noqa: F401  (registers the tasks)

  return [t for t in list_tasks() if t.startswith("FocusNav-")]


def build_env(env_cfg, device: str, clip_actions: float | None = None):
  """mjlab env of ``env_cfg`` wrapped for rsl_rl (``RslRlVecEnvWrapper``)."""
  from mjlab.envs import ManagerBasedRlEnv
  from mjlab.rl import RslRlVecEnvWrapper

  import focusnav.tasks  # noqa: F401  (the physics backend switch)

  return RslRlVecEnvWrapper(ManagerBasedRlEnv(env_cfg, device=device), clip_actions)


def runner_class(task: str) -> type:
  """The runner the task registered (``register_mjlab_task(runner_cls=...)``); the
  GuideOracle's PPO runner for a task that registered none."""
  from mjlab.tasks.registry import load_runner_cls

  from focusnav.learning.runner import OracleRunner

  return load_runner_cls(task) or OracleRunner


def build_runner(task: str, env, agent_cfg, log_dir: str | None, device: str):
  """The task's runner on ``env`` with the runner config ``agent_cfg``."""
  from dataclasses import asdict

  return runner_class(task)(env, asdict(agent_cfg), log_dir, device)


def sized_task_cfg(
  task: str, num_envs: int, backend: str, num_rows: int | None, play: bool = False
):
  """Task ``task``'s env config at a size: ``num_envs`` envs on ``backend``,
  ``num_rows`` terrain rows, all levels in use (None: the task's own terrain and
  curriculum start)."""
  from mjlab.tasks.registry import load_env_cfg

  cfg = load_env_cfg(task, play=play)
  cfg.scene.num_envs = num_envs
  cfg.sim.backend = backend
  gen = cfg.scene.terrain.terrain_generator
  if num_rows is None or gen is None:
    return cfg
  gen.num_rows = num_rows
  cfg.scene.terrain.max_init_terrain_level = num_rows - 1
  return cfg


def student_task_cfg(
  num_envs: int, backend: str, num_rows: int | None, play: bool = False
):
  """The student task's env config (``FocusNav-Student-Rough-Unitree-G1``) at a size
  (``sized_task_cfg``), as ``focusnav distill`` builds it when ``num_rows`` is None."""
  from focusnav.tasks.nav import STUDENT_ROUGH

  return sized_task_cfg(STUDENT_ROUGH, num_envs, backend, num_rows, play)
