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
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Literal

from focusnav.evaluation.table import FIG11_SCENES, TABLE1_SCENARIOS
from focusnav.learning.gait import GaitCfg
from focusnav.learning.kickstart import KickstartCfg
from focusnav.workflows.common import choose_backend, default_device

STATE = "pipeline.json"
LOCK = "pipeline.lock"
"""Held while ``pipeline.json`` is written (runs sharing a folder with ``--seeds``)."""


@dataclass
class PipelinePreset:
  """Sizes of every stage."""

  teacher_task: str
  teacher_envs: int
  teacher_iterations: int
  dataset_frames: tuple[int, int, int]
  """Train, validation and test frames."""
  dataset_envs: int
  pretrain_steps: int
  distill_envs: int
  distill_iterations: int
  scenarios: tuple[str, ...]
  episodes: int
  eval_envs: int
  goal_distance: tuple[float, float] | None = None
  num_rows: int = 5
  training_seeds: int = 1
  """Students distilled per method (seeds ``seed``, ``seed + 1``, ...): Table 1's
  spread is over training seeds."""
  eval_seeds: int = 1
  """Evaluation seeds (``seed``, ``seed + 1``, ...)."""
  smoke: bool = False
  """Smoke sizes of PPO and DAgger iterations (short rollouts, one epoch)."""
  expected_hours: str = ""
  """What is known of the time it takes."""
  kick: KickstartCfg = field(default_factory=KickstartCfg)
  """The teacher's kickstart schedule, used with ``--kickstart``."""
  teacher: Literal["ppo", "pilot"] = "ppo"
  """``ppo``: the teacher stage trains GuideOracle (``teacher_task``); ``pilot``: no
  teacher stage, the students learn from the pilot, which is then the evaluation's
  reference row."""
  init: str | None = None
  """A ``focusnav pretrain`` checkpoint the students start from: the dataset and
  pretraining stages are skipped (``PipelineConfig.init`` overrides it)."""
  freeze_perception: bool = False
  """The students' BEV encoder and traversability decoder stay at ``init``'s."""
  distill_epochs: int = 1
  """Passes of the update over each roll-out (``distill --num-learning-epochs``)."""
  beta_start: float = 0.5
  beta_decay: float = 0.95
  beta_min: float = 0.0
  """DAgger's mixing schedule (``distill --beta-start / --beta-decay /
  --beta-min``)."""
  distill_save_interval: int = 50
  distill_replay: int = 0
  """Roll-outs the students' updates replay (``distill --replay-rollouts``)."""
  distill_learning_rate: float = 3e-4
  distill_lambda_cmd: float = 0.0
  """L_cmd's weight in the students' distillation (``distill --lambda-cmd``; a
  ``prior`` head from the pilot only)."""
  freeze_waypoints: bool = False
  """The students' token projection and waypoint predictor stay at ``init``'s too
  (``distill --freeze-waypoints``; needs ``freeze_perception``)."""
  distill_rollouts_per_batch: int = 1
  """Roll-outs per gradient pass of the students' updates (``distill
  --rollouts-per-batch``)."""
  distill_task_terrain: bool = False
  """Distil on the student task's own terrain (its 10 curriculum rows, envs starting
  at level 4 or below, as ``focusnav distill`` does) instead of ``num_rows`` rows all
  in use."""
  reference: Literal["none", "paper"] = "none"
  """Put the paper's Table 1 beside the evaluation's."""
  gait_iterations: int = 0
  """Iterations of the gait warm start (``focusnav gait``, the pilot as teacher) of
  each training seed, shared by that seed's methods (0: none)."""
  gait_envs: int = 32
  head: Literal["mlp", "prior"] = "mlp"
  """The students' action head (``distill --head``; the gait warm start takes the
  same): ``mlp`` learned from scratch or ``prior``, the locomotion prior driven by a
  latent command."""
  gait: GaitCfg = field(default_factory=GaitCfg)
  """The gait warm start's schedule (its ``iterations`` and ``seed`` are set by the
  stage)."""
  publish: str | None = None
  """A committed folder that keeps the newest checkpoint of every gait and
  distillation stage, restored from before a rerun (``focusnav.workflows.publish``):
  the campaign outlives a machine whose ``runs/`` is lost."""
  publish_evaluation: str | None = None
  """A committed folder for the evaluation stage's folder (records, tables, Fig. 11,
  the report), published and restored like the checkpoints: the evaluation resumes
  from its records. The Fig. 11 stage's folder goes to its ``fig11/``."""
  fig11_episodes: int = 0
  """Episodes per Fig. 11 scene, evaluation seed and policy of a ``fig11`` stage
  after the evaluation: the teacher's row and each method's best training seed
  (``best_training_seeds``) on ``FIG11_SCENES``. 0: no such stage (a preset whose
  ``scenarios`` hold the scenes evaluates them for every seed)."""
  fig11_seeds: int = 1
  """Evaluation seeds of the ``fig11`` stage (``seed``, ``seed + 1``, ...)."""


