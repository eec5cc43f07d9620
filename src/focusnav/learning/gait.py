"""The student's gait first: its GRU and head learn to walk by DAgger, blind, before
the full distillation teaches them to use the map.

Every student variant ends in the same ``GruPolicy`` over ``[m_h, S_p, c_t]``
(``focusnav.models.policy``). Walking is most of what the teacher's actions say, and
learning it needs many env-steps and many gradient steps; neither the student's
sensors nor its perception are needed for it. So the warm start runs the GRU and head
alone with ``m_h = 0`` (``gait_input``) in the student task without its sensors, where
an env-step costs a fifth of a sensing one, and the update, a GRU over a few thousand
samples, costs milliseconds, so it can pass many times over DAgger's aggregated data:

- roll-out: each env executes the teacher's action with probability beta, else the
  GRU's (the mixing of ``StudentDistillation``); inputs, teacher actions, dones and
  the GRU state at the roll-out's start are kept;
- update: ``epochs`` gradient steps, each over the newest roll-out and
  ``rollouts_per_batch - 1`` drawn from the latest ``replay_rollouts``, the GRU
  run from each roll-out's stored start state through all its steps
  (backpropagation through the roll-out, state zeroed on done), loss
  MSE(a_student, a_teacher) (L_bc of eq. 15); beta is then multiplied by
  ``beta_decay``.

``hand_over`` puts the result into a ``StudentPolicy``: the GRU's input weights of
S_p and c_t and its head are copied, and those of m_h set to zero, so the student
starts as exactly the blind walker (any m_h) and the full distillation learns from
there how the map should change its steps.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import torch

from focusnav.learning import rng
from focusnav.learning.optim import param_groups
from focusnav.models.policy import GruPolicy, action_policy
from focusnav.models.prior_head import PriorHeadPolicy, command_loss


@dataclass
class GaitCfg:
  """What ``focusnav gait`` sets (the DAgger schedule and the update)."""

  iterations: int = 300
  num_steps_per_env: int = 24
  """Env steps per roll-out (and per backpropagation window)."""
  beta_start: float = 1.0
  """Probability that an env executes the teacher's action in the first roll-out."""
  beta_decay: float = 0.99
  """beta is multiplied by this after every update."""
  learning_rate: float = 1e-3
  epochs: int = 16
  """Gradient steps per update."""
  replay_rollouts: int = 128
  """Roll-outs kept for the update (DAgger's aggregated data, bounded)."""
  rollouts_per_batch: int = 4
  """Roll-outs per gradient step: the newest and this many minus one drawn at
  random from the replay."""
  max_grad_norm: float = 1.0
  head_lr: float = 0.0
  """Learning rate of a prior head's network (``--head prior``); 0 holds it fixed:
  the gait is then the prior's and only the GRU and the latent command learn."""
  lambda_cmd: float = 0.0
  """Weight of L_cmd, the latent command against the pilot's issued one (a prior
  head only; beyond the paper, 0 by default)."""
  seed: int = 0

  def __post_init__(self) -> None:
    if not 0.0 <= self.beta_start <= 1.0:
      raise ValueError(f"beta_start must be in [0, 1], got {self.beta_start}")
    if not 0.0 < self.beta_decay <= 1.0:
      raise ValueError(f"beta_decay must be in (0, 1], got {self.beta_decay}")
    if self.head_lr < 0.0 or self.lambda_cmd < 0.0:
      raise ValueError("head_lr and lambda_cmd must be >= 0")
    for name in ("iterations", "num_steps_per_env", "epochs", "replay_rollouts"):
      if getattr(self, name) < 1:
        raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
    if not 1 <= self.rollouts_per_batch <= self.replay_rollouts:
      raise ValueError(
        f"rollouts_per_batch must be in [1, replay_rollouts], got "
        f"{self.rollouts_per_batch}"
      )


