"""``focusnav train``: PPO on a task (the GuideOracle teacher)."""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field
from datetime import datetime
from pathlib import Path

from mjlab.rl import RslRlOnPolicyRunnerCfg

from focusnav.io import write_yaml
from focusnav.learning.kickstart import KickstartCfg
from focusnav.tasks.nav.env_cfgs import NavEnvCfg
from focusnav.workflows.common import build_env, default_device, runner_class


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
  kickstart: str | None = None
  """``pilot``: warm-start the actor on the pilot, then PPO with a decaying
  kickstarting term (``focusnav.learning.kickstart``; schedule in ``--kick.*``).
  A resumed kickstarted run continues its own schedule without this flag."""
  kick: KickstartCfg = field(default_factory=KickstartCfg)
  """The kickstart's schedule (used with ``--kickstart``)."""
  reset_learning_rate: bool = False
  """With ``--resume``: continue at ``--agent.algorithm.learning-rate`` instead of
  the checkpoint's (which an adaptive schedule may have pinned at its floor)."""
  head: str = "mlp"
  """The actor's action head: ``mlp`` (rsl_rl's CNN + MLP, the paper's) or
  ``prior`` (that MLP fills the locomotion prior's command slots and the frozen
  prior drives the joints: ``focusnav.learning.prior_head_ppo``). A resumed run
  keeps its checkpoint's head."""
  steer: bool = True
  """With ``--head prior``: the learned command is added to a proportional steering
  law's (towards the goal of c_t; ``focusnav.models.prior_head.steering_command``),
  so PPO starts from a robot that walks to its goal in a straight line (beyond the
  paper). A resumed run keeps its checkpoint's choice."""
  init_std: float | None = None
  """Initial policy noise; default the head's (mlp: the agent config's 1.0 on the
  joint targets; prior: 0.25 on the pre-bound command slots, stationary)."""
  max_std: float | None = None
  """With ``--head prior``: the bound on the command noise's stationary std (PPO may
  shrink the noise, not grow it past this); default the initial std. 0 lifts the
  bound. Not saved in the checkpoint: a resume takes this run's value, and a
  checkpoint whose noise grew past it continues at the bound."""


HEADS = ("mlp", "prior")
KICKSTART_TEACHERS = ("pilot",)
KICKSTART_ALGORITHM = "focusnav.learning.kickstart:KickstartPPO"


def saved_kickstart(path_or_data: str | os.PathLike | dict) -> KickstartCfg | None:
  """The kickstart schedule a ``focusnav train`` checkpoint (a path or its loaded
  dict) was trained with (None for a plain PPO checkpoint)."""
  from focusnav.learning.checkpoint import load_checkpoint

  data = (
    path_or_data if isinstance(path_or_data, dict) else load_checkpoint(path_or_data)
  )
  state = data.get("kickstart")
  if state is None:
    return None
  saved = dict(state["cfg"])
  saved["warm_start_beta"] = tuple(saved["warm_start_beta"])
  return KickstartCfg(**saved)


def agent_dict(cfg: TrainConfig) -> dict:
  """The runner config as rsl_rl reads it; with ``kickstart``, the algorithm is
  ``KickstartPPO`` with the schedule, and the actor starts at ``kick.init_std``."""
  agent = asdict(cfg.agent)
  if cfg.head not in HEADS:
    raise ValueError(f"unknown --head {cfg.head!r}; use one of {HEADS}")
  if cfg.head == "prior" and cfg.kickstart is not None:
    raise ValueError(
      "--head prior starts from the prior's gait already; --kickstart is for the "
      "mlp head (a kickstarted prior-head run is not built)"
    )
  if cfg.init_std is not None:
    if cfg.init_std <= 0:
      raise ValueError(f"--init-std must be > 0, got {cfg.init_std}")
    agent["actor"]["distribution_cfg"]["init_std"] = cfg.init_std
  if cfg.head == "prior":
    prior_noise_bound(cfg.init_std, cfg.max_std)  # refuses a bad bound early
  elif cfg.max_std is not None:
    raise ValueError("--max-std bounds a prior head's command noise; use --head prior")
  if cfg.kickstart is None:
    return agent
  if cfg.kickstart not in KICKSTART_TEACHERS:
    raise ValueError(
      f"unknown --kickstart {cfg.kickstart!r}; use one of {KICKSTART_TEACHERS}"
    )
  agent["algorithm"]["class_name"] = KICKSTART_ALGORITHM
  agent["algorithm"]["kickstart"] = asdict(cfg.kick)
  distribution = agent["actor"].get("distribution_cfg") or {}
  distribution["init_std"] = cfg.kick.init_std
  agent["actor"]["distribution_cfg"] = distribution
  return agent


def prior_noise_bound(init_std: float | None, max_std: float | None) -> float | None:
  """The stationary std bound of a prior-head actor: ``max_std``, or the initial
  std when None, or no bound for 0 (``TrainConfig.max_std``)."""
  from focusnav.learning.prior_head_ppo import INIT_STD, check_noise_bound

  start = init_std if init_std is not None else INIT_STD
  if max_std is None:
    return start
  if max_std < 0:
    raise ValueError(f"--max-std must be >= 0 (0: no bound), got {max_std}")
  if max_std == 0:
    return None
  check_noise_bound(start, max_std)
  return max_std


