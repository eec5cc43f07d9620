"""The one rule for a recurrent state at an episode's end."""

from __future__ import annotations

import torch


def zero_finished(
  state: torch.Tensor | None, dones: torch.Tensor | None = None
) -> torch.Tensor | None:
  """``state`` [B, H] with the rows of finished envs (``dones`` [B], any device)
  zeroed, every row when ``dones`` is None; None stays None (no roll-out yet).
  Zeros are a fresh episode's state for every policy here (the prior head's clock
  included)."""
  if state is None:
    return None
  if dones is None:
    return torch.zeros_like(state)
  keep = (~dones.bool()).unsqueeze(-1).to(state.device, state.dtype)
  return state * keep
