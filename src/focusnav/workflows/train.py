"""``focusnav train``: PPO on a task (the GuideOracle teacher)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from mjlab.rl import RslRlOnPolicyRunnerCfg

from focusnav.io import write_yaml
from focusnav.tasks.nav.env_cfgs import NavEnvCfg
from focusnav.workflows.common import build_env, build_runner, default_device


@dataclass
class TrainConfig:
  """Train the GuideOracle teacher with PPO (rsl_rl) on an mjlab task."""

  env: NavEnvCfg
  """Environment config of the task."""
  agent: RslRlOnPolicyRunnerCfg
  """PPO runner config (mjlab ``RslRlOnPolicyRunnerCfg``)."""
  log_root: str = "logs"
  """Runs go to ``<log_root>/<experiment_name>/<time>/``."""
  resume: str | None = None
  """Checkpoint to continue from (iteration count and optimiser state)."""
  smoke: bool = False
  """CPU smoke preset: at most 3 short PPO iterations (checks the pipeline, learns nothing)."""
  device: str | None = None
  """Torch/Warp device; default cuda:LOCAL_RANK when CUDA is available, else cpu."""


def run_train(task: str, cfg: TrainConfig) -> Path:
  """Train ``task``; return the run directory (``model_<it>.pt`` checkpoints,
  ``params/{env,agent}.yaml``, tensorboard logs)."""
  from focusnav.tasks.nav.rl_cfg import cpu_smoke

  if cfg.smoke:
    cpu_smoke(cfg.agent)
  device = cfg.device or default_device()
  rank = int(os.environ.get("RANK", "0"))
  cfg.agent.seed += rank  # torchrun: each process samples different episodes
  cfg.env.seed = cfg.agent.seed
  log_dir = (
    Path(cfg.log_root)
    / cfg.agent.experiment_name
    / datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
  ).resolve()
  print(
    f"[focusnav] training {task} on {device}, {cfg.env.scene.num_envs} envs -> {log_dir}"
  )
  env = build_env(cfg.env, device, cfg.agent.clip_actions)
  try:
    write_yaml(cfg.env, log_dir / "params" / "env.yaml")
    write_yaml(cfg.agent, log_dir / "params" / "agent.yaml")
    runner = build_runner(task, env, cfg.agent, str(log_dir), device)
    if cfg.resume:
      runner.load(cfg.resume)
      print(
        f"[focusnav] resumed from {cfg.resume} at iteration "
        f"{runner.current_learning_iteration}"
      )
    runner.learn(cfg.agent.max_iterations, init_at_random_ep_len=cfg.resume is None)
  finally:
    env.close()
  return log_dir
