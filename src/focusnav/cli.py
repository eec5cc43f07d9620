"""``focusnav <verb>``: parses the command line and dispatches to ``focusnav.workflows``
(and ``focusnav.bench``); no work is done here.

``train`` and ``play`` parse in two stages like mjlab's scripts: first the task id, then
the task's typed config (``--env.scene.num-envs 4096``, ``--agent.max-iterations 10``).
"""

from __future__ import annotations

import ast
import json
import sys
from pathlib import Path

import tyro

from focusnav.bench import BENCHES

USAGE = (
  """usage: focusnav <verb> [args]

verbs:
  tasks                         list task ids
  train <task> [config flags]   train with PPO (see `focusnav train <task> --help`)
  play <task> --checkpoint PATH | --policy pilot|loco:VX,VY,WZ [--video F.mp4] [--viewer True]
                                roll a policy out and report episode metrics
  distill <student task> --teacher PATH [--method M]
                                DAgger from an oracle checkpoint into a student (eq. 15)
  gait <student task> [--out DIR] [--gait.iterations N]
                                the student's GRU learns the pilot's gait, blind (DAgger
                                without sensors); distill --init-gait starts from it
  demo                          small CPU run: train a few iterations, play 4 scenarios
  export --checkpoint PATH [--method M]
                                ONNX of a student's (or the oracle's) inference step with
                                its deploy metadata, checked in onnxruntime
  sim2sim --onnx PATH [--scenario NAME] [--episodes N] [--compare CKPT] [--video F]
                                the exported policy in plain MuJoCo (mj_multiRay sensors)
  deploy --prior fastsac|--onnx PATH [--robot sim-dds|g1] [--interface eth0]
                                a policy on a G1 over DDS (by default the simulated one)
  sim-robot [--duration-s S]    a simulated G1 behind DDS on the loopback interface
  view-sensors <task>           PNG of a student task's fused LiDAR + depth cloud
  view-scenario <name>          top-down PNG of an evaluation scenario's world
  dataset [--out DIR]           perception frames (student sensors + labels), resumable
  curves RUN_DIR [OUT.png]      reward and episode-length curves of a training run
  pretrain [--dataset DIR]      train the student's perception (L_t + L_p) on a dataset
  evaluate-perception --checkpoint PATH
                                held-out traversability and waypoint metrics (+ Fig. 6)
  label-agreement [--scenario S] [--supersample 1 3]
                                share of obstacle points in cells labelled free
  feasibility [--scenario S] [--seeds 0 1 2] [--records EPISODES.jsonl ...]
                                which episodes a disc robot at the prior's top speed
                                can finish in time without touching a moving obstacle
  compare-perception --runs DIR ... [--heldout NAME ...] [--out DIR]
                                pretraining runs side by side: table, curves, data size
  evaluate --policy METHOD=PATH[,PATH] [--scenarios ...] [--episodes N] [--seeds S ...]
                                Table 1 / Fig. 11: per-episode records, summary, tables
  reward-audit [--task T] [--behaviours pilot stand ...] [--num-envs B]
                                each reward term's return per episode for scripted
                                behaviours on the same episodes
  imitation --teacher PATH --students PATH ...
                                relative imitation error of students on a teacher roll-out
  pipeline [--preset smoke|cpu|paper] [--out DIR]
                                teacher -> pretraining -> distillation -> evaluation
  analyze DIR [--reference paper] [--partial OUT]
                                redraw an evaluation's tables, figures and report.html
                                (--partial: of a stopped one's records so far, in OUT)
  bench NAME [--json PATH]      benchmarks: """
  + ", ".join(BENCHES)
  + "\n"
)


def _tyro_flags():
  import mjlab

  return mjlab.TYRO_FLAGS


def _fail(message: str, code: int = 2):
  print(f"error: {message}")
  raise SystemExit(code)


def _require_task(argv: list[str], verb: str) -> tuple[str, list[str]]:
  from focusnav.workflows.common import task_ids

  tasks = task_ids()
  if not argv or argv[0].startswith("-"):
    print(
      f"usage: focusnav {verb} <task> [flags]\nvalid task ids:\n  " + "\n  ".join(tasks)
    )
    raise SystemExit(2)
  if argv[0] not in tasks:
    _fail(f"unknown task id '{argv[0]}'. Valid task ids:\n  " + "\n  ".join(tasks))
  return argv[0], argv[1:]


