"""Metric position embedding, multi-head attention, WGSCA (eq. 10) and the PGCA baseline.

Waypoints and BEV patch centres are embedded with the same sinusoidal function of
their metric (x, y) in the robot's yaw-aligned frame (the spatially aligned PE of
§IV-C.1), so a query and a key at the same place have the largest PE dot product.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from focusnav.models.config import StudentModelCfg


class MetricPositionEmbedding(nn.Module):
  """PE(x, y): sin/cos of x and y at geometric wavelengths, interleaved per frequency.

  Layout per frequency f: [sin(w_f x), cos(w_f x), sin(w_f y), cos(w_f y)], so every
  contiguous head slice holds whole frequencies and PE(a) . PE(b) = sum_f cos(w_f dx) +
  cos(w_f dy), which peaks at a = b.
  """

  def __init__(self, dim: int, wavelengths: tuple[float, float]) -> None:
    super().__init__()
    n = dim // 4
    lo, hi = wavelengths
    lam = lo * (hi / lo) ** (torch.arange(n) / max(n - 1, 1))
    self.register_buffer("omega", 2 * math.pi / lam, persistent=False)

  def forward(self, xy: torch.Tensor) -> torch.Tensor:
    """[..., 2] metric (x, y) [m] -> [..., dim]."""
    ax = xy[..., 0:1] * self.omega
    ay = xy[..., 1:2] * self.omega
    pe = torch.stack([ax.sin(), ax.cos(), ay.sin(), ay.cos()], dim=-1)
    return pe.flatten(-2)


class MultiHeadAttention(nn.Module):
  """Scaled dot-product attention with separate q/k/v projections.

  Written out (rather than ``nn.MultiheadAttention``) so the weights are returned per
  query and the graph exports to ONNX without fused kernels.
  """

  def __init__(self, dim: int, num_heads: int) -> None:
    super().__init__()
    self.num_heads = num_heads
    self.q = nn.Linear(dim, dim)
    self.k = nn.Linear(dim, dim)
    self.v = nn.Linear(dim, dim)
    self.out = nn.Linear(dim, dim)

  def forward(
    self,
    query: torch.Tensor,
    key: torch.Tensor,
    value: torch.Tensor,
    causal: bool = False,
  ) -> tuple[torch.Tensor, torch.Tensor]:
    """[B, Q, d], [B, K, d], [B, K, d] -> output [B, Q, d], weights [B, Q, K] (head mean).

    ``causal`` lets query i see keys 0..i only (Q = K).
    """
    b, nq, d = query.shape
    nk = key.shape[1]
    h = self.num_heads

    def heads(x: torch.Tensor, n: int) -> torch.Tensor:
      return x.reshape(b, n, h, d // h).transpose(1, 2)

    q, k, v = heads(self.q(query), nq), heads(self.k(key), nk), heads(self.v(value), nk)
    scores = q @ k.transpose(-1, -2) / math.sqrt(d // h)
    if causal:
      future = torch.ones(nq, nk, dtype=torch.bool, device=query.device).triu(1)
      scores = scores.masked_fill(future, float("-inf"))
    weights = scores.softmax(dim=-1)
    out = (weights @ v).transpose(1, 2).reshape(b, nq, d)
    return self.out(out), weights.mean(dim=1)


class TransformerBlock(nn.Module):
  """Pre-norm block: self-attention, optional cross-attention, feed-forward."""

  def __init__(self, cfg: StudentModelCfg, cross: bool = False) -> None:
    super().__init__()
    d = cfg.d_model
    self.norm1 = nn.LayerNorm(d)
    self.attn = MultiHeadAttention(d, cfg.num_heads)
    self.cross = MultiHeadAttention(d, cfg.num_heads) if cross else None
    self.norm_c = nn.LayerNorm(d) if cross else None
    self.norm2 = nn.LayerNorm(d)
    self.ff = nn.Sequential(
      nn.Linear(d, cfg.ff_dim), nn.GELU(), nn.Linear(cfg.ff_dim, d)
    )

  def forward(
    self, x: torch.Tensor, memory: torch.Tensor | None = None, causal: bool = False
  ) -> torch.Tensor:
    """x [B, T, d] (memory [B, M, d] for cross-attention) -> [B, T, d]."""
    y = self.norm1(x)
    x = x + self.attn(y, y, y, causal=causal)[0]
    if self.cross is not None:
      assert memory is not None and self.norm_c is not None
      x = x + self.cross(self.norm_c(x), memory, memory)[0]
    return x + self.ff(self.norm2(x))


class WaypointGuidedCrossAttention(nn.Module):
  """WGSCA, eq. 10: m_k = Attn(x̂_k + PE(q̂_k), F_bev + PE(F_bev), F_bev).

  The query and key projections start as ``wgsca_init_gain`` x identity, so before any
  training the attention of a query already follows the PE and sits around its
  waypoint; learning moves it from there.
  """

  def __init__(self, cfg: StudentModelCfg, pe: MetricPositionEmbedding) -> None:
    super().__init__()
    self.pe = pe
    self.attn = MultiHeadAttention(cfg.d_model, cfg.num_heads)
    with torch.no_grad():
      for lin in (self.attn.q, self.attn.k):
        lin.weight.copy_(cfg.wgsca_init_gain * torch.eye(cfg.d_model))
        lin.bias.zero_()

  def forward(
    self,
    latents: torch.Tensor,
    waypoints: torch.Tensor,
    tokens: torch.Tensor,
    centres: torch.Tensor,
  ) -> tuple[torch.Tensor, torch.Tensor]:
    """Waypoint-focused map embeddings.

    Args:
      latents: [B, N, d] x̂_k (index k-1 = waypoint k).
      waypoints: [B, N, 2] q̂_k, yaw frame [m].
      tokens: [B, T, d] flattened BEV patches (F_bev).
      centres: [T, 2] patch centres, yaw frame [m].

    Returns:
      m [B, N, d] and attention weights [B, N, T].
    """
    query = latents + self.pe(waypoints)
    key = tokens + self.pe(centres).unsqueeze(0)
    return self.attn(query, key, tokens)


class ProprioceptionGuidedCrossAttention(nn.Module):
  """PGCA baseline: one query from S_p attends over the BEV patches (no waypoints)."""

  def __init__(self, cfg: StudentModelCfg, pe: MetricPositionEmbedding) -> None:
    super().__init__()
    self.pe = pe
    self.query = nn.Sequential(
      nn.Linear(cfg.proprio_dim, cfg.d_model),
      nn.ELU(),
      nn.Linear(cfg.d_model, cfg.d_model),
    )
    self.attn = MultiHeadAttention(cfg.d_model, cfg.num_heads)

  def forward(
    self,
    proprio: torch.Tensor,
    tokens: torch.Tensor,
    centres: torch.Tensor,
  ) -> tuple[torch.Tensor, torch.Tensor]:
    """S_p [B, S], tokens [B, T, d], centres [T, 2] -> m [B, d], weights [B, 1, T]."""
    query = self.query(proprio).unsqueeze(1)
    key = tokens + self.pe(centres).unsqueeze(0)
    m, weights = self.attn(query, key, tokens)
    return m.squeeze(1), weights
