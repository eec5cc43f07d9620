"""``focusnav <verb>``: tasks, train, play, demo, view-sensors, export, bench.

``train`` and ``play`` parse in two stages like mjlab's scripts: first the task id, then
the task's typed config (``--env.scene.num-envs 4096``, ``--agent.max-iterations 10``).
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import asdict, dataclass, field, replace
from datetime import datetime
from pathlib import Path

import tyro
from mjlab.envs import ManagerBasedRlEnvCfg
from mjlab.rl import RslRlOnPolicyRunnerCfg

from focusnav.models.config import Method, StudentModelCfg

USAGE = """usage: focusnav <verb> [args]

verbs:
  tasks                         list task ids
  train <task> [config flags]   train with PPO (see `focusnav train <task> --help`)
  play <task> --checkpoint PATH roll the policy out and report episode metrics
  demo                          small CPU run: train a few iterations, play 4 scenarios
  export --method M --checkpoint PATH
                                ONNX of a student's inference step, checked in onnxruntime
  view-sensors <task>           PNG of a student task's fused LiDAR + depth cloud
  bench env [--json PATH]       env-steps/s against mjlab's G1 rough task
  bench sensors [--json PATH]   ray throughput vs mj_multiRay; student vs oracle env-steps/s
  bench backend [--json PATH]   env-steps/s with MuJoCo Warp and MuJoCo C, physics limit
  bench policy [--json PATH]    student latency (torch, onnxruntime), params, throughput