def _parse_task_config(argv: list[str], verb: str, cls, play: bool, agent: bool = True):
  """Stage 1: the task id; stage 2: ``cls`` filled with the task's env config (and its
  agent config, where ``agent``), overridden by typed flags. Returns (task id,
  parsed config)."""
  from mjlab.tasks.registry import load_env_cfg, load_rl_cfg

  task, rest = _require_task(argv, verb)
  env = load_env_cfg(task, play=play)
  default = cls(env=env, agent=load_rl_cfg(task)) if agent else cls(env=env)
  cfg = tyro.cli(
    cls,
    args=rest,
    default=default,
    prog=f"focusnav {verb} {task}",
    config=_tyro_flags(),
  )
  _pick_backend(cfg, rest)
  return task, cfg


BACKEND_FLAG = "--env.sim.backend"


def _pick_backend(cfg, argv: list[str]) -> None:
  """Without ``--env.sim.backend``: the faster physics backend for the run's device
  (MuJoCo C on a CPU, Warp on a GPU, as ``evaluate`` picks), said in one line."""
  if any(a == BACKEND_FLAG or a.startswith(BACKEND_FLAG + "=") for a in argv):
    return
  from focusnav.workflows.common import choose_backend, default_device

  device = getattr(cfg, "device", None) or default_device()
  cfg.env.sim.backend = choose_backend(None, device)
  print(
    f"[focusnav] physics backend: {cfg.env.sim.backend} on {device} "
    f"({BACKEND_FLAG} warp|mujoco-c to choose)"
  )


def _split_literals(argv: list[str]) -> list[str]:
  """A value written as a Python tuple or list (``'(16, 256)'``, the form older
  commands used) becomes the words the shell form takes (``16 256``)."""
  out = []
  for token in argv:
    if token[:1] in "([" and token[-1:] in ")]":
      try:
        value = ast.literal_eval(token)
      except (ValueError, SyntaxError):
        value = None
      if isinstance(value, tuple | list):
        out.extend(str(v) for v in value)
        continue
    out.append(token)
  return out


def _parse(cls, argv: list[str], prog: str):
  """A verb's config from its flags. Lists are words as the shell gives them
  (``--scenarios a b``, ``--num-envs 16 256``); a Python tuple (``'(16, 256)'``)
  is taken too. Booleans are ``--flag True|False``."""
  return tyro.cli(
    cls,
    args=_split_literals(argv),
    prog=f"focusnav {prog}",
    config=(tyro.conf.AvoidSubcommands, tyro.conf.FlagConversionOff),
  )


def train_main(argv: list[str]) -> None:
  from focusnav.workflows.train import TrainConfig, run_train

  task, cfg = _parse_task_config(argv, "train", TrainConfig, play=False)
  run_train(task, cfg)


def play_main(argv: list[str]) -> None:
  import os

  if any(a.startswith("--video") for a in argv) and not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is first imported
  from focusnav.evaluation.rollout import format_table
  from focusnav.io import CheckpointMismatchError
  from focusnav.workflows.play import PlayConfig, run_play

  task, cfg = _parse_task_config(argv, "play", PlayConfig, play=True)
  try:
    result = run_play(task, cfg)
  except (CheckpointMismatchError, FileNotFoundError, ValueError, RuntimeError) as exc:
    _fail(str(exc))
  print(format_table({task: result["summary"]}))


def distill_main(argv: list[str]) -> None:
  from focusnav.io import CheckpointMismatchError
  from focusnav.workflows.distill import DistillConfig, run_distill

  task, cfg = _parse_task_config(argv, "distill", DistillConfig, False, agent=False)
  try:
    run_dir = run_distill(task, cfg)
  except (CheckpointMismatchError, FileNotFoundError, ValueError) as exc:
    _fail(str(exc), code=1)
  print(f"[focusnav] distillation run: {run_dir}")


def gait_main(argv: list[str]) -> None:
  from focusnav.io import CheckpointMismatchError
  from focusnav.workflows.gait import GaitConfig, run_gait

  _, cfg = _parse_task_config(argv, "gait", GaitConfig, False, agent=False)
  try:
    path = run_gait(cfg)
  except (CheckpointMismatchError, FileNotFoundError, ValueError) as exc:
    _fail(str(exc), code=1)
  print(f"[focusnav] gait checkpoint: {path}")


def demo_main(argv: list[str]) -> None:
  import os

  if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")  # the pilot's MP4, before mujoco loads
  from focusnav.workflows.demo import DemoConfig, run_demo

  run_demo(_parse(DemoConfig, argv, "demo"))