def _with_prior_head(
  agent: dict, env, init_std: float | None, steer: bool, max_std: float | None
) -> dict:
  """``agent`` with a ``PriorHeadActor`` over the env's actor observation (its
  learned command added to the steering law's with ``steer``, its noise bounded by
  ``prior_noise_bound``)."""
  from focusnav.learning.prior_head_ppo import (
    INIT_STD,
    command_slice_of,
    prior_head_agent,
    proprio_slices_of,
  )
  from focusnav.locomotion.env_pilot import prior_action_scale

  group = agent["obs_groups"]["actor"][0]
  return prior_head_agent(
    agent,
    prior_action_scale(env.unwrapped),
    proprio_slices_of(env, group),
    init_std=init_std if init_std is not None else INIT_STD,
    command_slice=command_slice_of(env, group) if steer else None,
    max_std=prior_noise_bound(init_std, max_std),
  )


def run_train(task: str, cfg: TrainConfig) -> Path:
  """Train ``task``; return the run directory (``model_<it>.pt`` checkpoints,
  ``params/{env,agent}.yaml``, tensorboard logs)."""
  from focusnav.tasks.nav.rl_cfg import cpu_smoke

  if cfg.smoke:
    cpu_smoke(cfg.agent)
  if cfg.resume:
    from focusnav.learning.checkpoint import actor_history_of, load_checkpoint

    data = load_checkpoint(cfg.resume)  # read once for the schedule and the history
    saved = saved_kickstart(data)
    if saved is not None:
      cfg.kickstart, cfg.kick = cfg.kickstart or "pilot", saved
    elif cfg.kickstart is not None:
      raise ValueError(
        f"{cfg.resume} was trained without --kickstart; resume it without the flag "
        "or start a new run"
      )
    from focusnav.learning.prior_head_ppo import HEAD_INFO
    from focusnav.tasks.nav.env_cfgs import (
      observation_history,
      with_observation_history,
    )

    saved_head = (data.get("infos") or {}).get(HEAD_INFO, {}).get("head", "mlp")
    if cfg.head != "mlp" and cfg.head != saved_head:
      raise ValueError(
        f"{cfg.resume} has a {saved_head!r} head, not --head {cfg.head!r}; resume it "
        "without the flag or start a new run"
      )
    cfg.head = saved_head
    if saved_head == "prior":
      cfg.steer = data["infos"][HEAD_INFO].get("command_slice") is not None
    history = actor_history_of(data)
    if history and not observation_history(cfg.env, "actor"):
      # The actor's input as it was trained (the runner's load refuses another).
      cfg.env = with_observation_history(cfg.env, "actor", history)
      print(f"[focusnav] the actor's observation history from {cfg.resume}: {history}")
  if cfg.head == "prior":
    from focusnav.tasks.nav.env_cfgs import with_prior_noise

    # The frozen prior walks on the observation noise it was trained with.
    cfg.env = with_prior_noise(cfg.env, "actor")
    print("[focusnav] the prior's inputs carry holosoma's observation noise")
  device = cfg.device or default_device()
  rank = int(os.environ.get("RANK", "0"))
  cfg.agent.seed += rank  # torchrun: each process samples different episodes
  cfg.kick.seed = cfg.agent.seed
  agent = agent_dict(cfg)  # refuses an unknown teacher before the env is built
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
    if cfg.kickstart is not None:
      write_yaml(cfg.kick, log_dir / "params" / "kickstart.yaml")
    if cfg.head == "prior":
      agent = _with_prior_head(agent, env, cfg.init_std, cfg.steer, cfg.max_std)
      bound = prior_noise_bound(cfg.init_std, cfg.max_std)
      print(
        "[focusnav] the actor's action head is the locomotion prior (frozen); its "
        + ("command noise is unbounded" if bound is None else f"noise std <= {bound:g}")
      )
    runner = runner_class(task)(env, agent, str(log_dir), device)
    if cfg.kickstart is not None:
      from focusnav.locomotion.teacher import PilotTeacher

      runner.alg.use_teacher(PilotTeacher(env))
    if cfg.resume:
      runner.resume_terrain = True  # continue at the envs' curriculum levels
      runner.load(cfg.resume)
      print(
        f"[focusnav] resumed from {cfg.resume} at iteration "
        f"{runner.current_learning_iteration}"
      )
      if cfg.reset_learning_rate:
        runner.alg.learning_rate = cfg.agent.algorithm.learning_rate
        for group in runner.alg.optimizer.param_groups:
          group["lr"] = runner.alg.learning_rate
        print(f"[focusnav] learning rate reset to {runner.alg.learning_rate:g}")
    runner.learn(cfg.agent.max_iterations, init_at_random_ep_len=cfg.resume is None)
  finally:
    env.close()
  return log_dir
