"""``focusnav pipeline``: teacher (PPO) -> perception data and pretraining ->
distillation of each method -> evaluation, in one run folder.

Each stage writes into its own subfolder of ``--out`` and is recorded in
``pipeline.json`` when it finishes (what it wrote, how long it took). A rerun skips
finished stages and continues an interrupted one from its last checkpoint: PPO and
DAgger from their ``model_<it>.pt``, the dataset shard by shard, pretraining from its
checkpoint, the evaluation from its episode records.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Literal

from focusnav.evaluation.table import FIG11_SCENES
from focusnav.workflows.common import choose_backend, default_device
from focusnav.workflows.pipeline_presets import PRESETS, PipelinePreset
from focusnav.workflows.pipeline_publish import (
  FIG11,
  _evaluation_folders,
  _publish_evaluations,
  _published_policies,
  campaign_pilot_version,
)

STATE = "pipeline.json"
LOCK = "pipeline.lock"
"""Held while ``pipeline.json`` is written (runs sharing a folder with ``--seeds``)."""


@dataclass
class PipelineConfig:
  """The whole pipeline from teacher to evaluated students, resumable by stage."""

  preset: Literal["smoke", "cpu", "students-cpu", "paper"] = "smoke"
  out: str = "runs/pipeline"
  """Run folder: teacher/, dataset/, pretrain/, distill/<method>/, evaluate/,
  pipeline.json."""
  methods: tuple[str, ...] = ("focusnav", "wgsca_only", "pgca", "gallant")
  """Student variants distilled and evaluated."""
  head: Literal["mlp", "prior"] | None = None
  """The students' action head, in place of the preset's (``PipelinePreset.head``).
  One run folder holds one kind."""
  teacher_head: Literal["mlp", "prior"] | None = None
  """The teacher's action head, in place of the preset's
  (``PipelinePreset.teacher_head``); a resumed teacher keeps its checkpoint's."""
  head_lr: float = 0.0
  """Learning rate of a ``prior`` head's network in the gait and the distillation
  (0: held fixed)."""
  steer_dock: float | None = None
  """The steering law's docking radius [m] (``distill --steer-dock``), in place of
  the preset's (``PipelinePreset.steer_dock``)."""
  seed: int = 0
  backend: str | None = None
  """Physics backend; default mujoco-c on a CPU, warp on a GPU."""
  device: str | None = None
  kickstart: str | None = None
  """``pilot``: the teacher is kickstarted from the pilot (``focusnav train
  --kickstart``, with the preset's schedule)."""
  init: str | None = None
  """A ``focusnav pretrain`` checkpoint for the students instead of the preset's
  dataset and pretraining stages (or its ``init``)."""
  publish_only: bool = False
  """Only copy the newest checkpoint of every stage to the preset's ``publish``
  folder (before committing it, at the end of a session), and return."""
  eval_scenarios: tuple[str, ...] = ()
  """Evaluate only these of the preset's scenarios, once every stage before is done;
  empty: all. Runs sharing the folder can split the evaluation, each with its own
  scenarios (their episode records go to one file); a run without it then runs what
  is missing and writes the table of every scenario."""
  seeds: tuple[int, ...] = ()
  """Training seeds (``0 .. training_seeds - 1``) this run does; empty: all of them,
  then the evaluation. With a subset, the evaluation is left to a run of all seeds:
  processes (or machines sharing the folder) can split a campaign's seeds, each with
  its own ``--seeds``, in one ``--out``. With ``--eval-scenarios`` too, seeds
  ``0 .. j - 1`` (whole) are evaluated on those scenarios while later seeds train;
  the run of all seeds then adds only what is missing."""


