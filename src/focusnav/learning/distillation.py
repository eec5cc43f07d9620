"""DAgger from GuideOracle with the total loss of eq. 15, on rsl_rl's ``Distillation``.

``StudentModel`` wraps ``focusnav.models.StudentPolicy`` (any variant) in the model
interface rsl_rl's distillation drives: observation groups in, actions out, the GRU
state kept per env, reset on done. In the update the gradient flows back through the
GRU state over up to ``gradient_length`` steps (truncated BPTT): the state is cut
only for the envs that finished and, for all envs, after each optimiser step.

``StudentDistillation`` is rsl_rl's algorithm with two additions:

- eq. 15, L_total = L_bc + lambda_1 L_t + lambda_2 L_p + lambda_3 L_g, the labels I_t,
  q_k and S_m read from the ``ground_truth`` observation group stored with the
  roll-out (never an input of the student); L_p reads a second, teacher-forced
  decoding of the waypoints, while WGSCA, the gate, the GRU and L_bc read the
  free-running one, as in a roll-out; each term is logged on its own;
- DAgger's mixing: each env executes the teacher's action with probability beta,
  which starts at ``beta_start`` and is multiplied by ``beta_decay`` after every
  update, down to ``beta_min`` (a fresh student that falls at once visits no useful states). The mixing
  draws come from a generator seeded by the run's seed and rank, saved with the
  checkpoint so that a resumed run draws what the uninterrupted one would have.

The SASG gate is thresholded in the roll-out (as in evaluation) and sampled
(Gumbel, eq. 11) in the update only.

The teacher is rsl_rl's model of the oracle's PPO actor, frozen: it is never in the
optimiser, runs in eval mode, and its observation normaliser is not updated.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import torch
from rsl_rl.algorithms import Distillation
from rsl_rl.storage import RolloutStorage
from tensordict import TensorDict
from torch import nn

from focusnav.learning import rng
from focusnav.learning.rng import cpu_generator
from focusnav.models.checkpoint import cfg_from_dict
from focusnav.models.policy import (
  PlannedFeatures,
  StudentInput,
  StudentOutput,
  StudentPolicy,
)
from focusnav.models.prior_head import PriorHeadPolicy, command_loss
from focusnav.models.recurrent import zero_finished
from focusnav.models.waypoint_predictor import WaypointPrediction

WINDOW_STEPS = 4
"""Steps encoded in one batch in the update. On a 2-core CPU at 16 envs, 4 steps
(64 samples) ran 1.2-1.4x step by step, and a whole 15-step window 0.8x: the
larger batches' voxel grids leave the caches (``docs/benchmarks.md``)."""

GROUND_TRUTH = "ground_truth"
"""Observation group of the labels (I_t ``traversability``, q_k ``waypoints``, S_m
``stability``)."""


def _group(obs, name: str) -> dict[str, torch.Tensor]:
  value = obs[name]
  return {k: value[k] for k in value.keys()} if hasattr(value, "keys") else value


FROZEN_PERCEPTION = ("bev.", "traversability.")
"""``StudentPolicy`` parameters that ``freeze_perception`` holds fixed: the BEV
encoder and the traversability decoder (the pretrained part whose backward pass is
the update's largest cost). The tokens' projection, the waypoint predictor, WGSCA,
the gate and the GRU keep learning."""

FROZEN_WAYPOINTS = ("patch_embed.", "waypoint_predictor.")
"""What ``freeze_waypoints`` also holds fixed: the tokens' projection and the
waypoint predictor (pretrained with the perception). What is left to learn is the
attention over the tokens (WGSCA, PGCA or the flattening), the gate and the GRU, and
the update runs nothing before them (``docs/benchmarks.md``)."""


HALF_PRECISION = ("cloud",)
"""Observation terms the roll-out stores in float16: the cloud is most of a step's
bytes, and float16 keeps its coordinates (within the BEV grid, |x| < 8 m) to better
than 4 mm, far below the 0.125 m voxel; its valid and source channels are 0/1."""


def _leaves(obs):
  """(key, tensor) of every observation term, nested groups included."""
  for key in obs.keys():
    value = obs[key]
    if isinstance(value, TensorDict):
      for sub in value.keys(True, True):
        yield (key, *((sub,) if isinstance(sub, str) else sub)), value[sub]
    else:
      yield (key,), value