"""


def _tyro_flags():
  import mjlab

  return mjlab.TYRO_FLAGS


def _task_ids() -> list[str]:
  from mjlab.tasks.registry import list_tasks

  import focusnav.tasks  # noqa: F401

  return [t for t in list_tasks() if t.startswith("FocusNav-")]


def _require_task(argv: list[str], verb: str) -> tuple[str, list[str]]:
  tasks = _task_ids()
  if not argv or argv[0].startswith("-"):
    print(
      f"usage: focusnav {verb} <task> [flags]\nvalid task ids:\n  " + "\n  ".join(tasks)
    )
    raise SystemExit(2)
  if argv[0] not in tasks:
    print(
      f"error: unknown task id '{argv[0]}'. Valid task ids:\n  " + "\n  ".join(tasks)
    )
    raise SystemExit(2)
  return argv[0], argv[1:]


def default_device() -> str:
  import torch

  if torch.cuda.is_available():
    return f"cuda:{int(os.environ.get('LOCAL_RANK', '0'))}"
  return "cpu"


# --- train -----------------------------------------------------------------


@dataclass
class TrainConfig:
  """Train the GuideOracle teacher with PPO (rsl_rl) on an mjlab task."""

  env: ManagerBasedRlEnvCfg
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


def build_env(env_cfg, device: str, clip_actions=None):
  """mjlab env wrapped for rsl_rl."""
  from mjlab.envs import ManagerBasedRlEnv
  from mjlab.rl import RslRlVecEnvWrapper

  return RslRlVecEnvWrapper(ManagerBasedRlEnv(env_cfg, device=device), clip_actions)


def build_runner(env, agent_cfg, log_dir: str | None, device: str):
  from focusnav.learning.runner import OracleRunner

  return OracleRunner(env, asdict(agent_cfg), log_dir, device)


def run_train(task: str, cfg: TrainConfig) -> Path:
  """Train; return the run directory (holds model_<it>.pt checkpoints)."""
  from mjlab.utils.os import dump_yaml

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
  dump_yaml(log_dir / "params" / "env.yaml", asdict(cfg.env))
  dump_yaml(log_dir / "params" / "agent.yaml", asdict(cfg.agent))
  runner = build_runner(env, cfg.agent, str(log_dir), device)
  if cfg.resume:
    runner.load(cfg.resume)
    print(
      f"[focusnav] resumed from {cfg.resume} at iteration {runner.current_learning_iteration}"
    )
  runner.learn(cfg.agent.max_iterations, init_at_random_ep_len=cfg.resume is None)
  env.close()
  return log_dir


def _parse_task_config(argv: list[str], verb: str, cls, play: bool):
  """Stage 1: the task id; stage 2: ``cls`` filled with the task's env and agent configs,
  overridden by typed flags. Returns (task id, parsed config)."""
  from mjlab.tasks.registry import load_env_cfg, load_rl_cfg

  task, rest = _require_task(argv, verb)
  default = cls(env=load_env_cfg(task, play=play), agent=load_rl_cfg(task))
  cfg = tyro.cli(
    cls,
    args=rest,
    default=default,
    prog=f"focusnav {verb} {task}",
    config=_tyro_flags(),
  )
  return task, cfg


def train_main(argv: list[str]) -> None:
  task, cfg = _parse_task_config(argv, "train", TrainConfig, play=False)
  run_train(task, cfg)


# --- play ------------------------------------------------------------------


@dataclass
class PlayConfig:
  """Roll a trained policy out and report the episode metrics."""

  env: ManagerBasedRlEnvCfg
  """Environment config of the task (its -Play variant)."""
  agent: RslRlOnPolicyRunnerCfg
  """Runner config the checkpoint was trained with."""
  checkpoint: str = ""
  """Checkpoint written by ``focusnav train`` (required)."""
  episodes: int = 8
  """Finished episodes to collect."""
  num_envs: int = 4
  device: str | None = None
  json: str | None = None
  """Also write the metrics to this JSON file."""


def _print_progress(done: int, total: int) -> None:
  if done != getattr(_print_progress, "last", None):
    _print_progress.last = done
    print(f"[focusnav] episodes finished: {done}/{total}", flush=True)


def play(env_cfg, agent_cfg, checkpoint: str, episodes: int, device: str):
  """Load ``checkpoint`` into a runner on a fresh env and roll it out."""
  from focusnav.evaluation.rollout import rollout

  env = build_env(env_cfg, device, agent_cfg.clip_actions)
  try:
    runner = build_runner(env, agent_cfg, None, device)
    runner.load(checkpoint, map_location=device)
    policy = runner.get_inference_policy(device)
    max_steps = int(episodes * env.unwrapped.max_episode_length) + 10
    episodes_log, track = rollout(
      env, policy, episodes, max_steps=max_steps, progress=_print_progress
    )
    return episodes_log, track, env
  except BaseException:
    env.close()
    raise


def play_main(argv: list[str]) -> None:
  from focusnav.evaluation.rollout import format_table, summarize
  from focusnav.learning.checkpoint import CheckpointMismatchError

  task, cfg = _parse_task_config(argv, "play", PlayConfig, play=True)
  if not cfg.checkpoint:
    print("error: --checkpoint PATH is required")
    raise SystemExit(2)
  cfg.env.scene.num_envs = cfg.num_envs
  try:
    episodes, _, env = play(
      cfg.env, cfg.agent, cfg.checkpoint, cfg.episodes, cfg.device or default_device()
    )
  except (CheckpointMismatchError, FileNotFoundError) as exc:
    print(f"error: {exc}")
    raise SystemExit(2) from None
  env.close()
  summary = summarize(episodes)
  print(format_table({task: summary}))
  if cfg.json:
    Path(cfg.json).parent.mkdir(parents=True, exist_ok=True)
    Path(cfg.json).write_text(
      json.dumps({"task": task, "summary": summary, "episodes": episodes}, indent=2)
    )


# --- demo ------------------------------------------------------------------


@dataclass
class DemoConfig:
  """Small CPU demo: train the oracle briefly, then play one episode per scenario."""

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


def demo_main(argv: list[str]) -> None:
  from focusnav.evaluation.demo import run_demo

  cfg = tyro.cli(DemoConfig, args=argv, prog="focusnav demo", config=_tyro_flags())
  run_demo(cfg)


# --- bench -----------------------------------------------------------------


_BENCH_USAGE = """usage: focusnav bench env|sensors|backend|policy [--json PATH] [flags]
  env      env-steps/s of the oracle task next to mjlab's G1 rough task
  sensors  LiDAR + depth rays/s next to mj_multiRay; student vs oracle env-steps/s
  backend  oracle env-steps/s on MuJoCo Warp and MuJoCo C, and C physics alone
  policy   student latency, parameters and batch throughput of the four variants"""


_BENCHES = {
  "env": ("focusnav.evaluation.bench", "EnvBenchConfig", "bench_env"),
  "sensors": (
    "focusnav.evaluation.bench_sensors",
    "SensorBenchConfig",
    "bench_sensors",
  ),
  "backend": (
    "focusnav.evaluation.bench_backend",
    "BackendBenchConfig",
    "bench_backend",
  ),
  "policy": ("focusnav.evaluation.bench_policy", "PolicyBenchConfig", "bench_policy"),
}
"""Benchmark name -> (module, config class, function); imported only when run."""


def bench_main(argv: list[str]) -> None:
  if not argv or argv[0] not in _BENCHES:
    print(_BENCH_USAGE)
    raise SystemExit(2)
  import importlib

  module, cfg_name, fn_name = _BENCHES[argv[0]]
  mod = importlib.import_module(module)
  cfg = tyro.cli(
    getattr(mod, cfg_name),
    args=argv[1:],
    prog=f"focusnav bench {argv[0]}",
    config=_tyro_flags(),
  )
  result = getattr(mod, fn_name)(cfg)
  print(json.dumps(result, indent=2))


# --- view-sensors ----------------------------------------------------------


def view_sensors_main(argv: list[str]) -> None:
  from focusnav.evaluation.sensor_view import ViewSensorsConfig, view_sensors

  task, rest = _require_task(argv, "view-sensors")
  cfg = tyro.cli(
    ViewSensorsConfig,
    args=rest,
    prog=f"focusnav view-sensors {task}",
    config=_tyro_flags(),
  )
  try:
    path = view_sensors(task, cfg)
  except ValueError as exc:
    print(f"error: {exc}")
    raise SystemExit(2) from exc
  print(f"wrote {path}")


# --- export ----------------------------------------------------------------


@dataclass
class ExportConfig:
  """Export a student checkpoint's inference step to ONNX and check it in onnxruntime."""

  checkpoint: str
  """Student checkpoint (``focusnav.models.checkpoint.save_student``)."""
  method: Method = "focusnav"
  """Variant the checkpoint must hold: focusnav, wgsca_only, pgca or gallant."""
  model: StudentModelCfg = field(default_factory=StudentModelCfg)
  """Sizes the checkpoint must have (its method comes from ``--method``)."""
  out: str | None = None
  """ONNX file to write; default: the checkpoint's path with ``.onnx``."""
  num_points: int = 4096
  """Points per cloud of the example input (the exported graph takes any P)."""


