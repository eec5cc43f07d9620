"""``make demo``: a small CPU run of the whole oracle pipeline, with pictures."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

from focusnav.io import write_json
from focusnav.workflows.common import choose_backend, default_device

DISCLAIMER = (
  "NOTE: this is a few PPO iterations on a CPU with a handful of envs. It checks the\n"
  "pipeline end to end; it does NOT make a walking policy. The metrics below are those\n"
  "of an untrained robot, not the paper's results. Train on a GPU with\n"
  "`focusnav train FocusNav-Oracle-Rough-Unitree-G1 --env.scene.num-envs 4096`."
)


@dataclass
class DemoConfig:
  """Small CPU demo: train the oracle briefly, then evaluate one episode per scenario
  (with a held-still robot beside it) and write ``report.html``."""

  num_envs: int = 4
  """Training envs."""
  iterations: int = 3
  """PPO iterations (a few CPU iterations do not make a walking policy)."""
  out: str = "runs/demo"
  """Output root; each run writes ``<out>/<time>/``."""
  device: str | None = None
  backend: str | None = None
  """Physics backend (warp or mujoco-c); default mujoco-c on a CPU, warp on a GPU."""
  scenarios: tuple[str, ...] = field(
    default_factory=lambda: (
      "flat-static",
      "flat-dynamic",
      "unstructured-static",
      "unstructured-dynamic",
    )
  )


def run_demo(cfg: DemoConfig) -> Path:
  """Train briefly on the rough world, then evaluate one episode in each scenario.

  Returns the run directory: ``metrics.json``, the training run under ``train/`` and
  the evaluation under ``evaluate/`` (tables, top-down tracks, ``report.html``).
  """
  from mjlab.tasks.registry import load_env_cfg, load_rl_cfg

  from focusnav.evaluation.table import format_summary
  from focusnav.learning.checkpoint import checkpoints_in
  from focusnav.tasks.nav import ORACLE_ROUGH
  from focusnav.workflows.evaluate import EvaluateConfig, run_evaluate, write_outputs
  from focusnav.workflows.train import TrainConfig, run_train

  t0 = time.time()
  device = cfg.device or default_device()
  out = Path(cfg.out) / datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
  out.mkdir(parents=True, exist_ok=True)
  print(DISCLAIMER)

  backend = choose_backend(cfg.backend, device)
  print(f"[demo] physics backend: {backend} on {device}")
  env_cfg = load_env_cfg(ORACLE_ROUGH)
  env_cfg.sim.backend = backend
  env_cfg.scene.num_envs = cfg.num_envs
  assert env_cfg.scene.terrain is not None and env_cfg.scene.terrain.terrain_generator
  env_cfg.scene.terrain.terrain_generator.num_rows = 2
  env_cfg.scene.terrain.max_init_terrain_level = 1
  agent = load_rl_cfg(ORACLE_ROUGH)
  agent.max_iterations = cfg.iterations
  train = TrainConfig(
    env=env_cfg, agent=agent, log_root=str(out / "train"), smoke=True, device=device
  )
  print(f"[demo] 1/2 training {ORACLE_ROUGH} for {cfg.iterations} PPO iterations")
  run_dir = run_train(ORACLE_ROUGH, train)
  checkpoint = checkpoints_in(run_dir)[-1]

  print(f"[demo] 2/2 evaluating it on {len(cfg.scenarios)} scenarios (1 episode each)")
  evaluation = run_evaluate(
    EvaluateConfig(
      policy=(f"oracle={checkpoint}", "stand=scripted:stand"),
      scenarios=tuple(cfg.scenarios),
      episodes=1,
      num_envs=1,
      num_rows=2,
      out=str(out / "evaluate"),
      backend=backend,
      device=device,
    )
  )
  write_outputs(out / "evaluate", note=DISCLAIMER.replace("\n", " "))
  metrics = {
    "note": DISCLAIMER,
    "checkpoint": str(checkpoint),
    "iterations": cfg.iterations,
    "num_envs": cfg.num_envs,
    "device": device,
    "summary": evaluation["summary"],
    "report": str(out / "evaluate" / "report.html"),
    "wall_time_s": round(time.time() - t0, 1),
  }
  write_json(metrics, out / "metrics.json")
  print(format_summary(evaluation["summary"]))
  print(DISCLAIMER)
  print(f"[demo] wrote {out} ({metrics['wall_time_s']} s); open {metrics['report']}")
  return out