class NestedRolloutStorage(RolloutStorage):
  """rsl_rl's storage with the observations allocated like the first observation,
  nested groups included (mjlab gives a group of separate terms, such as the
  student's, as a nested TensorDict; rsl_rl's own allocation keeps only its batch
  shape), and the terms of ``HALF_PRECISION`` stored in float16 (``copy_`` casts on
  the way in; ``StudentModel`` casts back)."""

  def __init__(
    self, training_type, num_envs, num_transitions_per_env, obs, *args, **kw
  ):
    super().__init__(training_type, num_envs, num_transitions_per_env, obs, *args, **kw)
    steps = num_transitions_per_env
    self.observations = (
      obs.to(self.device).unsqueeze(0).expand(steps, *obs.batch_size).clone().zero_()
    )
    for key, value in list(_leaves(self.observations)):
      if key[-1] in HALF_PRECISION and value.is_floating_point():
        self.observations.set(key, value.to(torch.float16))

  @staticmethod
  def bytes_per_env_step(obs) -> dict[str, int]:
    """Bytes one env-step of the roll-out stores, per observation group (with the
    float16 terms of ``HALF_PRECISION``)."""
    out: dict[str, int] = {}
    for key, t in _leaves(obs):
      size = (
        2 if key[-1] in HALF_PRECISION and t.is_floating_point() else t.element_size()
      )
      out[key[0]] = out.get(key[0], 0) + t[0].numel() * size
    return out


class StudentModel(nn.Module):
  """rsl_rl model interface over ``StudentPolicy``.

  Args:
    obs: A first observation (TensorDict), for the sizes.
    obs_groups: rsl_rl's observation sets -> groups; the set ``obs_set`` must name the
      ``student`` group (a dict of S_p terms, ``command`` and ``cloud``).
    obs_set: ``student``.
    output_dim: Actions.
    model_cfg: ``StudentModelCfg`` fields as a dict (``cfg_to_dict``).
    proprio_terms: The S_p terms of the student group, in order.
  """

  is_recurrent = True

  def __init__(
    self,
    obs,
    obs_groups: dict[str, list[str]],
    obs_set: str,
    output_dim: int,
    model_cfg: dict,
    proprio_terms: tuple[str, ...],
  ) -> None:
    super().__init__()
    groups = list(obs_groups[obs_set])
    if len(groups) != 1:
      raise ValueError(f"the student reads one observation group, got {groups}")
    self.group = groups[0]
    self.proprio_terms = tuple(proprio_terms)
    cfg = cfg_from_dict(model_cfg)
    student = _group(obs, self.group)
    proprio = sum(student[k].shape[-1] for k in self.proprio_terms)
    if proprio != cfg.proprio_dim or output_dim != cfg.num_actions:
      raise ValueError(
        f"the task gives S_p of {proprio} and {output_dim} actions; the student "
        f"config expects {cfg.proprio_dim} and {cfg.num_actions}"
      )
    self.policy = StudentPolicy(cfg)
    self.hidden: torch.Tensor | None = None
    """[B, H] GRU state of the roll-out (None: zeros)."""
    self.in_update = False
    """Set by the update: decode the waypoints a second time teacher-forced on q_k
    (for L_p only) and sample the gate; never in a roll-out."""
    self.teacher_forcing = True
    """Make that teacher-forced decoding in the update (False for a frozen waypoint
    predictor: L_p then has nothing to train)."""
    self.last_output: StudentOutput | None = None
    self.decode_traversability = True
    """Decode Î_t from the cloud (False for a frozen perception: nothing learns
    from it, so its logits are NaN and L_t is 0)."""

  def forward(self, obs, masks=None, hidden_state=None, stochastic_output=False):
    del (
      masks,
      stochastic_output,
    )  # deterministic student, stepped one env step at a time
    x, out = self.encode(obs)
    h = hidden_state if hidden_state is not None else self.hidden
    out.actions, out.hidden = self.policy.policy(x, h)
    self.hidden = out.hidden
    self.last_output = out
    return out.actions

  def encode(
    self, obs, kept: dict[str, torch.Tensor] | None = None
  ) -> tuple[torch.Tensor, StudentOutput]:
    """``StudentPolicy.encode`` of observations [N] (one step of B envs, or several
    steps' samples stacked): the GRU's input [N, I] and the output without actions.

    Args:
      kept: The samples' features kept from the roll-out (``kept_features``), each
        [N, ...]; None computes everything from the cloud.
    """
    group = {k: v.float() for k, v in _group(obs, self.group).items()}  # float16 cloud
    inp = StudentInput.from_observation(group, self.proprio_terms)
    perception = planned = teacher = None
    if kept is not None:
      perception = (kept.get("bev"), kept.get("traversability"))
      if "tokens" in kept:
        pred = None
        if "waypoints" in kept:
          pred = WaypointPrediction(kept["waypoints"], kept["latents"], None)
        planned = PlannedFeatures(kept["tokens"], pred)
    if (
      self.in_update
      and self.teacher_forcing
      and planned is None
      and self.policy.cfg.uses_waypoints
    ):
      teacher = _group(obs, GROUND_TRUTH)["waypoints"]
    rows = None if self.decode_traversability else ()
    return self.policy.encode(
      inp, teacher, self.in_update, perception, planned, traversability_rows=rows
    )

  def recur(self, x: torch.Tensor) -> torch.Tensor:
    """One GRU step from the kept state on inputs x [B, I] (``encode``): actions."""
    actions, self.hidden = self.policy.policy(x, self.hidden)
    return actions

  def reset(self, dones: torch.Tensor | None = None, hidden_state=None) -> None:
    """Zero the GRU state of finished envs (all when ``dones`` is None), or set it."""
    if hidden_state is not None:
      self.hidden = hidden_state
    else:
      self.hidden = zero_finished(self.hidden, dones)

  def get_hidden_state(self):
    return self.hidden

  def detach_hidden_state(self, dones: torch.Tensor | None = None) -> None:
    """Cut the gradient through the GRU state: of the envs in ``dones`` [B] (a
    finished episode), or of every env when ``dones`` is None (after an optimiser
    step). The other envs keep their graph, so the next step's loss reaches back
    through the GRU (rsl_rl's recurrent modules do the same)."""
    if self.hidden is None:
      return
    if dones is None:
      self.hidden = self.hidden.detach()
    else:
      cut = dones.bool().view(-1, 1)
      self.hidden = torch.where(cut, self.hidden.detach(), self.hidden)

  def update_normalization(self, obs) -> None:
    """No normaliser: the student's inputs are in metres, radians and seconds."""

  @property
  def output_std(self) -> torch.Tensor:
    """0: the student acts deterministically (rsl_rl's logger reads this)."""
    return torch.zeros(self.policy.cfg.num_actions)


