"""Kickstarted PPO for GuideOracle: the pilot's gait first, then the paper's reward.

Schmitt et al. 2018 ("Kickstarting deep reinforcement learning") add to the RL loss
the distance of the student's policy to a teacher's on the states the student
visits, with a weight that decays to zero. Here the student is the GuideOracle
actor (its inputs stay the paper's: proprioception, c_t, the two maps; no gait
phase) and the teacher is the pilot (``focusnav.locomotion``). A run goes through
three phases, counted in updates (``kickstart_phase``):

1. **Warm start** (``warm_start_iterations``): DAgger on the pilot. Each env
   executes the pilot's action with probability beta (linear from
   ``warm_start_beta[0]`` to ``[1]``), else the actor's mean. The actor's mean is
   regressed onto the pilot's actions (MSE) over the latest ``replay_iterations``
   roll-outs (DAgger's aggregated data, bounded); the critic learns the returns of
   the executed mix with PPO's value loss.
2. **Critic warm-up** (``critic_iterations``): roll-outs of the actor's own
   stochastic policy; only the value loss is minimised, the actor does not move, so
   that PPO's first advantages come from a critic of this policy.
3. **PPO** with eq. 2-3 and the task's regularisers, plus ``w_k`` times the mean
   squared distance between the actor's mean and the pilot's action on the stored
   states, where ``w_k`` falls linearly from ``weight`` to 0 over
   ``decay_iterations`` (``kickstart_weight``). Once it is 0 the pilot is no longer
   run, and the run is plain PPO.

A checkpoint holds the schedule's clock, the mixing generator and the warm start's
optimiser, not the replayed roll-outs (hundreds of MB at 256 envs): a warm start
resumed mid-way regresses on the roll-outs since the resume.

The pilot's actions travel with the roll-out as the observation key ``kickstart``
(no model reads it). The kickstarting term enters PPO's loss through rsl_rl's
auxiliary-loss hook (the one its symmetry extension uses: ``compute_loss`` added
with ``mirror_loss_coeff``), so PPO's update is rsl_rl's own.
"""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass
from typing import Literal

import torch
from rsl_rl.algorithms import PPO
from tensordict import TensorDict

from focusnav.learning import rng
from focusnav.learning.rng import cpu_generator

KICKSTART_KEY = "kickstart"
"""Observation key of the pilot's action [B, A] stored with each transition."""

Phase = Literal["warm_start", "critic", "ppo"]


@dataclass
class KickstartCfg:
  """Schedule of a kickstarted GuideOracle run (what ``--kick.*`` sets)."""

  warm_start_iterations: int = 100
  """Updates of DAgger on the pilot before PPO (0: none)."""
  warm_start_beta: tuple[float, float] = (1.0, 0.0)
  """Probability that an env executes the pilot's action, at the first warm-start
  iteration and from ``warm_start_beta_iterations`` on (linear in between)."""
  warm_start_beta_iterations: int | None = None
  """Warm-start iterations over which beta moves from its first value to its last;
  it then stays there (DAgger on the actor's own states). None: the whole warm
  start."""
  warm_start_epochs: int = 4
  """Roll-outs' worth of samples drawn from the replay per warm-start update (the
  update's cost does not grow with the replay)."""
  warm_start_mini_batches: int = 8
  """Mini-batches per roll-out's worth (each of roll-out size / this samples)."""
  warm_start_learning_rate: float = 1e-3
  """Adam's learning rate of the actor's regression."""
  replay_iterations: int = 8
  """Roll-outs the warm start regresses on (the latest ones; DAgger's aggregation)."""
  critic_iterations: int = 20
  """Updates that train only the critic, on the actor's own roll-outs."""
  weight: float = 1.0
  """Weight of the kickstarting term when PPO starts."""
  decay_iterations: int = 500
  """PPO updates over which the weight falls linearly to 0."""
  ppo_learning_rate: float = 1e-4
  """PPO's learning rate at its first update (its adaptive schedule moves it from
  there). PPO's Adam starts fresh for the actor, and at rsl_rl's 1e-3 its first
  steps undid the warm start's gait within 5 updates (CPU run of 2026-12-17)."""
  init_std: float = 0.2
  """The actor's action noise (std, action units) when PPO starts from the warm
  start; rsl_rl's default of 1.0 would bury the gait in noise."""
  seed: int = 0
  """Seed of the warm start's mixing draws and replay sampling."""

  def __post_init__(self) -> None:
    for name in (
      "warm_start_iterations",
      "critic_iterations",
      "decay_iterations",
    ):
      if getattr(self, name) < 0:
        raise ValueError(f"kickstart {name} must be >= 0, got {getattr(self, name)}")
    for name in ("warm_start_epochs", "warm_start_mini_batches", "replay_iterations"):
      if getattr(self, name) < 1:
        raise ValueError(f"kickstart {name} must be >= 1, got {getattr(self, name)}")
    if len(self.warm_start_beta) != 2 or not all(
      0.0 <= b <= 1.0 for b in self.warm_start_beta
    ):
      raise ValueError(
        f"warm_start_beta must be two probabilities, got {self.warm_start_beta}"
      )
    if (
      self.warm_start_beta_iterations is not None
      and self.warm_start_beta_iterations < 1
    ):
      raise ValueError("warm_start_beta_iterations must be >= 1 (or None)")
    if (
      self.weight < 0
      or self.init_std <= 0
      or self.warm_start_learning_rate <= 0
      or self.ppo_learning_rate <= 0
    ):
      raise ValueError(
        "kickstart weight >= 0, init_std > 0 and a positive rate, please"
      )
    self.warm_start_beta = tuple(float(b) for b in self.warm_start_beta)


