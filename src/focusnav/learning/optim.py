"""Parameter groups for a student whose action head is the locomotion prior."""

from __future__ import annotations

from torch import nn

from focusnav.models.prior_net import PriorNetwork


def prior_parameters(module: nn.Module) -> list[nn.Parameter]:
  """The parameters of every ``PriorNetwork`` inside ``module`` (a prior head's)."""
  return [
    p for m in module.modules() if isinstance(m, PriorNetwork) for p in m.parameters()
  ]


def param_groups(module: nn.Module, lr: float, head_lr: float) -> list[dict]:
  """Optimiser groups of ``module``: the prior network's parameters at ``head_lr``
  (0 holds them fixed: they get no gradient and stay out of the optimiser), all the
  others at ``lr``. A module without a prior head is one group.

  Raises:
    ValueError: A negative ``head_lr``.
  """
  if head_lr < 0.0:
    raise ValueError(f"head_lr must be >= 0, got {head_lr}")
  head = prior_parameters(module)
  ids = {id(p) for p in head}
  rest = [p for p in module.parameters() if id(p) not in ids]
  groups = [{"params": rest, "lr": lr}]
  if head_lr == 0.0:
    for p in head:
      p.requires_grad_(False)
  elif head:
    groups.append({"params": head, "lr": head_lr})
  return groups


def regroup_optimizer(alg, head_lr: float) -> None:
  """Give ``alg`` (an rsl_rl algorithm with ``optimizer`` over ``student``) a fresh
  optimiser of the same class over ``param_groups`` at its own learning rate, the
  prior head's network at ``head_lr`` (0: held fixed)."""
  lr = alg.optimizer.param_groups[0]["lr"]
  alg.optimizer = type(alg.optimizer)(param_groups(alg.student, lr, head_lr), lr=lr)