def bench_main(argv: list[str]) -> None:
  import importlib

  if not argv or argv[0] not in BENCHES:
    lines = [f"  {name:8s} {entry[3]}" for name, entry in BENCHES.items()]
    print("usage: focusnav bench NAME [--json PATH] [flags]\n" + "\n".join(lines))
    raise SystemExit(2)
  module, cfg_name, fn_name, _ = BENCHES[argv[0]]
  mod = importlib.import_module(module)
  cfg = _parse(getattr(mod, cfg_name), argv[1:], f"bench {argv[0]}")
  print(json.dumps(getattr(mod, fn_name)(cfg), indent=2))


def view_sensors_main(argv: list[str]) -> None:
  from focusnav.workflows.view_sensors import ViewSensorsConfig, view_sensors

  task, rest = _require_task(argv, "view-sensors")
  cfg = _parse(ViewSensorsConfig, rest, f"view-sensors {task}")
  try:
    path = view_sensors(task, cfg)
  except ValueError as exc:
    _fail(str(exc))
  print(f"wrote {path}")


def view_scenario_main(argv: list[str]) -> None:
  from focusnav.terrains.presets import SCENARIOS
  from focusnav.workflows.view_scenario import ViewScenarioConfig, view_scenario

  if not argv or argv[0].startswith("-"):
    print(
      "usage: focusnav view-scenario NAME [flags]\nscenarios:\n  "
      + "\n  ".join(SCENARIOS)
    )
    raise SystemExit(2)
  if argv[0] not in SCENARIOS:
    _fail(
      f"unknown scenario '{argv[0]}'. Valid scenarios:\n  " + "\n  ".join(SCENARIOS)
    )
  cfg = _parse(ViewScenarioConfig, argv[1:], f"view-scenario {argv[0]}")
  print(f"wrote {view_scenario(argv[0], cfg)}")


def export_main(argv: list[str]) -> None:
  from focusnav.io import CheckpointMismatchError
  from focusnav.workflows.export import ExportConfig, run_export

  cfg = _parse(ExportConfig, argv, "export")
  try:
    out, diff = run_export(cfg)
  except (FileNotFoundError, CheckpointMismatchError, ValueError) as exc:
    _fail(str(exc), code=1)
  print(f"wrote {out}; onnxruntime vs torch max abs diff {diff:.2e}")


def sim2sim_main(argv: list[str]) -> None:
  import os

  from focusnav.deploy.safety import SafetyStop
  from focusnav.io import CheckpointMismatchError
  from focusnav.workflows.sim2sim import Sim2SimConfig, format_summary, run_sim2sim

  cfg = _parse(Sim2SimConfig, argv, "sim2sim")
  if cfg.video and not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering, headless
  try:
    summary = run_sim2sim(cfg)
  except (CheckpointMismatchError, FileNotFoundError, ValueError, SafetyStop) as exc:
    _fail(str(exc), code=1)
  if cfg.export_only:
    print(f"wrote {summary['scene']}")
    return
  print(format_summary(summary))
  print(f"[focusnav] wrote {cfg.out}: episodes.jsonl, summary.json")


def deploy_main(argv: list[str]) -> None:
  from focusnav.deploy.unitree import RobotMismatchError
  from focusnav.workflows.deploy import DeployConfig, run_deploy

  cfg = _parse(DeployConfig, argv, "deploy")
  try:
    record = run_deploy(cfg)
  except (FileNotFoundError, ValueError, RobotMismatchError, RuntimeError) as exc:
    _fail(str(exc), code=1)
  loop = record["loop"]
  print(
    f"[deploy] {loop['steps']} steps in {loop['duration_s']:.1f} s; "
    f"stop: {loop['stop_reason'] or 'duration reached'}; hand-over: {loop['handover']}"
  )
  print(f"[deploy] wrote {cfg.out}/deploy.json")


def sim_robot_main(argv: list[str]) -> None:
  from focusnav.workflows.deploy import SimRobotConfig, run_sim_robot

  cfg = _parse(SimRobotConfig, argv, "sim-robot")
  try:
    summary = run_sim_robot(cfg)
  except (FileNotFoundError, ValueError, RuntimeError) as exc:
    _fail(str(exc), code=1)
  print(json.dumps(summary))


def dataset_main(argv: list[str]) -> None:
  from focusnav.perception.dataset import DatasetError
  from focusnav.workflows.dataset import DatasetConfig, make_dataset

  cfg = _parse(DatasetConfig, argv, "dataset")
  try:
    path = make_dataset(cfg)
  except (DatasetError, ValueError) as exc:
    _fail(str(exc), code=1)
  print(f"wrote {path}")