def kickstart_phase(iteration: int, cfg: KickstartCfg) -> Phase:
  """The phase of update ``iteration`` (0-based, counted from the run's start)."""
  if iteration < cfg.warm_start_iterations:
    return "warm_start"
  if iteration < cfg.warm_start_iterations + cfg.critic_iterations:
    return "critic"
  return "ppo"


def warm_start_beta(iteration: int, cfg: KickstartCfg) -> float:
  """beta of warm-start iteration ``iteration``: linear from ``warm_start_beta[0]``
  (first) to ``[1]`` (at ``warm_start_beta_iterations - 1``, or the last), then
  held; 0 after the warm start."""
  if kickstart_phase(iteration, cfg) != "warm_start":
    return 0.0
  b0, b1 = cfg.warm_start_beta
  length = cfg.warm_start_beta_iterations or cfg.warm_start_iterations
  span = max(length - 1, 1)
  return b0 + (b1 - b0) * min(1.0, iteration / span)


def kickstart_weight(iteration: int, cfg: KickstartCfg) -> float:
  """w_k of the kickstarting term at update ``iteration``: 0 before PPO, then
  ``weight * max(0, 1 - k / decay_iterations)`` for the k-th PPO update (k = 0 at
  the first); exactly 0 from k = ``decay_iterations`` on."""
  if kickstart_phase(iteration, cfg) != "ppo" or cfg.decay_iterations == 0:
    return 0.0
  k = iteration - cfg.warm_start_iterations - cfg.critic_iterations
  return cfg.weight * max(0.0, 1.0 - k / cfg.decay_iterations)


def kickstart_distance(mean: torch.Tensor, teacher: torch.Tensor) -> torch.Tensor:
  """Mean over samples and joints of (mean - teacher)^2: the kickstarting term
  (and the warm start's regression loss). mean, teacher [B, A] in action units."""
  return (mean - teacher).pow(2).mean()


class _KickstartLoss:
  """rsl_rl's auxiliary-loss hook of PPO's update (the interface of its symmetry
  extension, without augmentation): ``compute_loss`` is the kickstarting term of a
  mini-batch and ``mirror_loss_coeff`` its weight."""

  use_mirror_loss = True
  use_data_augmentation = False

  def __init__(self) -> None:
    self.mirror_loss_coeff = 0.0

  def augment_batch(self, batch, original_batch_size: int) -> None:
    del batch, original_batch_size  # nothing to augment

  def compute_loss(self, actor, batch, original_batch_size: int) -> torch.Tensor:
    """The distance of the actor's mean (the update has just run the actor on this
    mini-batch) to the pilot's stored actions."""
    teacher = batch.observations[KICKSTART_KEY][:original_batch_size]
    return kickstart_distance(actor.output_mean[:original_batch_size], teacher)