class StudentDistillation(Distillation):
  """rsl_rl ``Distillation`` with eq. 15's auxiliary losses and DAgger's beta."""

  student: StudentModel

  def __init__(
    self,
    student,
    teacher,
    storage,
    beta_start: float = 0.0,
    beta_decay: float = 0.9,
    beta_min: float = 0.0,
    seed: int = 0,
    freeze_perception: bool = False,
    replay_rollouts: int = 0,
    freeze_waypoints: bool = False,
    rollouts_per_batch: int = 1,
    lambda_cmd: float = 0.0,
    **kwargs,
  ) -> None:
    super().__init__(student, teacher, storage, **kwargs)
    if lambda_cmd < 0.0:
      raise ValueError(f"lambda_cmd must be >= 0, got {lambda_cmd}")
    if lambda_cmd > 0.0 and not isinstance(self.student.policy.policy, PriorHeadPolicy):
      raise ValueError("lambda_cmd needs a student with a prior head (--head prior)")
    self.lambda_cmd = lambda_cmd
    """Weight of L_cmd: the prior head's latent command against the command the
    teacher issued (the pilot's ``last_command``), beyond the paper."""
    self._commands: torch.Tensor | None = None
    """[T, B, 3] the teacher's issued commands of the stored steps (L_cmd)."""
    if not 0.0 <= beta_start <= 1.0:
      raise ValueError(f"beta_start must be in [0, 1], got {beta_start}")
    if not 0.0 <= beta_min <= beta_start:
      raise ValueError(f"beta_min must be in [0, beta_start], got {beta_min}")
    if replay_rollouts < 0:
      raise ValueError(f"replay_rollouts must be >= 0, got {replay_rollouts}")
    if rollouts_per_batch < 1:
      raise ValueError(f"rollouts_per_batch must be >= 1, got {rollouts_per_batch}")
    if rollouts_per_batch > 1 and replay_rollouts < 1:
      raise ValueError("rollouts_per_batch > 1 needs replay_rollouts to draw from")
    self.replay: deque[_Rollout] = deque(maxlen=max(1, replay_rollouts))
    """The latest ``replay_rollouts`` roll-outs (DAgger's aggregated data, bounded):
    every epoch but the last passes over one of them drawn at random; the last
    always over the newest. Not saved with a checkpoint (tens of MB each): a
    resumed run starts with an empty replay."""
    self.replay_rollouts = replay_rollouts
    self.freeze_perception = freeze_perception
    """Hold ``FROZEN_PERCEPTION`` fixed. L_t then has no gradient: Î_t is not
    decoded (the env need not store I_t, ``distillation_env_cfg``) and L_t is
    not logged."""
    if freeze_perception:
      for name, p in self.student.policy.named_parameters():
        if name.startswith(FROZEN_PERCEPTION):
          p.requires_grad_(False)
      self.student.decode_traversability = False
    self.freeze_waypoints = False
    """Also hold ``FROZEN_WAYPOINTS`` fixed (L_p is then logged on the free-running
    decoding, not learned): ``set_freeze_waypoints``."""
    if freeze_waypoints:
      self.set_freeze_waypoints(True)
    self.rollouts_per_batch = rollouts_per_batch
    """Roll-outs per gradient pass, side by side as one batch of envs: the newest
    and ``rollouts_per_batch - 1`` drawn from the replay in the last pass, all drawn
    in the others (more samples per optimiser step at the same number of steps)."""
    self.cache_perception = freeze_perception
    """Keep the roll-out's features for the update instead of encoding the stored
    clouds again (only frozen parameters give the same features in both;
    ``focusnav bench distill`` times the two): see ``kept_features``."""
    self._kept: dict[str, torch.Tensor] | None = None
    """The stored steps' kept features, each [T, B, ...] (``_keep``)."""
    self.beta = beta_start
    self.beta_decay = beta_decay
    self.beta_min = beta_min
    self.window_steps = WINDOW_STEPS
    """Steps of a window encoded in one batch (1: step by step; the losses are the
    same for any value; ``focusnav bench distill`` times them)."""
    # CPU generators (draws moved to the device): a checkpoint resumes on any device.
    self._gen = cpu_generator(mixing_seed(seed, self.gpu_global_rank))
    self._replay_gen = cpu_generator(mixing_seed(seed, self.gpu_global_rank) + 1)
    for p in self.teacher.parameters():
      p.requires_grad_(False)

  def set_freeze_waypoints(self, frozen: bool) -> None:
    """Hold ``FROZEN_WAYPOINTS`` fixed (True) or train them (False) from the next
    roll-out on (``focusnav bench distill`` times the two in one process)."""
    if frozen and not self.freeze_perception:
      raise ValueError(
        "freeze_waypoints needs freeze_perception: the tokens and waypoints are "
        "computed from F_bev"
      )
    self.freeze_waypoints = frozen
    self.student.teacher_forcing = not frozen
    self._kept = None  # what a roll-out keeps changes
    for name, p in self.student.policy.named_parameters():
      if name.startswith(FROZEN_WAYPOINTS):
        p.requires_grad_(not frozen)

  def act(self, obs) -> torch.Tensor:
    """The student's action, or with probability beta per env the teacher's; both
    and the observation are stored."""
    student = self.student(obs).detach()
    teacher = self.teacher(obs).detach()
    self.transition.actions = student
    self.transition.privileged_actions = teacher
    self.transition.observations = obs
    if self.lambda_cmd > 0.0:
      self._keep_command()
    if self.cache_perception:
      self._keep(self.student.last_output)
    if self.beta <= 0.0:
      executed = student
    else:
      pick = rng.rand(self._gen, (student.shape[0], 1), student.device)
      executed = torch.where(pick < self.beta, teacher, student)
    told = getattr(self.teacher, "executed", None)
    if callable(told):  # a teacher with state of its own (the pilot's prior)
      told(executed)
    return executed

  def _keep_command(self) -> None:
    """Copy the command the teacher issued this step into the slot of the storage
    step the transition goes to (L_cmd's target)."""
    issued = getattr(self.teacher, "last_command", None)
    if issued is None:
      raise RuntimeError(
        "lambda_cmd needs a teacher that issues velocity commands (the pilot)"
      )
    steps = self.storage.num_transitions_per_env
    if self._commands is None or self._commands.shape[1] != issued.shape[0]:
      with torch.inference_mode(False):  # the roll-out runs in inference mode
        self._commands = issued.new_zeros(steps, *issued.shape)
    self._commands[self.storage.step].copy_(issued.detach())

  def _keep(self, out: StudentOutput | None) -> None:
    """Copy this step's kept features (``kept_features``) into the slot of the
    storage step the transition goes to (normal tensors, so the update's graph can
    read them)."""
    if out is None or out.bev is None:
      raise RuntimeError("the student's roll-out step gave no F_bev to keep")
    if not self.freeze_perception:
      raise RuntimeError(
        "cache_perception needs freeze_perception: a learning perception changes "
        "its features between the roll-out and the update"
      )
    features = kept_features(
      out, self.freeze_waypoints, self.student.decode_traversability
    )
    steps = self.storage.num_transitions_per_env
    batch = out.bev.shape[0]
    if self._kept is None or next(iter(self._kept.values())).shape[1] != batch:
      with torch.inference_mode(False):  # the roll-out runs in inference mode
        self._kept = {
          k: torch.zeros(steps, *t.shape, device=t.device, dtype=t.dtype)
          for k, t in features.items()
        }
    for k, t in features.items():
      self._kept[k][self.storage.step].copy_(t.detach())

  def use_teacher(self, teacher: nn.Module) -> None:
    """Replace the teacher (the pilot instead of an oracle's actor)."""
    self.teacher = self._raw_teacher = teacher.to(self.device)
    for p in self.teacher.parameters():
      p.requires_grad_(False)
    self.teacher_loaded = True

  def process_env_step(self, obs, rewards, dones, extras) -> None:
    # The teacher's normaliser stays as trained: only the student's is updated (none).
    super().process_env_step(obs, rewards, dones, extras)

  def update(self) -> dict[str, float]:
    """rsl_rl's truncated-BPTT loop over the stored steps with L_total of eq. 15;
    with ``replay_rollouts``, the epochs before the last pass over earlier
    roll-outs drawn from the replay."""
    self.num_updates += 1
    totals = {
      "behavior": 0.0,
      "traversability": 0.0,
      "waypoints": 0.0,
      "gate": 0.0,
      "command": 0.0,
    }
    cnt = 0
    newest = _Rollout.of(self, copy=self.replay_rollouts > 0)
    passes = [newest] * self.num_learning_epochs
    if self.replay_rollouts > 0:
      self.replay.append(newest)
      older = list(self.replay)
      k, epochs = self.rollouts_per_batch, self.num_learning_epochs
      draws = torch.randint(len(older), (epochs * k - 1,), generator=self._replay_gen)
      picks = [older[int(i)] for i in draws]
      passes = [_Rollout.cat(picks[e * k : (e + 1) * k]) for e in range(epochs - 1)]
      passes.append(_Rollout.cat([newest, *picks[(epochs - 1) * k :]]))
    self.student.in_update = True
    try:
      for rollout in passes:
        if rollout.hidden is None:  # zeros, as many as the pass has envs
          self.student.hidden = None
        else:
          self.student.reset(hidden_state=rollout.hidden)
        self.student.detach_hidden_state()
        steps = rollout.steps()
        for start in range(0, len(steps), self.gradient_length):
          window = steps[start : start + self.gradient_length]
          self._step(
            self._window_loss(window, totals, start, rollout.kept, rollout.commands)
          )
          cnt += len(window)
    finally:
      self.student.in_update = False
    self.storage.clear()
    hidden = self.student.get_hidden_state()
    if hidden is not None:  # the newest roll-out's envs lead the last pass
      self.student.hidden = hidden[: newest.dones.shape[1]]
    self.last_hidden_states = (self.student.get_hidden_state(), None)
    self.student.detach_hidden_state()
    self.beta = max(self.beta * self.beta_decay, self.beta_min)
    out = {k: v / max(cnt, 1) for k, v in totals.items()}
    if "waypoints" not in newest.observations[GROUND_TRUTH].keys():
      # A predictor that does not learn gets no labels (``distillation_env_cfg``):
      # L_p is not measured.
      del out["waypoints"]
    if not self.student.decode_traversability:
      # A frozen perception: Î_t is not decoded, L_t is not measured.
      del out["traversability"]
    if self.lambda_cmd <= 0.0:
      del out["command"]  # no issued commands kept: L_cmd is not measured
    # L_bc over the teacher actions' own spread (their per-joint variance over the
    # newest roll-out, averaged as the MSE averages): 1 is as good as always
    # predicting their mean; comparable across teachers and terrains.
    a = newest.privileged_actions.reshape(-1, newest.privileged_actions.shape[-1])
    spread = float(a.var(dim=0, unbiased=False).mean())
    out["behavior_relative"] = out["behavior"] / max(spread, 1e-12)
    return out

  def _window_loss(
    self,
    window: list,
    totals: dict[str, float],
    start: int = 0,
    kept: dict[str, torch.Tensor] | None = None,
    commands: torch.Tensor | None = None,
  ) -> torch.Tensor:
    """L_total summed over the steps of one truncated-BPTT window (stored steps
    ``start``, ``start + 1``, ...). Everything before the GRU runs once for all the
    window's samples (it holds no state, and the parameters do not change within a
    window), so ``window_steps`` steps of samples can go through it in one batch,
    with the same sums; the GRU then steps through them in order, its state cut
    for the envs that finished. ``kept``: the roll-out's kept features [T, B, ...]
    (``cache_perception``), or None to encode the clouds. ``commands``: the
    teacher's issued commands [T, B, 3] for L_cmd (``lambda_cmd``)."""
    steps = len(window)
    k = max(1, self.window_steps)
    loss, xs = 0, []
    for i in range(0, steps, k):
      chunk = window[i : i + k]
      obs = torch.cat([b.observations for b in chunk], dim=0)
      features = None
      if kept is not None:
        at = slice(start + i, start + i + len(chunk))
        features = {k: t[at].flatten(0, 1) for k, t in kept.items()}
      x, out = self.student.encode(obs, features)
      truth = _group(obs, GROUND_TRUTH)
      aux = self.student.policy.auxiliary_losses(
        out,
        truth.get("traversability") if self.student.decode_traversability else None,
        truth.get("waypoints"),
        truth["stability"].reshape(-1),
        frozen_waypoints=self.freeze_waypoints,
      )
      loss = loss + len(chunk) * aux.total  # the per-step means summed
      totals["traversability"] += len(chunk) * aux.traversability.item()
      totals["waypoints"] += len(chunk) * aux.waypoints.item()
      totals["gate"] += len(chunk) * aux.gate.item()
      xs.append(x)
    x = torch.cat(xs)
    n = x.shape[0] // steps
    for k, b in enumerate(window):
      actions = self.student.recur(x[k * n : (k + 1) * n])
      bc = self.loss_fn(actions, b.privileged_actions)
      loss = loss + bc
      totals["behavior"] += bc.item()
      if self.lambda_cmd > 0.0 and commands is not None:
        u = self.student.policy.policy.last_command
        l_cmd = command_loss(u, commands[start + k])
        loss = loss + self.lambda_cmd * l_cmd
        totals["command"] += l_cmd.item()
      done = b.dones.view(-1)
      self.student.reset(done)
      self.student.detach_hidden_state(done)
    return loss

  def save(self) -> dict:
    """rsl_rl's models and optimiser, plus beta and the mixing generator's state."""
    data = super().save()
    data["dagger_beta"] = self.beta
    data["dagger_generator"] = self._gen.get_state()
    data["dagger_replay_generator"] = self._replay_gen.get_state()
    return data

  def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
    if load_cfg is None and loaded_dict.get("teacher_state_dict") == {}:
      # A teacher without weights (the pilot): nothing of it to load, and rsl_rl
      # would take the empty dict for a missing one.
      load_cfg = {
        "student": True,
        "teacher": False,
        "optimizer": True,
        "iteration": True,
      }
    load_iteration = super().load(loaded_dict, load_cfg, strict)
    if "dagger_beta" in loaded_dict:
      self.beta = float(loaded_dict["dagger_beta"])
    if "dagger_generator" in loaded_dict:
      rng.restore_generator(self._gen, loaded_dict["dagger_generator"], "DAgger mixing")
    if "dagger_replay_generator" in loaded_dict:
      rng.restore_generator(
        self._replay_gen, loaded_dict["dagger_replay_generator"], "DAgger replay"
      )
    return load_iteration

  @staticmethod
  def construct_algorithm(obs, env, cfg: dict, device: str) -> StudentDistillation:
    """rsl_rl's ``Distillation.construct_algorithm`` with the student adapter and the
    nested storage (``cfg`` as ``student_distillation_cfg`` makes it)."""
    from rsl_rl.utils import resolve_callable, resolve_obs_groups

    alg_cfg = dict(cfg["algorithm"])
    alg_cfg.pop("class_name", None)
    cfg["obs_groups"] = resolve_obs_groups(
      obs, cfg["obs_groups"], ["student", "teacher"]
    )
    student_cfg, teacher_cfg = dict(cfg["student"]), dict(cfg["teacher"])
    student_cfg.pop("class_name", None)
    teacher_class = resolve_callable(teacher_cfg.pop("class_name"))
    if teacher_cfg.get("distribution_cfg") is not None:
      teacher_cfg["distribution_cfg"] = dict(teacher_cfg["distribution_cfg"])
    student = StudentModel(
      obs, cfg["obs_groups"], "student", env.num_actions, **student_cfg
    )
    teacher = teacher_class(
      obs, cfg["obs_groups"], "teacher", env.num_actions, **teacher_cfg
    )
    storage = NestedRolloutStorage(
      "distillation",
      env.num_envs,
      cfg["num_steps_per_env"],
      obs,
      [env.num_actions],
      device,
    )
    cfg["algorithm"]["rnd_cfg"] = None
    cfg["algorithm"]["symmetry_cfg"] = None
    alg_cfg.pop("rnd_cfg", None)
    alg_cfg.pop("symmetry_cfg", None)
    return StudentDistillation(
      student.to(device),
      teacher.to(device),
      storage,
      device=device,
      multi_gpu_cfg=cfg.get("multi_gpu"),
      **alg_cfg,
    )

  def _step(self, loss: torch.Tensor) -> None:
    self.optimizer.zero_grad()
    loss.backward()
    if self.is_multi_gpu:
      self.reduce_parameters()
    if self.max_grad_norm:
      nn.utils.clip_grad_norm_(self.student.parameters(), self.max_grad_norm)
    self.optimizer.step()
    self.student.detach_hidden_state()


