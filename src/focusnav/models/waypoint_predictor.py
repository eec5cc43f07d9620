"""Goal-conditioned backward waypoint predictor (paper §IV-B, eq. 8-9).

Waypoints live in the robot's yaw-aligned frame [m]. Tensors indexed by waypoint use
the paper's order: index k-1 holds q_k, so index 0 is q_1, the waypoint nearest the
robot. The decoder *emits* them in the opposite order: q̂_N first (conditioned on the
goal g_n), q̂_1 last (conditioned on g_n and q̂_2..q̂_N), as eq. 8 factorises.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from focusnav.models.attention import MetricPositionEmbedding, TransformerBlock
from focusnav.models.config import StudentModelCfg


@dataclass
class WaypointPrediction:
  waypoints: torch.Tensor
  """[B, N, 2] q̂_k, yaw frame [m]; index 0 = q̂_1 (nearest the robot)."""
  latents: torch.Tensor
  """[B, N, d] x̂_k, same order."""
  target_latents: torch.Tensor | None
  """[B, N, d] f_enc(q_k) with the gradient stopped (teacher forcing only)."""


class WaypointPredictor(nn.Module):
  """Transformer encoder over BEV patches + an S_p token; causal decoder from g_n."""

  def __init__(self, cfg: StudentModelCfg, pe: MetricPositionEmbedding) -> None:
    super().__init__()
    d = cfg.d_model
    self.num_waypoints = cfg.num_waypoints
    self.pe = pe
    self.proprio_token = nn.Linear(cfg.proprio_dim, d)
    self.encoder = nn.ModuleList(
      TransformerBlock(cfg) for _ in range(cfg.encoder_layers)
    )
    self.f_enc = nn.Sequential(nn.Linear(2, d), nn.GELU(), nn.Linear(d, d))
    self.step_embedding = nn.Parameter(0.02 * torch.randn(cfg.num_waypoints, d))
    self.decoder = nn.ModuleList(
      TransformerBlock(cfg, cross=True) for _ in range(cfg.decoder_layers)
    )
    self.head = nn.Sequential(nn.LayerNorm(d), nn.Linear(d, 2))

  def encode(
    self, tokens: torch.Tensor, centres: torch.Tensor, proprio: torch.Tensor
  ) -> torch.Tensor:
    """BEV patches [B, T, d] (centres [T, 2]) and S_p [B, S] -> memory [B, T+1, d]."""
    x = torch.cat(
      [tokens + self.pe(centres).unsqueeze(0), self.proprio_token(proprio)[:, None]],
      dim=1,
    )
    for block in self.encoder:
      x = block(x)
    return x

  def decode(self, memory: torch.Tensor, inputs: torch.Tensor) -> torch.Tensor:
    """Causal decoder: input tokens [B, s, d] (emission order) -> latents [B, s, d]."""
    x = inputs + self.step_embedding[: inputs.shape[1]]
    for block in self.decoder:
      x = block(x, memory, causal=True)
    return x

  def forward(
    self,
    memory: torch.Tensor,
    goal: torch.Tensor,
    teacher: torch.Tensor | None = None,
  ) -> WaypointPrediction:
    """Predict q̂_N .. q̂_1 backward from the goal.

    Args:
      memory: [B, T+1, d] from ``encode``.
      goal: [B, 2] g_n, yaw frame [m].
      teacher: [B, N, 2] ground-truth q_k (index 0 = q_1) for teacher forcing: the
        decoder input after emitting q̂_k is f_enc(q_k) instead of f_enc(q̂_k).

    Returns:
      Waypoints and latents in the paper's order (index 0 = q_1).
    """
    n = self.num_waypoints
    start = self.f_enc(goal).unsqueeze(1)
    if teacher is not None:
      emitted_truth = teacher.flip(1)  # q_N .. q_1
      inputs = torch.cat([start, self.f_enc(emitted_truth[:, : n - 1])], dim=1)
      latents = self.decode(memory, inputs)
      target = self.f_enc(emitted_truth).detach().flip(1)
    else:
      inputs = start
      steps = []
      for _ in range(n):
        latent = self.decode(memory, inputs)[:, -1:]
        steps.append(latent)
        inputs = torch.cat([inputs, self.f_enc(self.head(latent))], dim=1)
      latents = torch.cat(steps, dim=1)
      target = None
    latents = latents.flip(1)
    return WaypointPrediction(
      waypoints=self.head(latents), latents=latents, target_latents=target
    )


def waypoint_loss(
  pred: WaypointPrediction, target: torch.Tensor, lambda_reg: float
) -> torch.Tensor:
  """L_p of eq. 9, averaged over the batch.

  L_p = sum_k ||q̂_k - q_k||² + lambda_reg sum_k ||x̂_k - sg(f_enc(q_k))||².

  The latent target f_enc(q_k) carries a stop-gradient (``detach``): L_reg trains the
  decoder towards the encoder's embedding and never the encoder towards the decoder,
  so collapsing f_enc to a constant cannot lower it. (f_enc still learns, through the
  decoder inputs it feeds under teacher forcing.) Needs ``pred`` from teacher forcing.

  Args:
    pred: Output of ``WaypointPredictor(..., teacher=target)``.
    target: [B, N, 2] ground-truth q_k, yaw frame [m].
    lambda_reg: Weight of the latent-consistency term.
  """
  if pred.target_latents is None:
    raise ValueError("waypoint_loss needs a teacher-forced prediction (teacher=q)")
  rec = (pred.waypoints - target).square().sum(dim=(1, 2))
  reg = (pred.latents - pred.target_latents).square().sum(dim=(1, 2))
  return (rec + lambda_reg * reg).mean()