def export_main(argv: list[str]) -> None:
  from focusnav.deploy.onnx_export import check_onnx, export_onnx
  from focusnav.learning.checkpoint import CheckpointMismatchError
  from focusnav.models.checkpoint import load_student

  cfg = tyro.cli(ExportConfig, args=argv, prog="focusnav export", config=_tyro_flags())
  try:
    model_cfg = replace(cfg.model, method=cfg.method)
    policy = load_student(cfg.checkpoint, model_cfg)
  except (FileNotFoundError, CheckpointMismatchError, ValueError) as exc:
    print(f"error: {exc}")
    raise SystemExit(1) from exc
  out = Path(cfg.out) if cfg.out else Path(cfg.checkpoint).with_suffix(".onnx")
  export_onnx(policy, out, cfg.num_points)
  diff = check_onnx(policy, out, cfg.num_points)
  print(f"wrote {out} ({cfg.method}); onnxruntime vs torch max abs diff {diff:.2e}")


def main(argv: list[str] | None = None) -> None:
  argv = list(sys.argv[1:] if argv is None else argv)
  if not argv or argv[0] in ("-h", "--help"):
    print(USAGE)
    raise SystemExit(0 if argv else 2)
  verb, rest = argv[0], argv[1:]
  if verb == "tasks":
    print("\n".join(_task_ids()))
  elif verb == "train":
    train_main(rest)
  elif verb == "play":
    play_main(rest)
  elif verb == "demo":
    demo_main(rest)
  elif verb == "view-sensors":
    view_sensors_main(rest)
  elif verb == "export":
    export_main(rest)
  elif verb == "bench":
    bench_main(rest)
  else:
    print(f"error: unknown verb '{verb}'\n\n{USAGE}")
    raise SystemExit(2)


if __name__ == "__main__":
  main()
