"""``focusnav distill``: DAgger from a GuideOracle checkpoint into a student variant."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from focusnav.tasks.nav.env_cfgs import NavEnvCfg
from focusnav.workflows.common import build_env, default_device


@dataclass
class DistillConfig:
  """Distil the oracle (``--teacher``) into a student (``--method``) with eq. 15."""

  env: NavEnvCfg
  """Environment config of the student task."""
  teacher: str = ""
  """Oracle checkpoint written by ``focusnav train``, or ``pilot`` (the privileged
  pilot on the locomotion prior: a teacher that walks on a CPU)."""
  method: str = "focusnav"
  """focusnav, wgsca_only, pgca or gallant."""
  init: str | None = None
  """A ``focusnav pretrain`` checkpoint whose perception initialises the student."""
  init_gait: str | None = None
  """A ``focusnav gait`` checkpoint whose GRU and head initialise the student's (the
  input weights of m_h at zero: the student starts as that blind walker)."""
  head: str | None = None
  """The action head after the GRU: ``mlp`` (learned from scratch) or ``prior`` (the
  locomotion prior's network driven by a latent command from the GRU). None: the
  head of the run it continues (``--resume``) or of the gait it starts from
  (``--init-gait``), else ``mlp``."""
  prior: str | None = None
  """The locomotion prior of a ``prior`` head (fastsac or ppo; None: as ``head``,
  else fastsac)."""
  steer: bool | None = None
  """A ``prior`` head adds the steering law's command on c_t to its latent command
  (``StudentModelCfg.steer``; beyond the paper). None: as the run it continues or
  the gait it starts from, else off."""
  steer_dock: float | None = None
  """[m] A steering head's law docks within this distance of the goal
  (``StudentModelCfg.steer_dock``, the pilot's docking walk; beyond the paper).
  None: as the run it continues or the gait it starts from, else 0 (never)."""
  prior_noise: bool = False
  """A ``prior`` head's S_p carries the observation noise holosoma trained the
  prior with (``with_prior_noise``: none on the IMU terms, 0.1 rad/s on the joint
  velocities) instead of mjlab's G1 noise (1.5 rad/s), in the training roll-outs;
  evaluation adds none either way."""
  head_lr: float = 0.0
  """Learning rate of a prior head's network; 0 holds it fixed (the gait stays the
  prior's; only the GRU, its latent command and the perception learn)."""
  lambda_cmd: float = 0.0
  """Weight of L_cmd, a prior head's latent command against the command the pilot
  issued (``--teacher pilot``, ``--head prior``; beyond the paper)."""
  iterations: int = 2000
  num_steps_per_env: int = 24
  beta_start: float = 0.5
  """Probability that an env executes the teacher's action in the first iteration."""
  beta_decay: float = 0.95
  """beta is multiplied by this after every update."""
  beta_min: float = 0.0
  """beta's floor: the teacher keeps this share of the roll-outs' actions."""
  gradient_length: int = 15
  """Env steps per truncated-backpropagation window of the GRU."""
  learning_rate: float = 3e-4
  num_learning_epochs: int = 1
  """Passes over each roll-out per update (more gradient steps per env-step; the
  update's cost grows with it)."""
  freeze_perception: bool = False
  """Hold the BEV encoder and traversability decoder fixed (pretrained with
  ``--init``) while the rest learns to walk; the update runs faster."""
  replay_rollouts: int = 0
  """Keep the latest this many roll-outs: every epoch but the last passes over one
  drawn at random (DAgger's aggregated data, bounded; 0: only the newest). Not
  saved with checkpoints: a resumed run starts with an empty replay."""
  freeze_waypoints: bool = False
  """Also hold the tokens' projection and the waypoint predictor fixed (pretrained
  with ``--init``; needs ``--freeze-perception``): the update then trains only the
  attention over the tokens, the gate and the GRU, from features kept from the
  roll-out, and L_p is logged, not learned."""
  rollouts_per_batch: int = 1
  """Roll-outs per gradient pass, side by side (the newest and others drawn from
  the replay; > 1 needs ``--replay-rollouts``)."""
  save_interval: int = 50
  log_root: str = "logs"
  resume: str | None = None
  """A distillation checkpoint to continue (student, teacher, optimiser, iteration)."""
  smoke: bool = False
  """CPU smoke preset: 2 iterations of 8 steps (checks the pipeline, learns nothing)."""
  seed: int = 42
  device: str | None = None


def run_distill(task: str, cfg: DistillConfig) -> Path:
  """Distil; returns the run directory (``model_<it>.pt``, ``params/``, tensorboard)."""
  from focusnav.io import write_json, write_yaml
  from focusnav.learning.distill_runner import DistillRunner, teacher_kind
  from focusnav.learning.distillation import NestedRolloutStorage
  from focusnav.locomotion.teacher import PILOT_TEACHER, PilotTeacher
  from focusnav.tasks.nav.rl_cfg import student_distillation_cfg

  if not cfg.teacher and not cfg.resume:
    raise ValueError("--teacher is required (an oracle checkpoint of focusnav train)")
  if cfg.freeze_perception and not (cfg.init or cfg.resume):
    raise ValueError("--freeze-perception needs a pretrained perception: pass --init")
  if cfg.freeze_waypoints and not cfg.freeze_perception:
    raise ValueError("--freeze-waypoints needs --freeze-perception")
  if cfg.rollouts_per_batch < 1:
    raise ValueError(f"--rollouts-per-batch must be >= 1, got {cfg.rollouts_per_batch}")
  if cfg.rollouts_per_batch > 1 and cfg.replay_rollouts < 1:
    raise ValueError("--rollouts-per-batch > 1 needs --replay-rollouts to draw from")
  if cfg.init_gait and not Path(cfg.init_gait).is_file():
    raise FileNotFoundError(f"--init-gait: no gait checkpoint at {cfg.init_gait}")
  if cfg.replay_rollouts < 0:
    raise ValueError(f"--replay-rollouts must be >= 0, got {cfg.replay_rollouts}")
  if cfg.num_learning_epochs < 1:
    raise ValueError(
      f"--num-learning-epochs must be >= 1, got {cfg.num_learning_epochs}"
    )
  if cfg.smoke:
    cfg.iterations, cfg.num_steps_per_env, cfg.save_interval = 2, 8, 1
  if cfg.head_lr < 0.0:
    raise ValueError(f"--head-lr must be >= 0, got {cfg.head_lr}")
  device = cfg.device or default_device()
  source = cfg.resume or cfg.init_gait
  saved = saved_model_cfg(source) if source else None
  head, prior, steer = head_of(
    cfg.head, cfg.prior, cfg.steer, cfg.resume, cfg.init_gait, saved=saved
  )
  if steer and head != "prior":
    raise ValueError("--steer needs a prior head (--head prior)")
  steer_dock = steer_dock_of(cfg.steer_dock, source, saved=saved)
  if steer_dock < 0.0 or (steer_dock > 0.0 and not steer):
    raise ValueError(f"--steer-dock {steer_dock:g} needs --steer and must be >= 0")
  if cfg.lambda_cmd > 0.0 and head != "prior":
    raise ValueError("--lambda-cmd needs a prior head (--head prior)")
  if cfg.prior_noise and head != "prior":
    raise ValueError("--prior-noise needs a prior head (--head prior)")
  overrides = {
    "grid": cfg.env.grid,
    **perception_form_of(cfg.resume, cfg.init),
    "head": head,
    "prior": prior,
    "steer": steer,
    "steer_dock": steer_dock,
  }
  agent = student_distillation_cfg(
    cfg.method,
    num_steps_per_env=cfg.num_steps_per_env,
    max_iterations=cfg.iterations,
    beta_start=cfg.beta_start,
    beta_decay=cfg.beta_decay,
    beta_min=cfg.beta_min,
    gradient_length=cfg.gradient_length,
    learning_rate=cfg.learning_rate,
    model_overrides=overrides,
    num_learning_epochs=cfg.num_learning_epochs,
    freeze_perception=cfg.freeze_perception,
    replay_rollouts=cfg.replay_rollouts,
    freeze_waypoints=cfg.freeze_waypoints,
    rollouts_per_batch=cfg.rollouts_per_batch,
    lambda_cmd=cfg.lambda_cmd,
  )
  agent["seed"], agent["device"], agent["save_interval"] = (
    cfg.seed,
    device,
    cfg.save_interval,
  )
  agent["algorithm"]["seed"] = cfg.seed  # DAgger's mixing draws (their state resumes)
  from focusnav.learning.distill_runner import resumed_env_seed

  cfg.env.seed = resumed_env_seed(cfg.seed, cfg.resume)  # fresh episodes on resume
  pilot = cfg.teacher == PILOT_TEACHER or (
    bool(cfg.resume) and teacher_kind(cfg.resume) == PILOT_TEACHER
  )
  if pilot and cfg.resume:
    from focusnav.io import read_checkpoint_file
    from focusnav.locomotion.teacher import PILOT_VERSION, pilot_version_of

    held = pilot_version_of(read_checkpoint_file(Path(cfg.resume)))
    if held is not None and held != PILOT_VERSION:
      raise ValueError(
        f"--resume {cfg.resume} learned from pilot version {held}, not this pilot's "
        f"{PILOT_VERSION}: distil afresh (another --out)"
      )
  if cfg.lambda_cmd > 0.0 and not pilot:
    raise ValueError("--lambda-cmd needs the pilot as teacher (its issued commands)")
  # Only what the step's readers need: the pilot reads no oracle group, and the
  # planner's waypoints are read only by a waypoint predictor that learns.
  from focusnav.models.config import StudentModelCfg
  from focusnav.tasks.nav.env_cfgs import distillation_env_cfg

  learns_waypoints = (
    StudentModelCfg(method=cfg.method).uses_waypoints and not cfg.freeze_waypoints
  )
  env_cfg = distillation_env_cfg(
    cfg.env, pilot, learns_waypoints, traversability_labels=not cfg.freeze_perception
  )
  if cfg.prior_noise:
    from focusnav.tasks.nav.env_cfgs import with_prior_noise

    env_cfg = with_prior_noise(env_cfg, "student")
  if not pilot and cfg.teacher and not cfg.resume:
    from focusnav.learning.prior_head_ppo import refuse_prior_head

    refuse_prior_head(cfg.teacher, "distillation from")
  if not pilot:  # the teacher group as the oracle's actor was trained to read it
    from focusnav.learning.checkpoint import actor_history_of
    from focusnav.learning.distill_runner import teacher_history
    from focusnav.tasks.nav.env_cfgs import with_observation_history

    history = (
      teacher_history(cfg.resume) if cfg.resume else actor_history_of(cfg.teacher)
    )
    env_cfg = with_observation_history(env_cfg, "teacher", history)
  if pilot:  # a placeholder for the runner to build, replaced by the pilot
    agent["obs_groups"]["teacher"] = ["teacher"]
    agent["teacher"] = {"class_name": "MLPModel", "hidden_dims": (8,)}
  log_dir = (
    Path(cfg.log_root)
    / agent["experiment_name"]
    / datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
  ).resolve()
  print(
    f"[focusnav] distilling {cfg.method} on {task}, {cfg.env.scene.num_envs} envs -> {log_dir}"
  )
  env = build_env(env_cfg, device)
  try:
    if head == "prior":
      from focusnav.locomotion.env_pilot import prior_action_scale

      scale = prior_action_scale(env.unwrapped, prior)
      agent["student"]["model_cfg"]["action_scale"] = scale
    write_yaml(env_cfg, log_dir / "params" / "env.yaml")
    runner = DistillRunner(env, agent, str(log_dir), device)
    if head == "prior":
      from focusnav.learning.optim import regroup_optimizer

      regroup_optimizer(runner.alg, cfg.head_lr)
    write_yaml(agent, log_dir / "params" / "agent.yaml")
    sizes = NestedRolloutStorage.bytes_per_env_step(env.get_observations())
    write_json(
      {"bytes_per_env_step": sizes, "total": sum(sizes.values())},
      log_dir / "params" / "storage.json",
    )
    if pilot:
      runner.alg.use_teacher(PilotTeacher(env))
    if cfg.resume:
      runner.load(cfg.resume)
    else:
      if not pilot:
        runner.load_teacher(cfg.teacher)
      if cfg.init:
        from focusnav.perception.pretrain import (
          load_perception,
          load_pretrained,
          perception_state,
        )

        pretrained, _ = load_pretrained(cfg.init)
        names = load_perception(runner.alg.student.policy, perception_state(pretrained))
        print(f"[focusnav] initialised {len(names)} perception tensors from {cfg.init}")
        if cfg.freeze_waypoints:
          from focusnav.learning.distillation import FROZEN_WAYPOINTS

          held = [
            n
            for n, _ in runner.alg.student.policy.named_parameters()
            if n.startswith(FROZEN_WAYPOINTS) and n not in set(names)
          ]
          if held:
            raise ValueError(
              f"--freeze-waypoints: {cfg.init} does not hold {held[0]} (and "
              f"{len(held) - 1} more): they would stay at random"
            )
      if cfg.init_gait:
        from focusnav.learning.gait import hand_over
        from focusnav.workflows.gait import load_gait

        student = runner.alg.student.policy
        hand_over(student, load_gait(cfg.init_gait)[0], student.cfg.d_model)
        print(f"[focusnav] the GRU and head start from the gait of {cfg.init_gait}")
    runner.learn(cfg.iterations)
  finally:
    env.close()
  return log_dir


def saved_model_cfg(source: str) -> dict:
  """The model config saved in the checkpoint at ``source`` ({} where it has none)."""
  from focusnav.io import read_checkpoint_file

  return read_checkpoint_file(source).get("model_cfg") or {}


def head_of(
  head: str | None,
  prior: str | None,
  steer: bool | None,
  resume: str | None,
  init_gait: str | None,
  saved: dict | None = None,
) -> tuple[str, str, bool]:
  """(head, prior, steer) of the student (``DistillConfig.head``, ``.prior``,
  ``.steer``): the asked ones, checked against those of the run it continues or
  the gait it starts from, which fill in what was not asked. ``saved`` is that
  checkpoint's model config where the caller has read it already
  (``saved_model_cfg``); else it is read here.

  Raises:
    ValueError: An asked head, prior or steering that is not the checkpoint's.
  """
  source = resume or init_gait
  if not source:
    return head or "mlp", prior or "fastsac", bool(steer)
  if saved is None:
    saved = saved_model_cfg(source)
  have = (saved.get("head", "mlp"), saved.get("prior", "fastsac"))
  if (head or have[0]) != have[0] or (
    have[0] == "prior" and (prior or have[1]) != have[1]
  ):
    raise ValueError(
      f"{source} has a {have[0]!r} head ({have[1]}), not {head!r} ({prior}): "
      "a student keeps the head it started with"
    )
  steers = bool(saved.get("steer", False))
  if steer is not None and steer != steers:
    raise ValueError(
      f"{source} was trained with steer={steers}, not {steer}: a student keeps the "
      "head it started with"
    )
  return (*have, steers)


def steer_dock_of(
  asked: float | None, source: str | None, saved: dict | None = None
) -> float:
  """The steering law's docking radius (``DistillConfig.steer_dock``): the asked
  one, checked against that of the run it continues or the gait it starts from
  (``source``; 0 where it has none), which fills it in when not asked. ``saved``
  as in ``head_of``.

  Raises:
    ValueError: An asked radius that is not the checkpoint's.
  """
  if not source:
    return float(asked or 0.0)
  if saved is None:
    saved = saved_model_cfg(source)
  held = float(saved.get("steer_dock", 0.0))
  if asked is not None and abs(asked - held) > 1e-9:
    raise ValueError(
      f"{source} was trained with steer_dock={held:g}, not {asked:g}: a student "
      "keeps the head it started with"
    )
  return held


def perception_form_of(resume: str | None, init: str | None) -> dict:
  """The form of the student's perception (``PERCEPTION_FORM``: its channels and
  whether the traversability decoder has the skip), as ``StudentModelCfg``
  overrides: that of the distillation run it continues, else of the pretrained
  perception it starts from, else none (the defaults). A checkpoint older than a
  field leaves it at its default."""
  from focusnav.models.config import PERCEPTION_FORM

  if resume:
    from focusnav.io import read_checkpoint_file

    saved = read_checkpoint_file(resume).get("model_cfg") or {}
    return {k: saved[k] for k in PERCEPTION_FORM if k in saved}
  if init:
    from focusnav.perception.pretrain import pretrained_form

    return pretrained_form(init)
  return {}