def gait_input(
  proprio: torch.Tensor, command: torch.Tensor, map_dim: int
) -> torch.Tensor:
  """The GRU's input with no map: [B, map_dim + P + C] = [0, S_p, c_t].

  Args:
    proprio: [B, P] S_p.
    command: [B, C] c_t.
    map_dim: Width of m_h (``StudentModelCfg.d_model``).
  """
  zeros = proprio.new_zeros(proprio.shape[0], map_dim)
  return torch.cat([zeros, proprio, command], dim=-1)


def gait_policy(model_cfg) -> GruPolicy | PriorHeadPolicy:
  """The GRU and head of a ``StudentPolicy`` of ``model_cfg`` (same sizes, same
  head kind: ``focusnav.models.policy.action_policy``)."""
  return action_policy(model_cfg)


@torch.no_grad()
def hand_over(student, gait: GruPolicy | PriorHeadPolicy, map_dim: int) -> None:
  """Copy ``gait`` into ``student.policy`` (a ``StudentPolicy``'s ``GruPolicy`` or
  ``PriorHeadPolicy``, the same kind) with the input weights of m_h (the first
  ``map_dim`` columns) set to zero.

  Raises:
    ValueError: The gait's head is not the student's kind.
  """
  target = student.policy
  if type(target) is not type(gait):
    raise ValueError(
      f"the gait has a {type(gait).__name__}, the student a "
      f"{type(target).__name__}: use the same --head for both"
    )
  target.load_state_dict(gait.state_dict())
  target.cell.weight_ih[:, :map_dim] = 0.0
  target.state = None


@dataclass
class GaitRollout:
  """One roll-out of B envs over T steps."""

  inputs: torch.Tensor
  """[T, B, I] the GRU's inputs (``gait_input``)."""
  targets: torch.Tensor
  """[T, B, A] the teacher's actions."""
  dones: torch.Tensor
  """[T, B] 1.0 where the episode ended after the step."""
  hidden: torch.Tensor
  """[B, H] the GRU state before the first step."""
  commands: torch.Tensor | None = None
  """[T, B, 3] the pilot's issued commands (for L_cmd; None without)."""


def run_rollout(
  policy: GruPolicy | PriorHeadPolicy, rollout: GaitRollout
) -> tuple[torch.Tensor, torch.Tensor | None]:
  """The policy's actions [T, B, A] along a stored roll-out, from its start state,
  the state zeroed after each done (with gradients), and a prior head's latent
  commands [T, B, 3] (None for an MLP head)."""
  h = rollout.hidden
  out, cmds = [], []
  for t in range(rollout.inputs.shape[0]):
    a, h = policy(rollout.inputs[t], h)
    out.append(a)
    if isinstance(policy, PriorHeadPolicy):
      cmds.append(policy.last_command)
    h = h * (1.0 - rollout.dones[t]).unsqueeze(-1)
  return torch.stack(out), (torch.stack(cmds) if cmds else None)


