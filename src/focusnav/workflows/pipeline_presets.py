"""The pipeline's presets (``focusnav pipeline --preset``): the scale of every stage,
from the smoke check to the paper's."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from focusnav.evaluation.table import FIG11_SCENES, TABLE1_SCENARIOS
from focusnav.learning.gait import GaitCfg
from focusnav.learning.kickstart import KickstartCfg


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
  teacher_head: Literal["mlp", "prior"] = "mlp"
  """The teacher's action head (``focusnav train --head``): ``mlp`` or ``prior``,
  PPO filling the frozen locomotion prior's command slots."""
  head: Literal["mlp", "prior"] = "mlp"
  """The students' action head (``distill --head``; the gait warm start takes the
  same): ``mlp`` learned from scratch or ``prior``, the locomotion prior driven by a
  latent command."""
  steer: bool = False
  """A ``prior`` head adds the steering law's command on c_t to the students' latent
  command (``distill --steer``, ``gait --steer``; beyond the paper)."""
  steer_dock: float = 0.0
  """The steering law's docking radius [m] (``distill --steer-dock``; 0: none)."""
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
    distill_iterations=100,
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
    distill_lambda_cmd=10.0,
    head="prior",
    steer=True,
    steer_dock=1.0,
    reference="paper",
    publish="results/students_cpu",
    publish_evaluation="results/table1_cpu",
    fig11_episodes=30,
    fig11_seeds=1,
    expected_hours=(
      "protocol v2, the prior head with the steering law docking within 1 m of the "
      "goal, no gait warm start: about "
      "13 min per student (100 iterations of about 7.5 s, two --seeds runs side by "
      "side on 2 CPU cores): 12 students, then the evaluation of 13 policies x 360 "
      "episodes (2-5 s a student episode, hours), then Fig. 11's six scenes for the "
      "pilot and each method's best seed (5 x 180 episodes). It spans sessions; each "
      "rerun continues where the last stopped"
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