def pretrain_main(argv: list[str]) -> None:
  from focusnav.perception.dataset import DatasetError
  from focusnav.workflows.pretrain import PretrainConfig, run_pretrain

  cfg = _parse(PretrainConfig, argv, "pretrain")
  try:
    metrics = run_pretrain(cfg)
  except (DatasetError, FileNotFoundError, ValueError) as exc:
    _fail(str(exc), code=1)
  print(json.dumps(metrics, indent=2))


def evaluate_perception_main(argv: list[str]) -> None:
  from focusnav.io import CheckpointMismatchError
  from focusnav.perception.dataset import DatasetError
  from focusnav.workflows.evaluate_perception import (
    EvaluatePerceptionConfig,
    evaluate_perception,
  )

  cfg = _parse(EvaluatePerceptionConfig, argv, "evaluate-perception")
  try:
    report = evaluate_perception(cfg)
  except (CheckpointMismatchError, DatasetError, FileNotFoundError, ValueError) as exc:
    _fail(str(exc), code=1)
  print(json.dumps(report, indent=2))


def compare_perception_main(argv: list[str]) -> None:
  from focusnav.workflows.compare_perception import (
    ComparePerceptionConfig,
    compare_perception,
  )

  cfg = _parse(ComparePerceptionConfig, argv, "compare-perception")
  try:
    written = compare_perception(cfg)
  except (FileNotFoundError, ValueError) as exc:
    _fail(str(exc), code=1)
  for kind, path in written.items():
    print(f"[focusnav] {kind}: {path}")


def evaluate_main(argv: list[str]) -> None:
  from focusnav.evaluation.table import format_summary
  from focusnav.io import CheckpointMismatchError
  from focusnav.workflows.evaluate import EvaluateConfig, run_evaluate

  cfg = _parse(EvaluateConfig, argv, "evaluate")
  try:
    result = run_evaluate(cfg)
  except (CheckpointMismatchError, FileNotFoundError, ValueError, RuntimeError) as exc:
    _fail(str(exc), code=1)
  print(format_summary(result["summary"]))
  print(f"[focusnav] wrote {cfg.out}: episodes.jsonl, summary.json, table.md/.csv/.tex")


def reward_audit_main(argv: list[str]) -> None:
  from focusnav.workflows.reward_audit import RewardAuditConfig, run_reward_audit

  cfg = _parse(RewardAuditConfig, argv, "reward-audit")
  try:
    run_reward_audit(cfg)
  except (FileNotFoundError, ValueError) as exc:
    _fail(str(exc), code=1)
  print((Path(cfg.out) / "audit.md").read_text())
  print(f"[focusnav] wrote {cfg.out}: audit.json, audit.md")


def label_agreement_main(argv: list[str]) -> None:
  from focusnav.workflows.label_agreement import (
    LabelAgreementConfig,
    agreement_table,
    label_agreement,
  )

  cfg = _parse(LabelAgreementConfig, argv, "label-agreement")
  try:
    report = label_agreement(cfg)
  except ValueError as exc:
    _fail(str(exc), code=1)
  print(agreement_table(report))
  if cfg.json:
    print(f"[focusnav] wrote {cfg.json}")


def feasibility_main(argv: list[str]) -> None:
  from focusnav.workflows.feasibility import (
    FeasibilityConfig,
    format_summary,
    run_feasibility,
  )

  cfg = _parse(FeasibilityConfig, argv, "feasibility")
  try:
    summary = run_feasibility(cfg)
  except (FileNotFoundError, ValueError) as exc:
    _fail(str(exc), code=1)
  print(format_summary(summary))
  print(f"[focusnav] wrote {cfg.out}: episodes.jsonl, summary.json")


def imitation_main(argv: list[str]) -> None:
  from focusnav.io import CheckpointMismatchError
  from focusnav.workflows.imitation import ImitationConfig, run_imitation

  cfg = _parse(ImitationConfig, argv, "imitation")
  try:
    result = run_imitation(cfg)
  except (CheckpointMismatchError, FileNotFoundError, ValueError) as exc:
    _fail(str(exc), code=1)
  print(json.dumps(result, indent=2))


def pipeline_main(argv: list[str]) -> None:
  from focusnav.io import CheckpointMismatchError
  from focusnav.workflows.pipeline import PipelineConfig, run_pipeline

  cfg = _parse(PipelineConfig, argv, "pipeline")
  try:
    state = run_pipeline(cfg)
  except (CheckpointMismatchError, FileNotFoundError, ValueError) as exc:
    _fail(str(exc), code=1)
  if cfg.publish_only:
    return
  evaluation = state["stages"].get("evaluate")
  if evaluation is None:  # --seeds or --eval-scenarios: a share, the rest elsewhere
    print(f"[pipeline] this share is done: {cfg.out}/pipeline.json")
  else:
    print(f"[pipeline] done: {cfg.out}/pipeline.json; report {evaluation['report']}")