def recipe_changes(cfg: PipelineConfig, p) -> list[str]:
  """The flags of ``cfg`` that make its students differ from those preset ``p``
  publishes (``--init``, ``--head``, ``--head-lr``, ``--kickstart``, ``--teacher-head``
  away from the preset's): such a run's checkpoints and records are not the
  preset's, so it must neither restore the published ones nor overwrite them."""
  out = []
  if cfg.init is not None and cfg.init != p.init:
    out.append(f"--init {cfg.init}")
  if cfg.head is not None and cfg.head != p.head:
    out.append(f"--head {cfg.head}")
  if cfg.teacher_head is not None and cfg.teacher_head != p.teacher_head:
    out.append(f"--teacher-head {cfg.teacher_head}")
  if cfg.head_lr != 0.0:
    out.append(f"--head-lr {cfg.head_lr:g}")
  if cfg.steer_dock is not None and cfg.steer_dock != p.steer_dock:
    out.append(f"--steer-dock {cfg.steer_dock:g}")
  if cfg.kickstart is not None:
    out.append(f"--kickstart {cfg.kickstart}")
  return out


def _load_state(out: Path, cfg: PipelineConfig) -> dict:
  path = out / STATE
  if path.is_file():
    state = json.loads(path.read_text())
    if state.get("preset") != cfg.preset:
      raise ValueError(
        f"{out} holds a pipeline of preset {state.get('preset')!r}, not "
        f"{cfg.preset!r}; use another --out"
      )
    held = state.get("config", {}).get("kickstart")
    if held != cfg.kickstart:
      raise ValueError(
        f"{out} holds a pipeline with --kickstart {held}, not {cfg.kickstart}; "
        "use the same flag or another --out"
      )
    held = state.get("config", {}).get("init")
    if held != cfg.init:
      raise ValueError(
        f"{out} holds a pipeline with --init {held}, not {cfg.init}; use the same "
        "flag or another --out"
      )
    held = state.get("config", {}).get("steer_dock")
    if held != cfg.steer_dock:
      raise ValueError(
        f"{out} holds a pipeline with --steer-dock {held}, not {cfg.steer_dock}; "
        "use the same flag or another --out"
      )
    return state
  return {"preset": cfg.preset, "config": asdict(cfg), "stages": {}}


def _save_state(out: Path, state: dict, name: str) -> None:
  """Write stage ``name``'s result into ``pipeline.json``, keeping what other runs
  sharing the folder (``--seeds``) have written there since it was read, and take
  their stages into ``state``."""
  import fcntl

  from focusnav.io import write_json

  path = out / STATE
  with open(out / LOCK, "w") as lock:
    fcntl.flock(lock, fcntl.LOCK_EX)  # one writer at a time
    if path.is_file():
      held = json.loads(path.read_text()).get("stages", {})
      ours = state["stages"][name]
      state["stages"].update(held)  # in place: the caller holds this dict
      state["stages"][name] = ours
    write_json(state, path)


def _last_checkpoint(root: Path) -> tuple[Path | None, int]:
  """Newest ``model_<it>.pt`` under ``root`` and the iterations it holds, it + 1
  (None, 0 if none)."""
  from focusnav.learning.checkpoint import newest_checkpoint_under

  last = newest_checkpoint_under(root)
  return (last, int(last.stem.split("_")[1]) + 1) if last else (None, 0)


def _teacher(p: PipelinePreset, out: Path, cfg: PipelineConfig, backend, device):
  from mjlab.tasks.registry import load_env_cfg, load_rl_cfg

  from focusnav.workflows.train import TrainConfig, run_train

  root = out / "teacher"
  last, it = _last_checkpoint(root)
  if last is not None and it >= p.teacher_iterations:
    return {"checkpoint": str(last), "iterations": it}
  env = load_env_cfg(p.teacher_task)
  env.scene.num_envs = p.teacher_envs
  env.sim.backend = backend
  if p.smoke:
    env.scene.terrain.terrain_generator.num_rows = 1
    env.scene.terrain.max_init_terrain_level = 0
  agent = load_rl_cfg(p.teacher_task)
  agent.max_iterations = p.teacher_iterations - it
  agent.seed = cfg.seed
  train = TrainConfig(
    env=env,
    agent=agent,
    log_root=str(root),
    resume=str(last) if last else None,
    smoke=p.smoke,
    device=device,
    kickstart=cfg.kickstart,
    kick=replace(p.kick),  # a copy: the run sets its seed
    head=cfg.teacher_head or p.teacher_head,
  )
  run_train(p.teacher_task, train)
  last, it = _last_checkpoint(root)
  return {"checkpoint": str(last), "iterations": it}


