"""Reachability layer (end of paper §III-C): keep goals out of non-traversable cells.

A goal whose cell is non-traversable (an obstacle, a gap, or nothing under it) is moved
back along the robot-goal line to the nearest traversable sample. Pure torch: the ray
heights come from the caller.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def window_max_1d(x: torch.Tensor, radius: int) -> torch.Tensor:
  """[K, M] running max over samples i-radius..i+radius (edges padded with -inf)."""
  if radius <= 0:
    return x
  padded = F.pad(x.unsqueeze(1), (radius, radius), value=float("-inf"))
  return F.max_pool1d(padded, kernel_size=2 * radius + 1, stride=1).squeeze(1)


def non_traversable_along_line(
  ground_z: torch.Tensor,
  obstacle: torch.Tensor,
  gap_depth: float,
  gap_radius: int,
  clearance_radius: int,
) -> torch.Tensor:
  """Non-traversability of samples along a line.

  Args:
    ground_z: [K, M] height of the first hit under each sample [m] (an obstacle's top
      where ``obstacle``); NaN where nothing was hit.
    obstacle: [K, M] True where an obstacle stands on the sample.
    gap_depth: A sample lower than the highest sample within ``gap_radius`` by more
      than this is a gap [m].
    gap_radius: Half window (in samples) used for the gap test.
    clearance_radius: Non-traversable samples are dilated by this many samples
      (robot footprint).

  Returns:
    [K, M] bool, True = non-traversable.
  """
  void = torch.isnan(ground_z)
  # Obstacle tops are not ground: keep them out of the gap test's neighbourhood max.
  z = torch.where(void | obstacle, torch.full_like(ground_z, -1e3), ground_z)
  gap = (window_max_1d(z, gap_radius) - z) > gap_depth
  bad = (void | gap | obstacle).float()
  return window_max_1d(bad, clearance_radius) > 0.5


def project_goal_index(
  non_traversable: torch.Tensor, last: torch.Tensor
) -> torch.Tensor:
  """Index of the projected goal sample.

  Args:
    non_traversable: [K, M] bool per sample, ordered from the robot (0) to the goal.
    last: [K] index of the sample that is the sampled goal.

  Returns:
    [K] the largest traversable index <= ``last``; ``last`` itself when it is
    traversable; 0 when no sample up to ``last`` is traversable.
  """
  m = non_traversable.shape[1]
  idx = torch.arange(m, device=non_traversable.device).expand_as(non_traversable)
  ok = ~non_traversable & (idx <= last.unsqueeze(-1))
  best = torch.where(ok, idx, torch.full_like(idx, -1)).max(dim=-1).values
  return best.clamp(min=0)