def analyze_main(argv: list[str]) -> None:
  from focusnav.workflows.evaluate import write_outputs, write_partial

  usage = (
    "usage: focusnav analyze EVALUATION_DIR [--reference paper] [--partial OUT_DIR]"
  )
  if len(argv) < 1 or argv[0].startswith("-"):
    print(usage)
    raise SystemExit(2)
  reference = "paper" if "--reference" in argv and "paper" in argv else "none"
  partial = None
  if "--partial" in argv:
    i = argv.index("--partial")
    if i + 1 >= len(argv) or argv[i + 1].startswith("-"):
      print(usage)
      raise SystemExit(2)
    partial = argv[i + 1]
  try:
    if partial is None:
      figures, where = write_outputs(argv[0], reference=reference), argv[0]
    else:
      result, figures = write_partial(argv[0], partial, reference=reference)
      where = partial
      done = result["partial"]
      print(f"[focusnav] {done['episodes']} of {done['expected']} episodes so far")
  except (FileNotFoundError, ValueError) as exc:
    _fail(str(exc), code=1)
  count = sum(len(v) for v in figures.values())
  print(f"[focusnav] {where}: tables, {count} figures, report.html")


def curves_main(argv: list[str]) -> None:
  from focusnav.evaluation.curves import plot_curves

  usage = "usage: focusnav curves RUN_DIR [OUT.png | --out OUT.png]"
  args = list(argv)
  if len(args) >= 3 and args[1] == "--out":
    args = [args[0], args[2], *args[3:]]
  if not 1 <= len(args) <= 2 or any(a.startswith("-") for a in args):
    print(usage)
    raise SystemExit(2)
  out = args[1] if len(args) > 1 else str(Path(args[0]) / "curves.png")
  try:
    print(f"wrote {plot_curves(args[0], out, title=str(args[0]))}")
  except FileNotFoundError as exc:
    _fail(str(exc), code=1)


def tasks_main(argv: list[str]) -> None:
  from focusnav.workflows.common import task_ids

  del argv
  print("\n".join(task_ids()))


VERBS = {
  "tasks": tasks_main,
  "train": train_main,
  "distill": distill_main,
  "gait": gait_main,
  "play": play_main,
  "demo": demo_main,
  "view-sensors": view_sensors_main,
  "view-scenario": view_scenario_main,
  "export": export_main,
  "dataset": dataset_main,
  "sim2sim": sim2sim_main,
  "deploy": deploy_main,
  "sim-robot": sim_robot_main,
  "curves": curves_main,
  "pretrain": pretrain_main,
  "evaluate-perception": evaluate_perception_main,
  "compare-perception": compare_perception_main,
  "label-agreement": label_agreement_main,
  "feasibility": feasibility_main,
  "evaluate": evaluate_main,
  "analyze": analyze_main,
  "pipeline": pipeline_main,
  "imitation": imitation_main,
  "reward-audit": reward_audit_main,
  "bench": bench_main,
}


def repeated_flag(argv: list[str]) -> str | None:
  """The first ``--flag`` given twice in ``argv`` (``--flag=value`` counts as
  ``--flag``), or None. tyro keeps the last occurrence, so ``--policy a=X --policy
  b=Y`` would silently evaluate ``b`` alone; a list takes its words after one flag."""
  seen = set()
  for token in argv:
    if token == "--":
      break
    if not token.startswith("--") or len(token) == 2:
      continue
    name = token.split("=", 1)[0]
    if name in seen:
      return name
    seen.add(name)
  return None


def main(argv: list[str] | None = None) -> None:
  argv = list(sys.argv[1:] if argv is None else argv)
  if not argv or argv[0] in ("-h", "--help"):
    print(USAGE)
    raise SystemExit(0 if argv else 2)
  verb, rest = argv[0], argv[1:]
  if verb not in VERBS:
    print(f"error: unknown verb '{verb}'\n\n{USAGE}")
    raise SystemExit(2)
  flag = repeated_flag(rest)
  if flag is not None:
    _fail(
      f"{flag} is given twice: the second would replace the first. A list takes "
      f"its words after one flag ({flag} A B)"
    )
  VERBS[verb](rest)


if __name__ == "__main__":
  main()
