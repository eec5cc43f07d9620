"""The student policy (paper Fig. 4) and its baselines behind one interface.

    points, mask, source ─> BEVEncoder ─> F_bev ─┬─> TraversabilityDecoder ─> Î_t
                                                 └─> BEV patches (tokens, centres)
    focusnav / wgsca_only: WaypointPredictor(tokens, S_p, g_n) ─> x̂_k, q̂_k
                           WGSCA(x̂_k, q̂_k, tokens) ─> m_k;  SASG(S_p) ─> g (1 for
                           wgsca_only);  m^h = m_1 + g Σ_{k≥2} m_k
    pgca:                  Attn(query(S_p), tokens) ─> m^h
    gallant:               flatten(tokens) ─> m^h
    all:                   GRU([m^h, S_p, c_t]) ─> actions (29 joint targets), by
                           an MLP head or the locomotion prior (``cfg.head``)

The command c_t enters the GRU in every variant (the baselines have no other route
to the goal); g_n = c_t[:, :2] also starts the waypoint decoder.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import nn

from focusnav.cloud_layout import unpack_cloud
from focusnav.models.attention import (
  MetricPositionEmbedding,
  ProprioceptionGuidedCrossAttention,
  WaypointGuidedCrossAttention,
)
from focusnav.models.bev_encoder import (
  CONV3D_GEOMETRY,
  BEVEncoder,
  TraversabilityDecoder,
  traversability_loss,
)
from focusnav.models.config import StudentModelCfg
from focusnav.models.gating import StabilityAwareGate, gate_loss, hybrid_map_embedding
from focusnav.models.prior_head import PriorHeadPolicy
from focusnav.models.recurrent import zero_finished
from focusnav.models.waypoint_predictor import (
  WaypointPrediction,
  WaypointPredictor,
  waypoint_loss,
)


@dataclass
class StudentInput:
  points: torch.Tensor | None
  """[B, P, 3] fused cloud P_LC, yaw-aligned robot frame, z relative to the base [m]
  (None only for samples whose perception was kept: ``StudentPolicy.encode``)."""
  mask: torch.Tensor | None
  """[B, P] bool, True for real points."""
  source: torch.Tensor | None
  """[B, P] 0 = LiDAR, 1 = depth camera."""
  proprio: torch.Tensor
  """[B, S] proprioception S_p."""
  command: torch.Tensor
  """[B, 4] c_t = [p_x, p_y, e_yaw, t_remaining] (goal in the yaw frame [m], [rad], [s])."""

  @classmethod
  def from_observation(
    cls, student: dict[str, torch.Tensor], proprio_terms: tuple[str, ...]
  ) -> StudentInput:
    """Split the student task's ``student`` observation group.

    Args:
      student: Term name -> tensor; ``cloud`` is [B, P, 5] (``focusnav.cloud_layout``),
        absent only where the samples' perception was kept (the cloud fields are
        then None).
      proprio_terms: The S_p terms in order (``focusnav.tasks.nav.env_cfgs.PROPRIO_TERMS``).
    """
    points = mask = source = None
    if "cloud" in student:
      points, mask, source = unpack_cloud(student["cloud"])
    return cls(
      points=points,
      mask=mask,
      source=source,
      proprio=torch.cat([student[k] for k in proprio_terms], dim=-1),
      command=student["command"],
    )


@dataclass
class StudentOutput:
  actions: torch.Tensor
  """[B, A] joint position targets (mjlab's action scaling)."""
  hidden: torch.Tensor
  """[B, H] GRU state after this step."""
  traversability_logits: torch.Tensor
  """[B, H_t, W_t] logits of Î_t on the privileged map's grid."""
  waypoints: WaypointPrediction | None
  """q̂_k, x̂_k decoded free-running from g_n (focusnav, wgsca_only): what WGSCA, the
  gate and the GRU read, in a roll-out and in an update alike."""
  gate: torch.Tensor | None
  """[B] g (focusnav; exactly 0 or 1)."""
  gate_logits: torch.Tensor | None
  """[B, 2] V^g (focusnav)."""
  attention: torch.Tensor | None
  """[B, Q, T] attention over BEV patches (Q = N for WGSCA, 1 for PGCA)."""
  waypoints_forced: WaypointPrediction | None = None
  """The decoder teacher-forced on the ground-truth q_k (only when ``forward`` is
  given them): the input of L_p (eq. 9) and of nothing else."""
  bev: torch.Tensor | None = None
  """[B, C, H, W] F_bev of this step (what ``perceive`` gave: a frozen perception's
  features can be kept from the roll-out for the update)."""
  tokens: torch.Tensor | None = None
  """[B, T, d] the BEV patches' tokens of this step (a frozen token projection's
  can be kept from the roll-out for the update, with the waypoints)."""


@dataclass
class PlannedFeatures:
  """What a frozen token projection and waypoint predictor gave for some samples in
  a roll-out, kept for the update: everything before WGSCA (or PGCA, or the
  flattening), so that the update runs none of it again."""

  tokens: torch.Tensor
  """[B, T, d] BEV patch tokens."""
  waypoints: WaypointPrediction | None
  """The free-running q̂_k, x̂_k (focusnav, wgsca_only; None for the others)."""


@dataclass
class AuxiliaryLosses:
  traversability: torch.Tensor
  """L_t (eq. 7)."""
  waypoints: torch.Tensor
  """L_p (eq. 9); 0 for variants without waypoints."""
  gate: torch.Tensor
  """L_g (eq. 14); 0 for variants without the gate."""
  total: torch.Tensor
  """lambda_1 L_t + lambda_2 L_p + lambda_3 L_g (eq. 15 without L_bc)."""


class GruPolicy(nn.Module):
  """One GRU step and an MLP head; keeps the rollout state for ``act`` / ``reset``."""

  def __init__(self, input_dim: int, hidden: int, num_actions: int) -> None:
    super().__init__()
    self.cell = nn.GRUCell(input_dim, hidden)
    self.head = nn.Sequential(
      nn.Linear(hidden, hidden), nn.ELU(), nn.Linear(hidden, num_actions)
    )
    self.hidden_size = hidden
    self.state: torch.Tensor | None = None
    """[B, H] hidden state of the ongoing rollout."""

  def forward(
    self, x: torch.Tensor, hidden: torch.Tensor | None
  ) -> tuple[torch.Tensor, torch.Tensor]:
    """x [B, I], hidden [B, H] (None = zeros) -> actions [B, A], hidden [B, H]."""
    if hidden is None:
      hidden = x.new_zeros(x.shape[0], self.hidden_size)
    h = self.cell(x, hidden)
    return self.head(h), h

  def reset(self, dones: torch.Tensor | None = None) -> None:
    """Zero the rollout state of finished envs (``dones`` [B] bool), all if None."""
    self.state = zero_finished(self.state, dones)


def action_policy(cfg: StudentModelCfg) -> GruPolicy | PriorHeadPolicy:
  """The GRU and action head over [m_h, S_p, c_t] that ``cfg.head`` names: a
  ``GruPolicy`` (``mlp``) or a ``PriorHeadPolicy`` whose network holds the installed
  prior's weights (``prior``; needs ``cfg.action_scale``).

  Raises:
    ValueError: A ``prior`` head without the env's action scale, or with S_p or
      actions of other sizes than the prior's.
  """
  width = cfg.d_model + cfg.proprio_dim + cfg.command_dim
  if cfg.head == "mlp":
    return GruPolicy(width, cfg.gru_hidden, cfg.num_actions)
  from focusnav.models.prior_head import PROPRIO_DIM
  from focusnav.models.prior_net import PriorNetwork
  from focusnav.prior_contract import locate_prior

  if cfg.action_scale is None:
    raise ValueError(
      "the prior head needs the env's action scale (StudentModelCfg.action_scale; "
      "the workflows take it from the env)"
    )
  if cfg.proprio_dim != PROPRIO_DIM or cfg.num_actions != 29:
    raise ValueError(
      f"the prior head reads an S_p of {PROPRIO_DIM} and drives 29 joints; this "
      f"student has {cfg.proprio_dim} and {cfg.num_actions}"
    )
  network = PriorNetwork.from_onnx(locate_prior(cfg.prior), cfg.prior)
  return PriorHeadPolicy(
    width,
    cfg.gru_hidden,
    cfg.d_model,
    cfg.action_scale,
    network,
    steer=cfg.steer,
    steer_dock=cfg.steer_dock,
  )


class StudentPolicy(nn.Module):
  """FocusNav student or one of its baselines, chosen by ``cfg.method``."""

  def __init__(self, cfg: StudentModelCfg) -> None:
    super().__init__()
    self.cfg = cfg
    d = cfg.d_model
    self.bev = BEVEncoder(cfg)
    self.traversability = TraversabilityDecoder(cfg)
    self.patch_embed = nn.Linear(cfg.bev_channels * cfg.patch**2, d)
    self.pe = MetricPositionEmbedding(d, cfg.pe_wavelengths)
    self.register_buffer("centres", patch_centres(cfg), persistent=False)
    self.waypoint_predictor = (
      WaypointPredictor(cfg, self.pe) if cfg.uses_waypoints else None
    )
    self.wgsca = (
      WaypointGuidedCrossAttention(cfg, self.pe) if cfg.uses_waypoints else None
    )
    self.gate = StabilityAwareGate(cfg) if cfg.uses_gate else None
    self.pgca = (
      ProprioceptionGuidedCrossAttention(cfg, self.pe) if cfg.method == "pgca" else None
    )
    num_tokens = cfg.patch_grid[0] * cfg.patch_grid[1]
    self.flatten = (
      nn.Sequential(nn.Linear(d, 4), nn.Flatten(), nn.Linear(4 * num_tokens, d))
      if cfg.method == "gallant"
      else None
    )
    self.policy = action_policy(cfg)

  def tokens(self, bev: torch.Tensor) -> torch.Tensor:
    """F_bev [B, C, H, W] -> flattened BEV patches [B, T, d], row-major (x, then y)."""
    b, c, h, w = bev.shape
    p = self.cfg.patch
    x = bev.reshape(b, c, h // p, p, w // p, p).permute(0, 2, 4, 1, 3, 5)
    return self.patch_embed(x.reshape(b, (h // p) * (w // p), c * p * p))

  def forward(
    self,
    inp: StudentInput,
    hidden: torch.Tensor | None = None,
    teacher_waypoints: torch.Tensor | None = None,
    sample_gate: bool | None = None,
    traversability_rows: Sequence[int] | None = None,
  ) -> StudentOutput:
    """One student step.

    The action path (WGSCA, the gate, the GRU) always reads the free-running
    decoder, as in a roll-out: ground-truth waypoints are privileged (planned
    through occluded cells and around moving obstacles) and must not reach it.

    Args:
      inp: Observation of this step.
      hidden: [B, H] GRU state (None = zeros).
      teacher_waypoints: [B, N, 2] ground-truth waypoints (index 0 = q_1): adds a
        second, teacher-forced decoding (``waypoints_forced``) for L_p only.
      sample_gate: Sample the Gumbel gate (True) or threshold it (False); None
        follows the module's train / eval mode.
      traversability_rows: Decode Î_t only for these samples (``perceive``); the
        actions do not read Î_t. None: all of them.
    """
    x, out = self.encode(
      inp, teacher_waypoints, sample_gate, traversability_rows=traversability_rows
    )
    out.actions, out.hidden = self.policy(x, hidden)
    return out

  def perceive(
    self, inp: StudentInput, rows: Sequence[int] | None = None
  ) -> tuple[torch.Tensor, torch.Tensor]:
    """The perception of a step: (F_bev [B, C, H, W], Î_t logits [B, H_t, W_t]),
    the BEV encoder and the traversability decoder (eq. 6-7's inputs).

    Args:
      rows: Decode Î_t only for these samples (an evaluation's recorded envs); the
        other rows of the logits are NaN. None: all of them. The decoder works on
        each sample alone, so a row is the same either way.
    """
    if inp.points is None:
      raise ValueError("no cloud in this input: its perception must be given")
    bev, fine = self.bev.features(inp.points, inp.mask, inp.source)
    if rows is None:
      return bev, self.traversability(bev, fine)
    b, _, h, w = bev.shape
    logits = bev.new_full((b, 2 * h, 2 * w), float("nan"))
    if len(rows):
      idx = torch.as_tensor(list(rows), dtype=torch.long, device=bev.device)
      logits[idx] = self.traversability(bev[idx], None if fine is None else fine[idx])
    return bev, logits

  def encode(
    self,
    inp: StudentInput,
    teacher_waypoints: torch.Tensor | None = None,
    sample_gate: bool | None = None,
    perception: tuple[torch.Tensor | None, torch.Tensor] | None = None,
    planned: PlannedFeatures | None = None,
    traversability_rows: Sequence[int] | None = None,
  ) -> tuple[torch.Tensor, StudentOutput]:
    """Everything of a step before the GRU, which holds the only state: (the GRU's
    input [B, I] = [m_h, S_p, c_t], the step's output with ``actions`` and
    ``hidden`` still None). Samples of several steps can go through it as one
    batch (the update does: ``focusnav.learning.distillation``).

    Args:
      perception: ``perceive``'s (F_bev, Î_t logits) of these samples, computed
        before with the same parameters (a frozen perception's, kept from the
        roll-out); None computes them from the cloud. F_bev may be None when
        ``planned`` is given.
      planned: The tokens and free-running waypoints of these samples, computed
        before with the same parameters (a frozen token projection's and waypoint
        predictor's, kept from the roll-out; needs ``perception`` for Î_t). No
        teacher-forced decoding is made then (``waypoints_forced`` stays None).
      traversability_rows: ``perceive``'s ``rows``, when it runs here.
    """
    if planned is not None:
      if perception is None:
        raise ValueError("planned features need the kept perception for Î_t")
      bev, trav = perception
      tokens, pred = planned.tokens, planned.waypoints
    else:
      bev, trav = (
        perception
        if perception is not None
        else self.perceive(inp, traversability_rows)
      )
      tokens = self.tokens(bev)
      pred = None
    gate = gate_logits = attention = forced = None
    if self.waypoint_predictor is not None and self.wgsca is not None:
      if pred is None:
        memory = self.waypoint_predictor.encode(tokens, self.centres, inp.proprio)
        goal = inp.command[:, :2]
        pred = self.waypoint_predictor(memory, goal)
        if teacher_waypoints is not None:
          forced = self.waypoint_predictor(memory, goal, teacher_waypoints)
      m, attention = self.wgsca(pred.latents, pred.waypoints, tokens, self.centres)
      if self.gate is not None:
        gate, gate_logits = self.gate(inp.proprio, sample_gate)
        m_h = hybrid_map_embedding(m, gate)
      else:
        m_h = hybrid_map_embedding(m, m.new_ones(m.shape[0]))
    elif self.pgca is not None:
      m_h, attention = self.pgca(inp.proprio, tokens, self.centres)
    else:
      assert self.flatten is not None
      m_h = self.flatten(tokens)
    x = torch.cat([m_h, inp.proprio, inp.command], dim=-1)
    return x, StudentOutput(
      None, None, trav, pred, gate, gate_logits, attention, forced, bev, tokens
    )

  @torch.no_grad()
  def act(self, inp: StudentInput) -> torch.Tensor:
    """Rollout step that keeps the GRU state inside; pair with ``reset(dones)``."""
    out = self.forward(inp, self.policy.state)
    self.policy.state = out.hidden
    return out.actions

  def reset(self, dones: torch.Tensor | None = None) -> None:
    """Zero the GRU state of the finished envs only."""
    self.policy.reset(dones)

  def auxiliary_losses(
    self,
    out: StudentOutput,
    traversability: torch.Tensor | None,
    waypoints: torch.Tensor | None = None,
    stability: torch.Tensor | None = None,
    frozen_waypoints: bool = False,
  ) -> AuxiliaryLosses:
    """L_t, L_p, L_g and their weighted sum (eq. 15 less L_bc).

    Args:
      out: ``forward`` output, given ``teacher_waypoints`` when the variant
        predicts waypoints (L_p reads its ``waypoints_forced``).
      traversability: [B, H_t, W_t] I_t in {0, 1}; None: L_t is 0 (a frozen
        perception's roll-out decodes no Î_t and stores no I_t).
      waypoints: [B, N, 2] ground-truth q_k (variants with waypoints).
      stability: [B] S_m (the focusnav variant).
      frozen_waypoints: The waypoint predictor is held fixed (no teacher-forced
        decoding exists): L_p is then the free-running decoding's squared error
        sum_k ||q̂_k - q_k||², without gradient, logged only; 0 without
        ``waypoints`` (the labels left out of the roll-out).
    """
    cfg = self.cfg
    ref = next(
      t
      for t in (out.traversability_logits, out.tokens, out.bev, out.gate_logits)
      if t is not None
    )
    zero = ref.new_zeros(())
    l_t = (
      zero
      if traversability is None
      else traversability_loss(out.traversability_logits, traversability)
    )
    l_p = l_g = zero
    if out.waypoints is not None and not (frozen_waypoints and waypoints is None):
      if waypoints is None:
        raise ValueError(f"method {cfg.method!r} needs ground-truth waypoints for L_p")
      if frozen_waypoints:
        err = (out.waypoints.waypoints.detach() - waypoints).square()
        l_p = err.sum(dim=(1, 2)).mean()
      elif out.waypoints_forced is None:
        raise ValueError(
          "L_p needs the teacher-forced decoding: call forward(..., teacher_waypoints=q)"
        )
      else:
        l_p = waypoint_loss(out.waypoints_forced, waypoints, cfg.lambda_reg)
    if out.gate_logits is not None:
      if stability is None:
        raise ValueError(f"method {cfg.method!r} needs the stability metric for L_g")
      l_g = gate_loss(out.gate_logits, stability)
    total = cfg.lambda_t * l_t + cfg.lambda_p * l_p + cfg.lambda_g * l_g
    return AuxiliaryLosses(l_t, l_p, l_g, total)


def conv_cell_centres(
  n_out: int, kernel: int, stride: int, padding: int
) -> torch.Tensor:
  """[n_out] the input index each output cell of a convolution is centred on:
  o * stride - padding + (kernel - 1) / 2 (an index, fractional for even kernels)."""
  return torch.arange(n_out) * stride - padding + (kernel - 1) / 2


def patch_centres(cfg: StudentModelCfg) -> torch.Tensor:
  """[T, 2] (x, y) of each BEV patch centre in the yaw frame [m], row-major.

  A BEV cell o is centred on voxel o * 2 - 1 + 1 = 2o of the stride-2 3D
  convolution (kernel 3, padding 1), at x0 + (2o + 0.5) r; a patch is the mean of its
  ``patch`` x ``patch`` cells. ``legacy`` configs take x0 + (k + 0.5) * patch side,
  half a voxel further.
  """
  rows, cols = cfg.patch_grid
  if cfg.patch_centres == "legacy":
    size = cfg.patch_size_m
    x = cfg.grid.x_range[0] + (torch.arange(rows) + 0.5) * size
    y = cfg.grid.y_range[0] + (torch.arange(cols) + 0.5) * size
  else:
    r, p = cfg.grid.xy_resolution, cfg.patch
    h, w = cfg.bev_shape

    def axis(lo: float, n_cells: int, n_patches: int) -> torch.Tensor:
      voxel = conv_cell_centres(n_cells, *CONV3D_GEOMETRY)
      cell = lo + (voxel + 0.5) * r  # [n_cells] BEV cell centres [m]
      return cell.reshape(n_patches, p).mean(dim=1)

    x = axis(cfg.grid.x_range[0], h, rows)
    y = axis(cfg.grid.y_range[0], w, cols)
  gx, gy = torch.meshgrid(x, y, indexing="ij")
  return torch.stack([gx, gy], dim=-1).reshape(-1, 2).float()