class KickstartPPO(PPO):
  """rsl_rl's PPO with the warm start, the critic warm-up and the kickstarting term
  of ``KickstartCfg``. The pilot is bound with ``use_teacher`` after the runner is
  built (it reads the env's privileged state)."""

  def __init__(self, *args, kickstart: dict | KickstartCfg | None = None, **kwargs):
    super().__init__(*args, **kwargs)
    cfg = (
      kickstart
      if isinstance(kickstart, KickstartCfg)
      else KickstartCfg(**(kickstart or {}))
    )
    self.kick = cfg
    self.iteration = 0
    """Updates done so far (the schedule's clock; saved with the checkpoint)."""
    self.teacher = None
    """The pilot (``focusnav.locomotion.teacher.PilotTeacher``) or another model
    that maps an observation to actions [B, A]."""
    self.replay: deque[TensorDict] = deque(maxlen=cfg.replay_iterations)
    # A CPU generator (draws moved to the device): a checkpoint resumes on any device.
    self._gen = cpu_generator(cfg.seed)
    self._actor_optimizer = torch.optim.Adam(
      self.actor.parameters(), lr=cfg.warm_start_learning_rate
    )
    self._kick_loss = _KickstartLoss()

  # -- schedule ------------------------------------------------------------------

  @property
  def phase(self) -> Phase:
    return kickstart_phase(self.iteration, self.kick)

  @property
  def beta(self) -> float:
    return warm_start_beta(self.iteration, self.kick)

  @property
  def weight(self) -> float:
    return kickstart_weight(self.iteration, self.kick)

  @property
  def needs_teacher(self) -> bool:
    """Whether the pilot runs this update: until the kickstarting weight is 0 (in
    the critic warm-up too, so that its prior's state follows the robot)."""
    return self.phase != "ppo" or self.weight > 0.0

  # -- roll-out ------------------------------------------------------------------

  def act(self, obs: TensorDict) -> torch.Tensor:
    """PPO's sample (stored as PPO stores it), with the pilot's action stored as
    ``kickstart``; in the warm start the executed action is the pilot's (with
    probability beta per env) or the actor's mean."""
    if self.teacher is None:
      raise RuntimeError("no teacher bound: call KickstartPPO.use_teacher first")
    obs = obs.copy()
    if self.needs_teacher:
      teacher = self.teacher(obs).detach().to(self.device)
    else:
      teacher = torch.zeros(
        obs.batch_size[0], *self.storage.actions_shape, device=self.device
      )
    obs[KICKSTART_KEY] = teacher
    actions = super().act(obs)
    if self.phase == "warm_start":
      mean = self.transition.distribution_params[0]
      pick = rng.rand(self._gen, (actions.shape[0], 1), self.device)
      actions = torch.where(pick < self.beta, teacher, mean)
    told = getattr(self.teacher, "executed", None)
    if callable(told) and self.needs_teacher:  # the prior's previous-action input
      told(actions)
    return actions

  def process_env_step(self, obs, rewards, dones, extras) -> None:
    super().process_env_step(obs, rewards, dones, extras)
    reset = getattr(self.teacher, "reset", None)
    if callable(reset):
      reset(dones)

  # -- update --------------------------------------------------------------------

  def update(self) -> dict[str, float]:
    """The phase's update; returns its losses plus the schedule's values (logged
    by the runner under ``Loss/``)."""
    phase, weight, beta = self.phase, self.weight, self.beta
    if phase == "warm_start":
      losses = self._warm_start_update()
    elif phase == "critic":
      losses = self._critic_update()
    else:
      if (
        self.iteration == self.kick.warm_start_iterations + self.kick.critic_iterations
      ):
        self.learning_rate = self.kick.ppo_learning_rate  # PPO's first update
        for group in self.optimizer.param_groups:
          group["lr"] = self.learning_rate
      self.symmetry = self._kick_loss if weight > 0.0 else None
      self._kick_loss.mirror_loss_coeff = weight
      try:
        losses = super().update()
      finally:
        self.symmetry = None
      if "symmetry" in losses:
        losses["kickstart"] = losses.pop("symmetry")
    losses["kickstart_weight"] = weight
    losses["warm_start_beta"] = beta
    self.iteration += 1
    return losses

  def _actor_samples(self) -> TensorDict:
    """This roll-out's actor inputs and the pilot's actions, flattened [T * B]."""
    # rsl_rl's CNNModel keeps its 2D groups apart from the 1D ones.
    groups = [*self.actor.obs_groups, *getattr(self.actor, "obs_groups_2d", [])]
    keys = [*groups, KICKSTART_KEY]
    obs = self.storage.observations.flatten(0, 1)
    return obs.select(*keys).clone()

  def _warm_start_update(self) -> dict[str, float]:
    """MSE of the actor's mean to the pilot's actions over the replayed roll-outs,
    then PPO's value loss on this roll-out."""
    self.replay.append(self._actor_samples())
    data = torch.cat(list(self.replay), dim=0)
    n = data.batch_size[0]
    rollout = self.storage.num_envs * self.storage.num_transitions_per_env
    per_batch = max(1, rollout // self.kick.warm_start_mini_batches)
    steps = self.kick.warm_start_epochs * self.kick.warm_start_mini_batches
    bc = 0.0
    for _ in range(steps):
      idx = rng.randint(self._gen, n, (per_batch,), self.device)
      batch = data[idx]
      mean = self.actor(batch)
      loss = kickstart_distance(mean, batch[KICKSTART_KEY])
      self._actor_optimizer.zero_grad()
      loss.backward()
      torch.nn.utils.clip_grad_norm_(self.actor.parameters(), self.max_grad_norm)
      self._actor_optimizer.step()
      bc += loss.item()
    value = self._value_epochs()
    self.storage.clear()
    return {"warm_start_bc": bc / steps, "value": value}

  def _critic_update(self) -> dict[str, float]:
    value = self._value_epochs()
    self.storage.clear()
    return {"value": value}

  def _value_epochs(self) -> float:
    """PPO's (clipped) value loss over this roll-out's mini-batches; only the
    critic's parameters move."""
    total, count = 0.0, 0
    generator = self.storage.mini_batch_generator(
      self.num_mini_batches, self.num_learning_epochs
    )
    for batch in generator:
      values = self.critic(batch.observations)
      if self.use_clipped_value_loss:
        clipped = batch.values + (values - batch.values).clamp(
          -self.clip_param, self.clip_param
        )
        loss = torch.max(
          (values - batch.returns).pow(2), (clipped - batch.returns).pow(2)
        ).mean()
      else:
        loss = (batch.returns - values).pow(2).mean()
      self.optimizer.zero_grad()
      (self.value_loss_coef * loss).backward()
      torch.nn.utils.clip_grad_norm_(self.critic.parameters(), self.max_grad_norm)
      self.optimizer.step()
      total += loss.item()
      count += 1
    return total / max(count, 1)

  # -- checkpoint ----------------------------------------------------------------

  def save(self) -> dict:
    data = super().save()
    data["kickstart"] = {
      "cfg": asdict(self.kick),
      "iteration": self.iteration,
      "generator": self._gen.get_state(),
      "actor_optimizer": self._actor_optimizer.state_dict(),
    }
    return data

  def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
    result = super().load(loaded_dict, load_cfg, strict)
    state = loaded_dict.get("kickstart")
    if state is not None and (load_cfg is None or load_cfg.get("iteration", False)):
      self.iteration = int(state["iteration"])
      rng.restore_generator(self._gen, state["generator"], "kickstart mixing")
      self._actor_optimizer.load_state_dict(state["actor_optimizer"])
    return result

  def use_teacher(self, teacher) -> None:
    """The teacher whose actions the warm start clones and the kickstarting term
    pulls towards: the pilot (``focusnav.locomotion.teacher.PilotTeacher``) or any
    module mapping an observation to actions [B, A]; its ``executed(actions)`` and
    ``reset(dones)`` are called when it has them."""
    self.teacher = teacher

  @staticmethod
  def construct_algorithm(obs: TensorDict, env, cfg: dict, device: str) -> KickstartPPO:
    """PPO's construction with room for ``kickstart`` in the stored observations;
    the caller then binds the teacher (``use_teacher``)."""
    obs = obs.copy()
    obs[KICKSTART_KEY] = torch.zeros(
      obs.batch_size[0], env.num_actions, device=obs.device
    )
    alg = PPO.construct_algorithm(obs, env, cfg, device)
    if not isinstance(alg, KickstartPPO):
      raise TypeError(f"{type(alg).__name__} is not KickstartPPO")
    return alg
