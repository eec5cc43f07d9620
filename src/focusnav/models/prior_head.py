"""An action head that is the locomotion prior: the GRU says where to walk, the
prior's network how.

``PriorHeadPolicy`` has ``GruPolicy``'s interface (one step ``forward(x, hidden)``,
the rollout ``state``, ``reset``) over the same input x = [m_h, S_p, c_t]:

    h_t   = GRU(x_t, h_{t-1})
    u_t   = lo + (hi - lo) (tanh(W h_t + b [+ z_steer(c_t)]) + 1) / 2
                                                             latent command (v_x, v_y, w_z)
    clock = the prior's phase rule on u_t (``advance_phase``: a 1 s gait period, the
            feet held at pi while |u_t| < 0.01)
    o_t   = the prior's 100-float observation from S_p's own terms (previous action,
            angular velocity, joint positions and velocities, gravity), u_t, clock
    a_t   = ACTION_SCALE x prior(o_t) / s                    env actions [29]

with [lo, hi] the command ranges the prior was trained on and s the env's per-joint
action scale (mjlab's joint-position action: target = default pose + s x a; the
prior's target is default pose + 0.25 x output, so the two default poses must be
the same: ``focusnav.locomotion.env_pilot.prior_action_scale`` checks it). The head
reads nothing but x.

With ``steer`` (beyond the paper), z_steer = atanh of ``steering_command``(c_t), a
proportional steering law towards the goal of c_t, is added before the bound: W
starts at 0.1 x its initialisation and b at zero, so the head first walks the
steering law's straight line, and the GRU learns the correction (where the map says
the way is not straight, where to slow down). The same law starts the oracle's
prior-head actor (``focusnav.learning.prior_head_ppo``).

The recurrent state is [h_t, phase - (0, pi), standing] ([B, gru_hidden + 3]), so
that zeros, which every caller resets a finished env's state to, are the prior's
own reset (phase (0, pi), walking). The clock carries no gradient.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn

from focusnav.models.prior_net import ACT_DIM, PriorNetwork
from focusnav.models.recurrent import zero_finished
from focusnav.prior_contract import (
  ACTION_CLIP,
  ACTION_SCALE,
  advance_phase,
  build_observation,
)

NOTICE = (
  "This model's action head holds weights derived from holosoma's G1 locomotion "
  "policy (holosoma-inference 0.1.3, Copyright Amazon.com, Inc. or its affiliates), "
  "licensed under the Apache License, Version 2.0; modified by training in FocusNav."
)
"""The attribution a checkpoint or an export with a prior head carries (Apache-2.0,
section 4: derived works keep the notice; the project's NOTICE file says the same)."""
CLOCK_DIM = 3
"""Entries of the recurrent state after the GRU's: phase - (0, pi) [2], standing [1]."""
PROPRIO_LAYOUT = (
  ("base_ang_vel", 3),
  ("projected_gravity", 3),
  ("joint_pos", 29),
  ("joint_vel", 29),
  ("actions", 29),
)
"""S_p as the head reads it (``focusnav.tasks.nav.env_cfgs.PROPRIO_TERMS``): IMU
angular velocity [rad/s], projected gravity, joint positions minus the default pose
(encoder reading) [rad], joint velocities [rad/s], the previous env action."""
PROPRIO_DIM = sum(n for _, n in PROPRIO_LAYOUT)
COMMAND_RANGE = ((-1.0, 1.0), (-1.0, 1.0), (-1.0, 1.0))
"""[lo, hi] of (v_x [m/s], v_y [m/s], w_z [rad/s]): the ranges both G1 priors were
trained on (their ONNX metadata's ``command_ranges``)."""
_PHASE0 = (0.0, math.pi)


class PriorHeadPolicy(nn.Module):
  """GRU, latent command and the prior's network (module docstring).

  Args:
    input_dim: Width of x = [m_h, S_p, c_t].
    hidden: GRU width.
    proprio_start: Where S_p starts in x (the width of m_h).
    action_scale: [29] the env's joint-position action scale s.
    network: The prior's network (``PriorNetwork``; its weights are the prior's
      when it comes from ``load_prior_network``).
    command_range: [lo, hi] per command axis.
    steer: Add the steering law's command on c_t (the 4 entries after S_p) before
      the bound (module docstring).
    steer_dock: The steering law's ``dock_radius`` [m] (0: the proportional law to
      the goal).
  """

  def __init__(
    self,
    input_dim: int,
    hidden: int,
    proprio_start: int,
    action_scale: Sequence[float],
    network: PriorNetwork,
    command_range: Sequence[tuple[float, float]] = COMMAND_RANGE,
    steer: bool = False,
    steer_dock: float = 0.0,
  ) -> None:
    super().__init__()
    if len(action_scale) != ACT_DIM:
      raise ValueError(
        f"the prior head needs the env's action scale of {ACT_DIM} joints, got "
        f"{len(action_scale)}"
      )
    if proprio_start + PROPRIO_DIM > input_dim:
      raise ValueError(
        f"an input of {input_dim} has no S_p of {PROPRIO_DIM} after {proprio_start}"
      )
    self.command_start = proprio_start + PROPRIO_DIM
    """Where c_t = (p_x, p_y, e_yaw, t_remaining) starts in x (after S_p)."""
    if steer and self.command_start + 4 > input_dim:
      raise ValueError(
        f"the steering law reads c_t [4] after S_p; an input of {input_dim} has none"
      )
    if steer_dock < 0.0 or (steer_dock > 0.0 and not steer):
      raise ValueError(f"steer_dock {steer_dock} needs steer and must be >= 0")
    self.steer = steer
    self.steer_dock = steer_dock
    """[m] The steering law docks within this distance of the goal (0: never)."""
    self.cell = nn.GRUCell(input_dim, hidden)
    self.command = nn.Linear(hidden, 3)
    """h_t -> the latent command before its bound."""
    with torch.no_grad():  # starts near a zero command (standing still)
      self.command.weight.mul_(0.1)
      self.command.bias.zero_()
    self.prior = network
    self.gru_hidden = hidden
    self.hidden_size = hidden + CLOCK_DIM
    self.proprio_start = proprio_start
    rng = torch.tensor(command_range, dtype=torch.float32)
    self.register_buffer("command_lo", rng[:, 0].clone())
    self.register_buffer("command_hi", rng[:, 1].clone())
    self.register_buffer(
      "action_scale", torch.tensor(list(action_scale), dtype=torch.float32)
    )
    self.register_buffer("phase0", torch.tensor(_PHASE0))
    self.state: torch.Tensor | None = None
    """[B, hidden_size] recurrent state of the ongoing rollout."""
    self.last_command: torch.Tensor | None = None
    """[B, 3] u_t of the last ``forward`` (with its gradient: L_cmd reads it)."""

  def latent_command(
    self, h: torch.Tensor, x: torch.Tensor | None = None
  ) -> torch.Tensor:
    """u_t [B, 3] from the GRU output h [B, H] (and, with ``steer``, the steering
    law on the c_t of x [B, I]), inside the prior's command ranges."""
    pre = self.command(h)
    if self.steer:
      if x is None:
        raise ValueError("a steering head's latent command needs the input x (c_t)")
      c = x[:, self.command_start : self.command_start + 4]
      base = steering_command(c, dock_radius=self.steer_dock)
      pre = pre + unbound_command(base, self.command_lo, self.command_hi)
    return bounded_command(pre, self.command_lo, self.command_hi)

  def split_proprio(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
    """S_p's terms (``PROPRIO_LAYOUT``) out of x [B, I]."""
    out, i = {}, self.proprio_start
    for name, n in PROPRIO_LAYOUT:
      out[name] = x[:, i : i + n]
      i += n
    return out

  def forward(
    self,
    x: torch.Tensor,
    hidden: torch.Tensor | None,
    command: torch.Tensor | None = None,
  ) -> tuple[torch.Tensor, torch.Tensor]:
    """x [B, I], hidden [B, H + 3] (None = zeros) -> actions [B, 29], hidden.

    Args:
      command: [B, 3] drive the prior with this command instead of u_t (tests:
        the head then equals ``LocoPrior``).
    """
    if hidden is None:
      hidden = x.new_zeros(x.shape[0], self.hidden_size)
    h = self.cell(x, hidden[:, : self.gru_hidden])
    clock = hidden[:, self.gru_hidden :].detach()
    u = self.latent_command(h, x) if command is None else command
    self.last_command = u
    actions, clock = drive_prior(
      self.prior, self.action_scale, self.split_proprio(x), u, clock
    )
    return actions, torch.cat([h, clock.to(h.dtype)], dim=-1)

  def reset(self, dones: torch.Tensor | None = None) -> None:
    """Zero the rollout state (GRU and clock) of finished envs, all if None."""
    self.state = zero_finished(self.state, dones)


def bounded_command(
  pre: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor
) -> torch.Tensor:
  """u = lo + (hi - lo) (tanh(pre) + 1) / 2: a command [B, 3] inside [lo, hi]."""
  return lo + (hi - lo) * (torch.tanh(pre) + 1.0) * 0.5


STEER_SPEED = 0.6
"""[m/s] The steering law's walking speed (inside the prior's range and the
protocol's 0.4-0.6 m/s budget speeds)."""
STEER_GAIN = 1.0
"""[1/s] The steering law's yaw rate per radian of heading error."""
STEER_MAX_TURN = 0.8
"""[rad/s] The steering law's largest yaw rate."""


DOCK_SPEED = 0.55
"""[m/s] The docking law's walking speed (what the robot does; the pilot's
``PilotCfg.dock_speed``)."""
DOCK_TRACKING = (0.7, 0.8, 0.5)
"""How much of a forward, backward and lateral command the prior walks (the pilot's
``PilotCfg.tracking`` and ``backward_tracking``): the docking law divides by them."""
DOCK_MAX_FORWARD = 1.0
"""[m/s] Largest |v_x| command of the docking law (the pilot's ``max_speed``)."""
DOCK_MAX_LATERAL = 0.5
"""[m/s] Largest |v_y| command of the docking law (the pilot's ``walk_lateral``)."""
DOCK_MAX_TURN = 0.8
"""[rad/s] Largest yaw rate of the docking law (the pilot's ``dock_yaw``)."""
DOCK_TURN_COUPLING = 0.5
"""|w_z| <= 1 - coupling x v_x / DOCK_MAX_FORWARD (the pilot's
``turn_speed_coupling``)."""


def docking_command(command: torch.Tensor) -> torch.Tensor:
  """The pilot's docking walk from c_t (``focusnav.locomotion.pilot.dock_command``
  on the goal's bearing): straight at the goal, forward, backward and sideways at
  once, turning towards it. With e = e_yaw (the goal's bearing in the yaw frame):

      c_x = DOCK_SPEED cos e / (0.7 if cos e >= 0 else 0.8),  c_y = DOCK_SPEED sin e / 0.5
      (c_x, c_y) scaled down together to |c_x| <= 1, |c_y| <= 0.5
      w_z = clip(e, +-min(DOCK_MAX_TURN, 1 - 0.5 max(c_x, 0)))

  Args:
    command: [B, 4] c_t = (p_x, p_y, e_yaw, t_remaining), yaw frame (m, rad, s).

  Returns:
    [B, 3] (v_x, v_y, w_z) commands.
  """
  e = command[:, 2]
  ux, uy = e.cos(), e.sin()
  fwd = torch.where(
    ux >= 0,
    torch.full_like(ux, DOCK_TRACKING[0]),
    torch.full_like(ux, DOCK_TRACKING[1]),
  )
  cx = DOCK_SPEED * ux / fwd
  cy = DOCK_SPEED * uy / DOCK_TRACKING[2]
  scale = torch.minimum(
    DOCK_MAX_FORWARD / cx.abs().clamp(min=1e-9),
    DOCK_MAX_LATERAL / cy.abs().clamp(min=1e-9),
  ).clamp(max=1.0)
  cx, cy = cx * scale, cy * scale
  limit = (1.0 - DOCK_TURN_COUPLING * cx.clamp(min=0.0) / DOCK_MAX_FORWARD).clamp(
    max=DOCK_MAX_TURN
  )
  w = torch.maximum(torch.minimum(e, limit), -limit)
  return torch.stack([cx, cy, w], dim=-1)


def steering_command(
  command: torch.Tensor, success_radius: float = 0.3, dock_radius: float = 0.0
) -> torch.Tensor:
  """A proportional steering law from c_t: the base command [B, 3] the actor's
  learned command is added to (beyond the paper).

      w_z = clip(STEER_GAIN e_yaw, +-STEER_MAX_TURN)
      v_x = STEER_SPEED max(cos e_yaw, 0) min(|p_xy| / 0.5 m, 1)
      v_y = 0;  all zero within ``success_radius`` of the goal

  Within ``dock_radius`` of the goal (0: nowhere) it is ``docking_command``
  instead, the pilot's docking walk: a goal beside or behind the robot is walked to
  sideways or backward, not circled.

  Args:
    command: [B, 4] c_t = (p_x, p_y, e_yaw, t_remaining), yaw frame (m, rad, s).
    success_radius: Stand within this distance of the goal [m].
    dock_radius: Dock within this distance of the goal [m].
  """
  dist = command[:, :2].norm(dim=-1)
  e_yaw = command[:, 2]
  w = (STEER_GAIN * e_yaw).clamp(-STEER_MAX_TURN, STEER_MAX_TURN)
  v = STEER_SPEED * e_yaw.cos().clamp(min=0.0) * (dist / 0.5).clamp(max=1.0)
  out = torch.stack([v, torch.zeros_like(v), w], dim=-1)
  if dock_radius > 0.0:
    out = torch.where((dist < dock_radius)[:, None], docking_command(command), out)
  return torch.where((dist < success_radius)[:, None], torch.zeros_like(out), out)


def unbound_command(
  u: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor
) -> torch.Tensor:
  """The inverse of ``bounded_command``: z with bound(z) = u, u clipped to 95 % of
  [lo, hi]'s half width around its middle first (a finite z)."""
  unit = (2.0 * (u - lo) / (hi - lo) - 1.0).clamp(-0.95, 0.95)
  # atanh, written out: the ONNX exporter has no aten::atanh
  return 0.5 * torch.log((1.0 + unit) / (1.0 - unit))


def drive_prior(
  prior: nn.Module,
  action_scale: torch.Tensor,
  proprio: dict[str, torch.Tensor],
  command: torch.Tensor,
  clock: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
  """One step of the prior driven by ``command``: (env actions [B, 29], clock).

  Args:
    prior: The prior's network (``PriorNetwork``).
    action_scale: [29] the env's joint-position action scale s.
    proprio: S_p's terms (``PROPRIO_LAYOUT``'s names), each [B, n].
    command: [B, 3] (v_x, v_y, w_z) the prior is told.
    clock: [B, 3] the clock before the step: phase - (0, pi), standing (zeros:
      the prior's reset). No gradient flows through it.

  Returns:
    actions = ACTION_SCALE x prior(o_t) / s and the clock after the step.
  """
  clock = clock.detach()
  phase0 = clock.new_tensor(_PHASE0)
  last_raw = (proprio["actions"] * action_scale / ACTION_SCALE).clamp(
    -ACTION_CLIP, ACTION_CLIP
  )
  phase, standing = advance_phase(
    clock[:, :2] + phase0, clock[:, 2] > 0.5, command.detach()
  )
  obs = build_observation(
    last_raw,
    proprio["base_ang_vel"],
    command,
    phase,
    proprio["joint_pos"],
    proprio["joint_vel"],
    proprio["projected_gravity"],
  )
  raw = prior(obs).clamp(-ACTION_CLIP, ACTION_CLIP)
  actions = raw * ACTION_SCALE / action_scale
  return actions, torch.cat([phase - phase0, standing.to(phase.dtype)[:, None]], dim=-1)


def command_loss(command: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
  """L_cmd = mean over the batch of ||u_t - c*_t||², the latent command u_t [B, 3]
  against the command the pilot issued c*_t [B, 3] (beyond the paper)."""
  return (command - target).square().sum(dim=-1).mean()