class GaitLearner:
  """DAgger of ``policy`` on a teacher, a roll-out at a time (module docstring).

  Per step: ``act`` (mix and record), then ``step_done`` with the env's dones;
  after ``num_steps_per_env`` steps, ``update``.
  """

  def __init__(self, policy: GruPolicy, cfg: GaitCfg, num_envs: int) -> None:
    self.policy = policy
    self.cfg = cfg
    self.num_envs = num_envs
    self.optimizer = torch.optim.Adam(
      param_groups(policy, cfg.learning_rate, cfg.head_lr), lr=cfg.learning_rate
    )
    self.beta = cfg.beta_start
    self.iteration = 0
    """Updates done."""
    self.replay: deque[GaitRollout] = deque(maxlen=cfg.replay_rollouts)
    self._gen = torch.Generator().manual_seed(cfg.seed)
    self.hidden = torch.zeros(num_envs, policy.hidden_size)
    """[B, H] the GRU state of the ongoing roll-out."""
    self._start = self.hidden.clone()
    self._inputs: list[torch.Tensor] = []
    self._targets: list[torch.Tensor] = []
    self._dones: list[torch.Tensor] = []
    self._commands: list[torch.Tensor] = []

  @torch.no_grad()
  def act(
    self,
    inputs: torch.Tensor,
    teacher: torch.Tensor,
    command: torch.Tensor | None = None,
  ) -> torch.Tensor:
    """The executed actions [B, A]: the teacher's ([B, A]) with probability beta per
    env, else the GRU's on ``inputs`` [B, I]. ``command`` [B, 3]: the pilot's
    issued command, kept for L_cmd (needed when ``lambda_cmd`` > 0)."""
    if self.cfg.lambda_cmd > 0.0:
      if command is None:
        raise ValueError("lambda_cmd > 0 needs the teacher's command at every step")
      if not isinstance(self.policy, PriorHeadPolicy):
        raise ValueError("L_cmd needs a prior head (--head prior)")
      self._commands.append(command.detach().clone())
    student, self.hidden = self.policy(inputs, self.hidden)
    self._inputs.append(inputs.clone())
    self._targets.append(teacher.clone())
    pick = torch.rand(self.num_envs, 1, generator=self._gen)
    return torch.where(pick < self.beta, teacher, student)

  def step_done(self, dones: torch.Tensor) -> None:
    """Record the step's dones [B] and zero the GRU state of those envs."""
    d = dones.float().reshape(-1)
    self._dones.append(d)
    self.hidden = self.hidden * (1.0 - d).unsqueeze(-1)

  def update(self) -> dict[str, float]:
    """Close the roll-out, take ``epochs`` gradient steps; returns the last step's
    ``loss`` (MSE) and ``relative`` (over the per-joint variance of the newest
    roll-out's teacher actions) and beta before its decay."""
    if not self._inputs:
      raise RuntimeError("update() before any act(): no roll-out to learn from")
    newest = GaitRollout(
      torch.stack(self._inputs),
      torch.stack(self._targets),
      torch.stack(self._dones),
      self._start,
      torch.stack(self._commands) if self._commands else None,
    )
    self.replay.append(newest)
    self._inputs, self._targets, self._dones, self._commands = [], [], [], []
    self._start = self.hidden.clone()
    for _ in range(self.cfg.epochs):
      picks = [newest] + [
        self.replay[int(torch.randint(len(self.replay), (), generator=self._gen))]
        for _ in range(self.cfg.rollouts_per_batch - 1)
      ]
      use_cmd = self.cfg.lambda_cmd > 0.0
      batch = GaitRollout(
        torch.cat([p.inputs for p in picks], dim=1),
        torch.cat([p.targets for p in picks], dim=1),
        torch.cat([p.dones for p in picks], dim=1),
        torch.cat([p.hidden for p in picks], dim=0),
        torch.cat([p.commands for p in picks], dim=1) if use_cmd else None,
      )
      actions, commands = run_rollout(self.policy, batch)
      bc = (actions - batch.targets).square().mean()
      l_cmd = command_loss(commands, batch.commands) if use_cmd else bc.new_zeros(())
      loss = bc + self.cfg.lambda_cmd * l_cmd
      self.optimizer.zero_grad()
      loss.backward()
      torch.nn.utils.clip_grad_norm_(self.policy.parameters(), self.cfg.max_grad_norm)
      self.optimizer.step()
    spread = newest.targets.reshape(-1, newest.targets.shape[-1]).var(0).mean()
    out = {
      "loss": float(bc.detach()),
      "relative": float(bc.detach() / spread.clamp(min=1e-12)),
      "command_loss": float(l_cmd.detach()),
      "beta": self.beta,
    }
    self.beta *= self.cfg.beta_decay
    self.iteration += 1
    return out

  def state_dict(self) -> dict:
    """The GRU, the optimiser, beta, the iteration and the draws' generator (not the
    replay: a resumed run starts with an empty one)."""
    return {
      "policy": self.policy.state_dict(),
      "optimizer": self.optimizer.state_dict(),
      "beta": self.beta,
      "iteration": self.iteration,
      "generator": self._gen.get_state(),
    }

  def load_state_dict(self, state: dict) -> None:
    self.policy.load_state_dict(state["policy"])
    self.optimizer.load_state_dict(state["optimizer"])
    self.beta = float(state["beta"])
    self.iteration = int(state["iteration"])
    rng.restore_generator(self._gen, state["generator"], "gait warm start")