def kept_features(
  out: StudentOutput, planned: bool, traversability: bool = True
) -> dict[str, torch.Tensor]:
  """What a roll-out step keeps for the update of a frozen perception, by name,
  each [B, ...]: F_bev ``bev`` and the Î_t logits ``traversability`` (only with
  ``traversability``: the roll-out decoded them); with ``planned`` (a frozen token
  projection and waypoint predictor too) the Î_t logits, the ``tokens`` and, for the
  variants with waypoints, the free-running ``waypoints`` q̂_k and ``latents`` x̂_k
  instead: everything before the part that learns."""
  trav = {"traversability": out.traversability_logits} if traversability else {}
  if not planned:
    return {"bev": out.bev, **trav}
  if out.tokens is None:
    raise RuntimeError("the student's roll-out step gave no tokens to keep")
  kept = {**trav, "tokens": out.tokens}
  if out.waypoints is not None:
    kept["waypoints"] = out.waypoints.waypoints
    kept["latents"] = out.waypoints.latents
  return kept


@dataclass
class _Rollout:
  """One roll-out as the update reads it: [T, B] observations, teacher actions,
  dones, the GRU state [B, H] it started from, and the features kept from it
  (``kept_features``, each [T, B, ...]; None: encode the clouds)."""

  observations: TensorDict
  privileged_actions: torch.Tensor
  dones: torch.Tensor
  hidden: torch.Tensor | None
  kept: dict[str, torch.Tensor] | None
  commands: torch.Tensor | None = None
  """[T, B, 3] the teacher's issued commands (L_cmd), None without."""

  @staticmethod
  def of(alg: StudentDistillation, copy: bool) -> _Rollout:
    """The roll-out in ``alg``'s storage (copied when it is kept for the replay:
    the storage and the kept features are overwritten by the next roll-out). A
    copy with kept features leaves the cloud out: the update never reads it (most
    of a step's bytes)."""
    st = alg.storage
    kept = alg._kept if alg.cache_perception else None
    hidden = alg.last_hidden_states[0]
    commands = alg._commands if alg.lambda_cmd > 0.0 else None
    if not copy:
      return _Rollout(
        st.observations, st.privileged_actions, st.dones, hidden, kept, commands
      )
    obs = st.observations
    if kept is not None:
      obs = obs.exclude((alg.student.group, "cloud"))
    return _Rollout(
      obs.clone(),
      st.privileged_actions.clone(),
      st.dones.clone(),
      None if hidden is None else hidden.detach().clone(),
      None if kept is None else {k: t.clone() for k, t in kept.items()},
      None if commands is None else commands.clone(),
    )

  @staticmethod
  def cat(rollouts: list[_Rollout]) -> _Rollout:
    """Roll-outs of the same length side by side, as one of their envs together
    (the GRU states of those without one are zeros)."""
    if len(rollouts) == 1:
      return rollouts[0]
    hidden = None
    known = [r.hidden for r in rollouts if r.hidden is not None]
    if known:
      size = known[0].shape[-1]
      hidden = torch.cat(
        [
          r.hidden
          if r.hidden is not None
          else known[0].new_zeros(r.dones.shape[1], size)
          for r in rollouts
        ]
      )
    kept = None
    if rollouts[0].kept is not None:
      kept = {
        k: torch.cat([r.kept[k] for r in rollouts], dim=1) for k in rollouts[0].kept
      }
    commands = None
    if all(r.commands is not None for r in rollouts):
      commands = torch.cat([r.commands for r in rollouts], dim=1)
    return _Rollout(
      torch.cat([r.observations for r in rollouts], dim=1),
      torch.cat([r.privileged_actions for r in rollouts], dim=1),
      torch.cat([r.dones for r in rollouts], dim=1),
      hidden,
      kept,
      commands,
    )

  def steps(self) -> list:
    """Per-step batches, as rsl_rl's storage generator gives them."""
    return [
      RolloutStorage.Batch(
        observations=self.observations[i],
        privileged_actions=self.privileged_actions[i],
        dones=self.dones[i],
      )
      for i in range(self.dones.shape[0])
    ]


