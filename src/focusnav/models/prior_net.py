"""The locomotion prior's network rebuilt as torch modules, weights read from its ONNX.

holosoma's two G1 29-DoF velocity policies (``focusnav.locomotion.prior``) are MLPs
100 -> 512 -> 256 -> 128 -> 29:

- ``fastsac``: an observation normaliser ((obs - mean) / std, baked into the graph),
  three Linear + LayerNorm (eps 1e-5) + SiLU blocks, a Linear head bounded by
  tanh x ``action_scale`` + ``action_bias``;
- ``ppo``: three Linear + ELU blocks and a Linear head.

As torch modules the same weights can start a student's or an oracle's action head
and be fine-tuned (the ONNX graph cannot). The weights come from the installed wheel
(``focusnav.locomotion.prior.load_prior_network``: ``locate_prior`` and its SHA-256
check); none are in this repository. They are
holosoma's (Apache-2.0): a checkpoint or an export that holds them must carry its
attribution.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import torch
from torch import nn

PriorKind = Literal["fastsac", "ppo"]
HIDDEN = (512, 256, 128)
"""Hidden widths of both priors."""
OBS_DIM, ACT_DIM = 100, 29

_FASTSAC = {
  "mean": "obs_normalizer._mean",
  "std": "onnx::Div_86",
  "layers": [("actor.net.0", "actor.net.1"), ("actor.net.3", "actor.net.4"),
             ("actor.net.6", "actor.net.7")],
  "head": "actor.fc_mu.0",
  "scale": "actor.action_scale",
  "bias": "actor.action_bias",
}  # fmt: skip
_PPO = {
  "layers": ["actor.actor_module.module.0", "actor.actor_module.module.2",
             "actor.actor_module.module.4"],
  "head": "actor.actor_module.module.6",
}  # fmt: skip
_OPS = {
  "fastsac": {"Gemm", "ReduceMean", "Sub", "Pow", "Add", "Sqrt", "Div", "Mul",
              "Sigmoid", "Tanh", "Slice", "Concat", "Constant"},
  "ppo": {"Gemm", "Elu"},
}  # fmt: skip
"""The operators each graph is made of: another graph is refused, not misread."""


class PriorGraphError(ValueError):
  """An ONNX graph that is not the prior's it was read as."""


class PriorNetwork(nn.Module):
  """The prior's MLP: observation [B, 100] (``focusnav.locomotion.prior.OBS_TERMS``)
  -> raw output [B, 29] (joint target = default pose + 0.25 x output, clipped to
  +-100 by the caller as ``LocoPrior`` does)."""

  def __init__(self, kind: PriorKind = "fastsac") -> None:
    super().__init__()
    if kind not in _OPS:
      raise ValueError(f"unknown prior kind {kind!r}; use fastsac or ppo")
    self.kind = kind
    dims = (OBS_DIM, *HIDDEN)
    self.linears = nn.ModuleList(
      nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:], strict=True)
    )
    self.head = nn.Linear(HIDDEN[-1], ACT_DIM)
    if kind == "fastsac":
      self.norms = nn.ModuleList(nn.LayerNorm(h, eps=1e-5) for h in HIDDEN)
      self.register_buffer("obs_mean", torch.zeros(OBS_DIM))
      self.register_buffer("obs_std", torch.ones(OBS_DIM))
      self.register_buffer("action_scale", torch.ones(ACT_DIM))
      self.register_buffer("action_bias", torch.zeros(ACT_DIM))
    else:
      self.norms = None

  def forward(self, obs: torch.Tensor) -> torch.Tensor:
    x = obs
    if self.kind == "fastsac":
      x = (x - self.obs_mean) / self.obs_std
      for linear, norm in zip(self.linears, self.norms, strict=True):
        x = nn.functional.silu(norm(linear(x)))
      return torch.tanh(self.head(x)) * self.action_scale + self.action_bias
    for linear in self.linears:
      x = nn.functional.elu(linear(x))
    return self.head(x)

  @classmethod
  def from_onnx(cls, path: str | Path, kind: PriorKind) -> PriorNetwork:
    """The network of the ONNX file ``path`` of prior ``kind``, its weights copied.

    Raises:
      PriorGraphError: The graph is not the ``kind`` prior's (other operators, a
        missing or misshapen weight).
    """
    import onnx
    from onnx import numpy_helper

    model = onnx.load(str(path))
    ops = {n.op_type for n in model.graph.node}
    if kind not in _OPS or not ops <= _OPS[kind] or "Gemm" not in ops:
      raise PriorGraphError(f"{path} is not the {kind} prior's graph (operators {ops})")
    weights = {
      i.name: torch.from_numpy(numpy_helper.to_array(i).copy()).float()
      for i in model.graph.initializer
    }
    net = cls(kind)

    def take(name: str, shape: tuple[int, ...]) -> torch.Tensor:
      w = weights.get(name)
      if w is None or w.numel() != int(torch.tensor(shape).prod()):
        raise PriorGraphError(f"{path}: no weight {name} of shape {shape}")
      return w.reshape(shape)

    def linear(module: nn.Linear, prefix: str) -> None:
      module.weight.data.copy_(take(f"{prefix}.weight", tuple(module.weight.shape)))
      module.bias.data.copy_(take(f"{prefix}.bias", tuple(module.bias.shape)))

    with torch.no_grad():
      if kind == "fastsac":
        spec = _FASTSAC
        net.obs_mean.copy_(take(spec["mean"], (OBS_DIM,)))
        net.obs_std.copy_(take(spec["std"], (OBS_DIM,)))
        net.action_scale.copy_(take(spec["scale"], (ACT_DIM,)))
        net.action_bias.copy_(take(spec["bias"], (ACT_DIM,)))
        for (lin, norm), m, ln in zip(
          spec["layers"], net.linears, net.norms, strict=True
        ):
          linear(m, lin)
          ln.weight.copy_(take(f"{norm}.weight", tuple(ln.weight.shape)))
          ln.bias.copy_(take(f"{norm}.bias", tuple(ln.bias.shape)))
      else:
        spec = _PPO
        for prefix, m in zip(spec["layers"], net.linears, strict=True):
          linear(m, prefix)
      linear(net.head, spec["head"])
    return net