def _dataset(p: PipelinePreset, out: Path, cfg: PipelineConfig, backend, device):
  from focusnav.workflows.dataset import DatasetConfig, make_dataset

  train, val, test = p.dataset_frames
  folder = make_dataset(
    DatasetConfig(
      out=str(out / "dataset"),
      train_frames=train,
      val_frames=val,
      test_frames=test,
      num_envs=p.dataset_envs,
      shard_frames=max(p.dataset_envs, min(1024, train)),
      num_rows=p.num_rows,
      seed=cfg.seed,
      device=device,
      backend=backend,
    )
  )
  return {"folder": str(folder)}


def _pretrain(p: PipelinePreset, out: Path, cfg: PipelineConfig, device):
  from focusnav.workflows.pretrain import PretrainConfig, run_pretrain

  folder = out / "pretrain"
  metrics = run_pretrain(
    PretrainConfig(
      dataset=str(out / "dataset"),
      out=str(folder),
      steps=p.pretrain_steps,
      eval_every=max(1, p.pretrain_steps // 6),
      seed=cfg.seed,
      resume=(folder / "checkpoint.pt").is_file(),
      device=device,
    )
  )
  return {"checkpoint": str(folder / "checkpoint.pt"), "metrics": metrics}


def _distill(
  p: PipelinePreset,
  out: Path,
  cfg: PipelineConfig,
  method: str,
  teacher,
  init,
  backend,
  device,
  k: int = 0,
  init_gait: str | None = None,
):
  """Distil training seed ``k`` of ``method`` (run seed ``cfg.seed + k``), its GRU
  from ``init_gait`` when given."""
  from focusnav.tasks.nav import STUDENT_ROUGH
  from focusnav.workflows.common import student_task_cfg
  from focusnav.workflows.distill import DistillConfig, run_distill

  root = out / "distill" / method
  if p.training_seeds > 1:
    root = root / f"seed{k}"
  last, it = _last_checkpoint(root)
  target = 2 if p.smoke else p.distill_iterations
  if last is not None and it >= target:
    return {"checkpoint": str(last), "iterations": it}
  rows = None if p.distill_task_terrain else p.num_rows
  env = student_task_cfg(p.distill_envs, backend, rows)
  dcfg = DistillConfig(
    env=env,
    teacher=teacher,
    method=method,
    init=init,
    init_gait=init_gait,
    head=cfg.head or p.head,
    steer=p.steer if (cfg.head or p.head) == "prior" else None,
    steer_dock=(
      (p.steer_dock if cfg.steer_dock is None else cfg.steer_dock)
      if (cfg.head or p.head) == "prior"
      else None
    ),
    head_lr=cfg.head_lr,
    lambda_cmd=p.distill_lambda_cmd if (cfg.head or p.head) == "prior" else 0.0,
    iterations=target - it,
    beta_start=p.beta_start,
    beta_decay=p.beta_decay,
    beta_min=p.beta_min,
    num_learning_epochs=p.distill_epochs,
    freeze_perception=p.freeze_perception,
    replay_rollouts=p.distill_replay,
    freeze_waypoints=p.freeze_waypoints,
    rollouts_per_batch=p.distill_rollouts_per_batch,
    learning_rate=p.distill_learning_rate,
    save_interval=p.distill_save_interval,
    log_root=str(root),
    resume=str(last) if last else None,
    smoke=p.smoke and last is None,
    seed=cfg.seed + k,
    device=device,
  )
  if p.smoke and last is not None:
    dcfg.num_steps_per_env, dcfg.save_interval = 8, 1
  run_distill(STUDENT_ROUGH, dcfg)
  last, it = _last_checkpoint(root)
  return {"checkpoint": str(last), "iterations": it}


def _gait(p: PipelinePreset, out: Path, cfg: PipelineConfig, backend, device, k: int):
  """The gait warm start of training seed ``k`` (``out/gait/seed<k>``)."""
  from focusnav.workflows.common import student_task_cfg
  from focusnav.workflows.gait import GaitConfig, run_gait

  gait = replace(
    p.gait,
    iterations=2 if p.smoke else p.gait_iterations,
    seed=cfg.seed + k,
    head_lr=cfg.head_lr,
  )
  last = run_gait(
    GaitConfig(
      env=student_task_cfg(p.gait_envs, backend, None),
      out=str(out / "gait" / f"seed{k}"),
      gait=gait,
      head=cfg.head or p.head,
      steer=p.steer and (cfg.head or p.head) == "prior",
      smoke=p.smoke,
      device=device,
    )
  )
  return {"checkpoint": str(last), "iterations": gait.iterations}


def _evaluate(
  p: PipelinePreset, out: Path, cfg: PipelineConfig, policies, backend, device
):
  from focusnav.workflows.evaluate import EvaluateConfig, run_evaluate

  result = run_evaluate(
    EvaluateConfig(
      policy=tuple(f"{m}={','.join(paths)}" for m, paths in policies.items()),
      scenarios=p.scenarios,
      episodes=p.episodes,
      seeds=tuple(cfg.seed + i for i in range(p.eval_seeds)),
      num_envs=p.eval_envs,
      num_rows=p.num_rows,
      goal_distance=p.goal_distance,
      out=str(out / "evaluate"),
      reference=p.reference,
      record_cloud=False,
      backend=backend,
      device=device,
    )
  )
  return {
    "folder": str(out / "evaluate"),
    "report": str(out / "evaluate" / "report.html"),
    "episodes": result["episodes"],
  }


def best_training_seeds(
  records: list[dict], methods: tuple[str, ...], scenarios: tuple[str, ...]
) -> dict[str, int]:
  """Each method's best training seed (its records' ``checkpoint``): the highest
  success over ``scenarios``' episodes, then the highest traverse rate, then the
  lowest seed.

  Raises:
    ValueError: A method has no records on those scenarios.
  """
  out = {}
  for m in methods:
    by: dict[int, list[dict]] = {}
    for r in records:
      if r["method"] == m and r["scenario"] in scenarios:
        by.setdefault(int(r["checkpoint"]), []).append(r)
    if not by:
      raise ValueError(f"no evaluation records of {m} on {', '.join(scenarios)}")

    def score(k: int, rows=by) -> tuple[float, float, int]:
      n = len(rows[k])
      success = sum(float(r["success"]) for r in rows[k]) / n
      traverse = sum(float(r["traverse_rate"]) for r in rows[k]) / n
      return (success, traverse, -k)

    out[m] = max(by, key=score)
  return out


def _fig11(
  p: PipelinePreset,
  out: Path,
  cfg: PipelineConfig,
  policies: dict[str, list[str]],
  backend,
  device,
  scenes: tuple[str, ...] | None = None,
) -> dict:
  """Fig. 11's scenes for the teacher's row and each method's best training seed
  (chosen on the evaluation's records of ``p.scenarios``), in ``out/fig11``."""
  from focusnav.evaluation.records import read_records
  from focusnav.workflows.evaluate import RECORDS, EvaluateConfig, run_evaluate

  records = read_records(out / "evaluate" / RECORDS)
  best = best_training_seeds(records, cfg.methods, p.scenarios)
  chosen = {
    m: [paths[best[m]]] if m in best else paths for m, paths in policies.items()
  }
  folder = out / FIG11
  result = run_evaluate(
    EvaluateConfig(
      policy=tuple(f"{m}={','.join(paths)}" for m, paths in chosen.items()),
      scenarios=scenes or FIG11_SCENES,
      episodes=p.fig11_episodes,
      seeds=tuple(cfg.seed + i for i in range(p.fig11_seeds)),
      num_envs=p.eval_envs,
      num_rows=p.num_rows,
      goal_distance=p.goal_distance,
      out=str(folder),
      reference=p.reference,
      record_cloud=False,
      backend=backend,
      device=device,
    ),
    write_figures=scenes is None,
  )
  return {
    "folder": str(folder),
    "report": str(folder / "report.html"),
    "best_training_seeds": best,
    "episodes": result["episodes"],
  }


def run_pipeline(cfg: PipelineConfig) -> dict:
  """Run (or continue) every stage; returns ``pipeline.json``'s content."""
  from focusnav.models.config import METHODS

  if cfg.preset not in PRESETS:
    raise ValueError(f"unknown preset {cfg.preset!r}; valid: {', '.join(PRESETS)}")
  for m in cfg.methods:
    if m not in METHODS:
      raise ValueError(f"unknown method {m!r}; valid: {', '.join(METHODS)}")
  p = PRESETS[cfg.preset]
  seeds = cfg.seeds or tuple(range(p.training_seeds))
  bad = [k for k in seeds if not 0 <= k < p.training_seeds]
  if bad or len(set(seeds)) != len(seeds):
    raise ValueError(
      f"--seeds {' '.join(map(str, cfg.seeds))}: preset {cfg.preset} has training "
      f"seeds 0 to {p.training_seeds - 1}, each named once"
    )
  # A share of the Fig. 11 stage: its scenes only, once the evaluation is done.
  fig11_share = (
    p.fig11_episodes > 0
    and bool(cfg.eval_scenarios)
    and all(sc in FIG11_SCENES and sc not in p.scenarios for sc in cfg.eval_scenarios)
  )
  if fig11_share and cfg.seeds:
    raise ValueError(
      "--eval-scenarios of Fig. 11's scenes take every training seed's evaluation: "
      "leave out --seeds"
    )
  unknown = [
    sc for sc in cfg.eval_scenarios if sc not in p.scenarios and not fig11_share
  ]
  if cfg.eval_scenarios and cfg.seeds and seeds != tuple(range(len(seeds))):
    raise ValueError(
      f"--seeds {' '.join(map(str, seeds))} with --eval-scenarios: a share of the "
      "evaluation takes the first training seeds, 0 to j - 1 (the records number a "
      "method's seeds in order)"
    )
  if unknown or len(set(cfg.eval_scenarios)) != len(cfg.eval_scenarios):
    raise ValueError(
      f"--eval-scenarios {' '.join(cfg.eval_scenarios)}: preset {cfg.preset} "
      f"evaluates {' '.join(p.scenarios)}, each named once"
      + (
        f" (or a share of its Fig. 11 stage: {' '.join(FIG11_SCENES)})"
        if p.fig11_episodes
        else ""
      )
    )
  device = cfg.device or default_device()
  backend = choose_backend(cfg.backend, device)
  out = Path(cfg.out)
  out.mkdir(parents=True, exist_ok=True)
  state = _load_state(out, cfg)
  state["preset_sizes"] = asdict(p)
  stages = state["stages"]

  def stage(name: str, fn):
    if stages.get(name, {}).get("done"):
      print(f"[pipeline] {name}: done before, skipped")
      return stages[name]
    print(f"[pipeline] {name} ...")
    t0 = time.time()
    result = fn()
    stages[name] = {**result, "done": True, "wall_s": round(time.time() - t0, 1)}
    _save_state(out, state, name)
    if folders:
      from focusnav.workflows import publish

      publish.publish(folders)
      if p.publish_evaluation and name in ("evaluate", FIG11):
        _publish_evaluations(p, out)
    return stages[name]

  init = cfg.init or p.init
  if init is not None and not Path(init).is_file():
    raise FileNotFoundError(
      f"the students' pretrained perception {init} is not there: run from the "
      "repository's root (it is committed under results/) or pass --init"
    )
  folders = []
  changed = recipe_changes(cfg, p)
  if p.publish and changed:
    if cfg.publish_only:
      raise ValueError(
        f"this run changes preset {cfg.preset}'s students ({', '.join(changed)}): "
        f"its checkpoints are not the preset's to publish in {p.publish}"
      )
    print(
      f"[pipeline] this run changes the preset's students ({', '.join(changed)}): "
      f"it neither restores from nor publishes to {p.publish}"
    )
  if p.publish and not changed:
    from focusnav.workflows import publish

    folders = publish.stage_folders(
      out,
      p.publish,
      cfg.methods,
      p.training_seeds,
      p.gait_iterations > 0,
      seeds,
      recipe={"steer_dock": p.steer_dock},
    )
    if cfg.publish_only:
      copied = publish.publish(folders)
      print(f"[pipeline] published {len(copied)} checkpoints to {p.publish}")
      for c in copied:
        print(f"  {c}")
      if p.publish_evaluation:
        for folder in _publish_evaluations(p, out):
          print(f"[pipeline] published {folder}")
      return state
    for path in publish.restore(folders):
      print(f"[pipeline] restored {path} from {p.publish}")
    if p.publish_evaluation:
      for run, published in _evaluation_folders(p, out):
        if publish.restore_evaluation(run, published, campaign_pilot_version(p)):
          print(f"[pipeline] restored the records of {run} from {published}")
  elif cfg.publish_only:
    raise ValueError(f"preset {cfg.preset} has no publish folder")
  print(f"[pipeline] preset {cfg.preset} -> {out} ({p.expected_hours})")
  if p.teacher == "pilot":
    from focusnav.locomotion.teacher import PILOT_TEACHER

    teacher, policies = PILOT_TEACHER, {"pilot": [PILOT_TEACHER]}
  else:
    teacher = stage("teacher", lambda: _teacher(p, out, cfg, backend, device))[
      "checkpoint"
    ]
    policies = {"oracle": [teacher]}
  if init is None:
    stage("dataset", lambda: _dataset(p, out, cfg, backend, device))
    init = stage("pretrain", lambda: _pretrain(p, out, cfg, device))["checkpoint"]
  if p.gait_iterations > 0 and p.teacher != "pilot":
    raise ValueError(
      f"preset {cfg.preset}: the gait warm start needs the pilot as teacher"
    )
  # Seed by seed: its gait warm start (shared by its methods), then each method, so
  # that a stopped campaign has whole seeds of every method first.
  for m in cfg.methods:
    policies[m] = []
  for k in seeds:
    gait = None
    if p.gait_iterations > 0:
      gait = stage(f"gait_seed{k}", lambda k=k: _gait(p, out, cfg, backend, device, k))[
        "checkpoint"
      ]
    for m in cfg.methods:
      name = f"distill_{m}" if p.training_seeds == 1 else f"distill_{m}_seed{k}"
      policies[m].append(
        stage(
          name,
          lambda m=m, k=k, gait=gait: _distill(
            p, out, cfg, m, teacher, init, backend, device, k, gait
          ),
        )["checkpoint"]
      )
  if len(seeds) < p.training_seeds and not cfg.eval_scenarios:
    print(
      f"[pipeline] seeds {' '.join(map(str, seeds))} done; the evaluation is left to "
      "a run of all seeds (without --seeds)"
    )
    return state
  if folders:
    # The published copies are what is evaluated: their paths, recorded with every
    # episode, stay the same in a later session's run folder (restored elsewhere).
    policies = _published_policies(policies, folders, cfg.methods, seeds)
  if fig11_share:
    if not stages.get("evaluate", {}).get("done"):
      raise ValueError(
        "a share of the Fig. 11 stage chooses each method's best training seed on "
        "the whole evaluation: run the evaluation first (without --eval-scenarios)"
      )
    _fig11(p, out, cfg, policies, backend, device, tuple(cfg.eval_scenarios))
    print(
      f"[pipeline] Fig. 11: evaluated {' '.join(cfg.eval_scenarios)}; a run without "
      "--eval-scenarios runs the rest and draws the figure"
    )
    return state
  if len(seeds) < p.training_seeds or (
    cfg.eval_scenarios and set(cfg.eval_scenarios) != set(p.scenarios)
  ):
    # A share of the evaluation: its records only; the stage stays open for a run
    # of every scenario, which runs what is missing and writes the whole table.
    part = replace(p, scenarios=tuple(cfg.eval_scenarios))
    _evaluate(part, out, cfg, policies, backend, device)
    print(
      f"[pipeline] evaluated {' '.join(cfg.eval_scenarios)}; a run without "
      "--eval-scenarios writes the table of every scenario"
    )
    return state
  stage("evaluate", lambda: _evaluate(p, out, cfg, policies, backend, device))
  if p.fig11_episodes > 0:
    stage(FIG11, lambda: _fig11(p, out, cfg, policies, backend, device))
  return state