def mixing_seed(seed: int, rank: int) -> int:
  """The seed of DAgger's mixing draws for a run seed and a process rank: distinct
  for every (seed, rank) pair of a multi-GPU run, reproducible across runs."""
  return (int(seed) * 1_000_003 + int(rank) * 7919) % (2**63 - 1)


def per_joint_imitation_error(
  student: torch.Tensor, teacher: torch.Tensor
) -> torch.Tensor:
  """[A] E(a_s - a_t)^2 / Var(a_t) per action dimension over steps and envs
  ([..., A]): which joints the student copies worst, each against its own spread
  (a hip's small steering swing counts as much as a knee's large one)."""
  a_t = teacher.reshape(-1, teacher.shape[-1])
  a_s = student.reshape(-1, student.shape[-1])
  spread = (a_t - a_t.mean(0)).square().mean(0)
  return (a_s - a_t).square().mean(0) / spread.clamp(min=1e-12)


def relative_imitation_error(student: torch.Tensor, teacher: torch.Tensor) -> float:
  """E||a_s - a_t||^2 / E||a_t - mean(a_t)||^2 over steps and envs ([..., A]):
  1.0 is as good as always predicting the teacher's mean action."""
  a_t = teacher.reshape(-1, teacher.shape[-1])
  a_s = student.reshape(-1, student.shape[-1])
  spread = (a_t - a_t.mean(0)).square().sum(-1).mean()
  return float((a_s - a_t).square().sum(-1).mean() / spread.clamp(min=1e-12))


