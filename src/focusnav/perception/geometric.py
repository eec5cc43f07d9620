"""A geometric floor for the traversability decoder: I_t from the cloud by rules.

No learning: each map cell holds the points of the fused cloud that fall in its
column; the local ground is the lowest point within ``ground_radius`` cells; a cell
is non-traversable when its points rise more than ``height`` above that ground, or
span more than ``extent`` vertically. A cell without points is called traversable
(the decoder has to infer those; the rule does not). What a learned decoder scores
above this floor is what it learned beyond a height rule. Pure torch.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from focusnav.cloud_layout import unpack_cloud
from focusnav.grid import BevGridCfg
from focusnav.perception.metrics import blocked_scores, grid_cells


@dataclass
class GeometricFloorCfg:
  """The rule's thresholds (tuned on a validation split: ``tune_geometric``)."""

  height: float = 0.3
  """Points this far above the local ground block a cell [m]."""
  extent: float = 0.3
  """A cell whose points span this much vertically is blocked [m]."""
  ground_radius: int = 3
  """The local ground is the lowest point within this many cells (a square window)."""


def column_stats(
  cloud: torch.Tensor, grid: BevGridCfg
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
  """(lowest z, highest z, point count), each [B, H, W], of the valid points of
  ``cloud`` [B, P, 5] per map cell (yaw frame; z relative to the base); +inf / -inf
  where a cell holds none."""
  pts, valid, _ = unpack_cloud(cloud.float())
  b = pts.shape[0]
  h, w = grid.map_shape
  i, j, inside = grid_cells(pts[..., :2], grid)
  ok = valid & inside
  flat = (torch.arange(b, device=pts.device)[:, None] * h + i) * w + j  # [B, P]
  idx = flat[ok]
  z = pts[..., 2][ok]
  size = b * h * w
  low = torch.full((size,), float("inf"), device=pts.device)
  high = torch.full((size,), float("-inf"), device=pts.device)
  low = low.scatter_reduce(0, idx, z, reduce="amin")
  high = high.scatter_reduce(0, idx, z, reduce="amax")
  count = torch.zeros(size, device=pts.device).index_add_(0, idx, torch.ones_like(z))
  shape = (b, h, w)
  return low.view(shape), high.view(shape), count.view(shape)


def geometric_blocked(
  cloud: torch.Tensor, grid: BevGridCfg, cfg: GeometricFloorCfg
) -> torch.Tensor:
  """[B, H, W] bool: the rule's non-traversable cells (module docstring)."""
  return blocked_from_stats(*column_stats(cloud, grid), cfg)


def blocked_from_stats(
  low: torch.Tensor, high: torch.Tensor, count: torch.Tensor, cfg: GeometricFloorCfg
) -> torch.Tensor:
  """``geometric_blocked`` from ``column_stats``' (lowest z, highest z, count)."""
  k = 2 * cfg.ground_radius + 1
  finite_low = torch.where(torch.isfinite(low), low, torch.full_like(low, 1e6))
  ground = -F.max_pool2d(
    -finite_low[:, None], kernel_size=k, stride=1, padding=cfg.ground_radius
  )[:, 0]
  seen = count > 0
  rise = high - ground
  span = high - low
  return seen & ((rise > cfg.height) | (span > cfg.extent))


def score_geometric(batches, grid: BevGridCfg, cfg: GeometricFloorCfg) -> dict:
  """The rule's traversability scores over frame batches (``cloud``,
  ``traversability``), as ``focusnav.perception.pretrain.evaluate`` reports a
  model's: ``blocked_scores`` over all cells, observed cells (a point in the column)
  and unobserved ones."""
  return _scores(_stats(batches, grid), cfg)


def _stats(batches, grid: BevGridCfg) -> list[tuple]:
  """Per batch: ``column_stats`` of its cloud and its true non-traversable cells."""
  return [(column_stats(b["cloud"], grid), b["traversability"] < 0.5) for b in batches]


def _scores(stats: list[tuple], cfg: GeometricFloorCfg) -> dict:
  preds = [blocked_from_stats(*columns, cfg) for columns, _ in stats]
  p = torch.cat(preds)
  t = torch.cat([true for _, true in stats])
  observed = torch.cat([columns[2] > 0 for columns, _ in stats])
  return {
    "frames": len(p),
    "traversability_all": blocked_scores(p, t),
    "traversability_observed": blocked_scores(p, t, observed),
    "traversability_unobserved": blocked_scores(p, t, ~observed),
  }


def tune_geometric(
  batches: list[dict],
  grid: BevGridCfg,
  heights=(0.15, 0.2, 0.25, 0.3, 0.4, 0.5),
  extents=(0.15, 0.2, 0.3, 0.4, 0.6, 10.0),
  radii=(2, 3, 5),
) -> tuple[GeometricFloorCfg, float]:
  """The thresholds with the best IoU over observed cells on ``batches`` (frame
  batches with ``cloud`` and ``traversability``: a validation split), and that IoU.
  The columns' statistics do not depend on the thresholds: computed once."""
  stats = _stats(batches, grid)
  best, best_iou = GeometricFloorCfg(), -1.0
  for r in radii:
    for hgt in heights:
      for ext in extents:
        cfg = GeometricFloorCfg(height=hgt, extent=ext, ground_radius=r)
        score = _scores(stats, cfg)["traversability_observed"]["iou"]
        if score > best_iou:
          best, best_iou = cfg, score
  return best, best_iou
