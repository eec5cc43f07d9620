"""Stability-aware selective gating, SASG (paper §IV-C.2, eq. 11-14)."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from focusnav.models.config import StudentModelCfg


def gumbel_hard_gate(logits: torch.Tensor, tau: float) -> torch.Tensor:
  """g = GumbelSoftmax(V^g, tau) ∈ {0, 1} (eq. 11), straight-through.

  The forward value is exactly the one-hot sample (``y_hard + (y_soft - y_soft)`` adds
  an exact zero); the gradient is that of the soft sample, so it reaches the logits.

  Args:
    logits: [B, 2] V^g; index 1 = gate open (g = 1).
    tau: Temperature.

  Returns:
    [B] g.
  """
  u = torch.rand_like(logits).clamp(1e-10, 1.0 - 1e-7)
  soft = ((logits - torch.log(-torch.log(u))) / tau).softmax(dim=-1)
  hard = F.one_hot(soft.argmax(dim=-1), 2).to(soft.dtype)
  return (hard + (soft - soft.detach()))[:, 1]


def hybrid_map_embedding(m: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
  """m^h = m_1 + g · sum_{k>=2} m_k (eq. 12).

  Args:
    m: [B, N, d] waypoint-focused map embeddings, index 0 = m_1 (nearest waypoint).
    g: [B] gate.

  Returns:
    [B, d].
  """
  return m[:, 0] + g.unsqueeze(-1) * m[:, 1:].sum(dim=1)


def gate_loss(logits: torch.Tensor, stability: torch.Tensor) -> torch.Tensor:
  """L_g = -E[S_m log p_1 + (1 - S_m) log p_0] (eq. 14), p = softmax(V^g).

  Args:
    logits: [B, 2] V^g.
    stability: [B] S_m ∈ [0, 1] (eq. 13, ``focusnav.stability.stability_metric``).
  """
  logp = logits.log_softmax(dim=-1)
  return -(stability * logp[:, 1] + (1.0 - stability) * logp[:, 0]).mean()


class StabilityAwareGate(nn.Module):
  """MLP(S_p) -> V^g; a hard Gumbel sample in training, p_1 > 0.5 at inference."""

  def __init__(self, cfg: StudentModelCfg) -> None:
    super().__init__()
    self.tau = cfg.gumbel_tau
    self.mlp = nn.Sequential(
      nn.Linear(cfg.proprio_dim, cfg.gate_hidden),
      nn.ELU(),
      nn.Linear(cfg.gate_hidden, 2),
    )

  def forward(
    self, proprio: torch.Tensor, sample: bool | None = None
  ) -> tuple[torch.Tensor, torch.Tensor]:
    """S_p [B, S] -> (g [B] in {0, 1}, logits V^g [B, 2]).

    ``sample``: a Gumbel sample (True) or p_1 > p_0 (False); None: sample in train
    mode only. DAgger's roll-outs threshold, as evaluation does; its update samples.
    """
    logits = self.mlp(proprio)
    if self.training if sample is None else sample:
      return gumbel_hard_gate(logits, self.tau), logits
    return (logits[:, 1] > logits[:, 0]).to(logits.dtype), logits