COMMAND_AXES = ("v_x", "v_y", "w_z")
"""The axes of a velocity command (m/s, m/s, rad/s)."""


def command_imitation(student: torch.Tensor, teacher: torch.Tensor) -> dict:
  """How a prior head's latent commands u [..., 3] follow the pilot's issued ones
  c* [..., 3] over steps and envs: ``l_cmd`` = E||u - c*||^2 (L_cmd's value), and
  per axis (``COMMAND_AXES``) the means of u and c*, the RMS error and the Pearson
  correlation (None where either is constant)."""
  u = student.reshape(-1, 3).double()
  c = teacher.reshape(-1, 3).double()
  out: dict = {"l_cmd": float((u - c).square().sum(-1).mean())}
  for i, name in enumerate(COMMAND_AXES):
    du, dc = u[:, i] - u[:, i].mean(), c[:, i] - c[:, i].mean()
    den = float(du.square().sum().sqrt() * dc.square().sum().sqrt())
    out[name] = {
      "student_mean": float(u[:, i].mean()),
      "teacher_mean": float(c[:, i].mean()),
      "rms_error": float((u[:, i] - c[:, i]).square().mean().sqrt()),
      "correlation": float((du * dc).sum()) / den if den > 1e-12 else None,
    }
  return out


GOAL_DISTANCE_EDGES = (0.5, 1.0)
"""[m] The bands of ``command_imitation_by_distance``: under 0.5 m (the last step
before the 0.3 m success radius), 0.5-1 m (the pilot's docking walk) and beyond."""