PRESETS: dict[str, PipelinePreset] = {
  "smoke": PipelinePreset(
    teacher_task="FocusNav-Oracle-Flat-Unitree-G1",
    teacher_envs=2,
    teacher_iterations=2,
    dataset_frames=(32, 16, 16),
    dataset_envs=4,
    pretrain_steps=20,
    distill_envs=2,
    distill_iterations=2,
    scenarios=("flat-static",),
    episodes=1,
    eval_envs=1,
    goal_distance=(1.0, 1.2),
    num_rows=1,
    smoke=True,
    expected_hours="a few minutes on 2 CPU cores; learns nothing, checks the stages",
    kick=KickstartCfg(warm_start_iterations=1, critic_iterations=0, decay_iterations=2),
  ),
  "cpu": PipelinePreset(
    teacher_task="FocusNav-Oracle-Flat-Unitree-G1",
    teacher_envs=64,
    teacher_iterations=300,
    dataset_frames=(12288, 1024, 1024),
    dataset_envs=16,
    pretrain_steps=6000,
    distill_envs=16,
    distill_iterations=100,
    scenarios=("flat-static", "unstructured-dynamic"),
    episodes=8,
    eval_envs=4,
    num_rows=2,
    expected_hours=(
      "about 20 min teacher, 10 min data, 15 min pretraining, then the distillation "
      "of each method and the evaluation, on 2 CPU cores (the teacher does not walk)"
    ),
  ),
  "students-cpu": PipelinePreset(
    teacher_task="",
    teacher_envs=0,
    teacher_iterations=0,
    dataset_frames=(0, 0, 0),
    dataset_envs=0,
    pretrain_steps=0,
    distill_envs=16,
    distill_iterations=300,
    scenarios=TABLE1_SCENARIOS,
    episodes=30,
    eval_envs=15,
    training_seeds=3,
    eval_seeds=3,
    teacher="pilot",
    init="results/pretrain/walk/both_skip/checkpoint.pt",
    freeze_perception=True,
    freeze_waypoints=True,
    distill_epochs=8,
    distill_rollouts_per_batch=4,
    beta_start=0.5,
    beta_decay=0.99,
    distill_save_interval=25,
    distill_task_terrain=True,
    distill_replay=128,
    distill_learning_rate=3e-4,
    reference="paper",
    publish="results/students_cpu",
    publish_evaluation="results/table1_cpu",
    fig11_episodes=30,
    fig11_seeds=1,
    gait_iterations=400,
    gait_envs=32,
    gait=GaitCfg(
      beta_start=1.0,
      beta_decay=0.99,
      learning_rate=1e-3,
      epochs=16,
      replay_rollouts=128,
      rollouts_per_batch=4,
    ),
    expected_hours=(
      "per training seed a gait warm start of about 20 min (2.7-3.8 s an "
      "iteration), then about 35 min per student (300 iterations of 6.2-7.4 s), on "
      "one of 2 CPU cores (two runs with --seeds use both): 12 students, then the "
      "evaluation of 13 policies x 360 episodes (4-8 s a student episode, about 2 s "
      "a pilot's, beside another run), then Fig. 11's six scenes for the pilot and "
      "each method's best seed (5 x 180 episodes). It spans sessions; each rerun "
      "continues where the last stopped"
    ),
  ),
  "paper": PipelinePreset(
    teacher_task="FocusNav-Oracle-Rough-Unitree-G1",
    teacher_envs=4096,
    teacher_iterations=30_000,
    dataset_frames=(65536, 4096, 4096),
    dataset_envs=256,
    pretrain_steps=50_000,
    distill_envs=4096,
    distill_iterations=5000,
    scenarios=(*TABLE1_SCENARIOS, *FIG11_SCENES),
    episodes=100,
    eval_envs=100,
    training_seeds=3,
    eval_seeds=3,
    expected_hours="unmeasured: no GPU has run these stages for this project yet",
    # 4096 envs x 24 steps: 98k samples a roll-out; two replayed (about 2 GB).
    kick=KickstartCfg(
      warm_start_iterations=100,
      replay_iterations=2,
      critic_iterations=20,
      decay_iterations=2000,
    ),
  ),
}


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
  head_lr: float = 0.0
  """Learning rate of a ``prior`` head's network in the gait and the distillation
  (0: held fixed)."""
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


def _published_policies(
  policies: dict[str, list[str]],
  folders: list,
  methods: tuple[str, ...],
  seeds: tuple[int, ...],
) -> dict[str, list[str]]:
  """Each student's published checkpoint in place of its run folder's (published
  first, so it is the same file); the teacher's row as it is."""
  from focusnav.workflows import publish

  publish.publish(folders)
  by_stage = {
    (f.published.parent.name, f.published.name): f
    for f in folders
    if f.kind == "distill"
  }
  out = dict(policies)
  for m in methods:
    paths = []
    for k, path in zip(seeds, policies[m], strict=True):
      published = by_stage[(m, f"seed{k}")].published / Path(path).name
      if not published.is_file():
        raise FileNotFoundError(f"{path} was not published to {published}")
      paths.append(str(published))
    out[m] = paths
  return out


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


FIG11 = "fig11"
"""The Fig. 11 stage's name and folder (under ``--out`` and ``publish_evaluation``)."""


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
  if p.publish:
    from focusnav.workflows import publish

    folders = publish.stage_folders(
      out, p.publish, cfg.methods, p.training_seeds, p.gait_iterations > 0, seeds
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
        if publish.restore_evaluation(run, published):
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


def _evaluation_folders(p: PipelinePreset, out: Path) -> list[tuple[Path, Path]]:
  """(run folder, published folder) of the evaluation and the Fig. 11 stage."""
  assert p.publish_evaluation is not None
  pairs = [(out / "evaluate", Path(p.publish_evaluation))]
  if p.fig11_episodes > 0:
    pairs.append((out / FIG11, Path(p.publish_evaluation) / FIG11))
  return pairs


def _publish_evaluations(p: PipelinePreset, out: Path) -> list[Path]:
  """Publish the evaluation folders that hold more records than their published
  copies; returns the published folders written."""
  from focusnav.workflows import publish

  return [
    published
    for run, published in _evaluation_folders(p, out)
    if publish.publish_evaluation(run, published)
  ]