def command_imitation_by_distance(
  student: torch.Tensor,
  teacher: torch.Tensor,
  distance: torch.Tensor,
  edges: tuple[float, ...] = GOAL_DISTANCE_EDGES,
) -> dict:
  """``command_imitation`` per band of the robot's distance to its goal.

  Args:
    student, teacher: [..., 3] latent and issued commands (as ``command_imitation``).
    distance: [...] the goal's distance at each of those steps [m].
    edges: increasing band edges [m]; bands [0, e_0), [e_0, e_1), ..., [e_-1, inf).

  Returns:
    ``{band: {"share": share of the steps, **command_imitation}}`` with bands
    named ``"0-0.5 m"``, ``"0.5-1 m"``, ``">1 m"``; a band without steps holds
    only its share (0).
  """
  if list(edges) != sorted(edges) or any(e <= 0 for e in edges):
    raise ValueError(f"edges must be positive and increasing, got {edges}")
  u = student.reshape(-1, 3)
  c = teacher.reshape(-1, 3)
  d = distance.reshape(-1)
  if d.numel() != u.shape[0]:
    raise ValueError(f"{d.numel()} distances for {u.shape[0]} commands")
  bounds = (0.0, *edges, float("inf"))
  out: dict = {}
  for lo, hi in zip(bounds[:-1], bounds[1:], strict=True):
    name = f">{lo:g} m" if hi == float("inf") else f"{lo:g}-{hi:g} m"
    mask = (d >= lo) & (d < hi)
    share = float(mask.double().mean()) if d.numel() else 0.0
    out[name] = {"share": share}
    if bool(mask.any()):
      out[name].update(command_imitation(u[mask], c[mask]))
  return out
