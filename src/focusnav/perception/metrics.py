"""Perception metrics (pure torch): traversability and waypoint quality.

The non-traversable class is the positive class of the traversability metrics (the
cells a student must not step on). Waypoint metrics compare a free-running decode
q̂_k with the planner's q_k and test the predicted path against the frame's I_t.
"""

from __future__ import annotations

import torch

from focusnav.grid import BevGridCfg


def blocked_scores(
  pred_blocked: torch.Tensor,
  true_blocked: torch.Tensor,
  where: torch.Tensor | None = None,
) -> dict[str, float]:
  """IoU and F1 of the non-traversable class, and accuracy, over all frames' cells.

  Args:
    pred_blocked: [B, H, W] bool, predicted non-traversable.
    true_blocked: [B, H, W] bool, I_t == 0.
    where: [B, H, W] bool, the cells that count (None: all).

  Returns:
    ``iou`` = TP / (TP + FP + FN), ``f1`` = 2 TP / (2 TP + FP + FN), ``accuracy``;
    IoU and F1 are 1 when neither map has a blocked cell among the counted ones;
    ``precision`` = TP / (TP + FP) and ``recall`` = TP / (TP + FN), each 1 when its
    denominator is 0 (nothing predicted, nothing to find).
  """
  if where is None:
    where = torch.ones_like(true_blocked, dtype=torch.bool)
  p, t = pred_blocked & where, true_blocked & where
  tp = float((p & t).sum())
  fp = float((p & ~t).sum())
  fn = float((~p & t & where).sum())
  cells = float(where.sum())
  correct = float(((pred_blocked == true_blocked) & where).sum())
  union = tp + fp + fn
  return {
    "iou": tp / union if union else 1.0,
    "f1": 2 * tp / (2 * tp + fp + fn) if union else 1.0,
    "accuracy": correct / cells if cells else 1.0,
    "precision": tp / (tp + fp) if tp + fp else 1.0,
    "recall": tp / (tp + fn) if tp + fn else 1.0,
  }


def thin_blocked(true_blocked: torch.Tensor) -> torch.Tensor:
  """[B, H, W] bool: the blocked cells with at most one blocked 4-neighbour (cells
  off the map count as free): single cells and one-cell-wide dashes, which a gap
  narrower than a cell or a post leaves in I_t, and which no point can show (a gap
  is a hole)."""
  import torch.nn.functional as F

  cross = true_blocked.new_tensor(
    [[0, 1, 0], [1, 0, 1], [0, 1, 0]], dtype=torch.float32
  )[None, None]
  neighbours = F.conv2d(true_blocked.float()[:, None], cross, padding=1)[:, 0]
  return true_blocked & (neighbours <= 1)


def average_precision(scores: torch.Tensor, positive: torch.Tensor) -> float:
  """Average precision of a ranking, threshold-free: sum_k (R_k - R_{k-1}) P_k over
  the distinct score thresholds from the highest down (tied scores form one
  threshold), R_0 = 0; the area under the precision-recall steps. 1 with no
  positive.

  Args:
    scores: [N] higher = more likely positive (e.g. P(non-traversable) per cell).
    positive: [N] bool.
  """
  scores, positive = scores.reshape(-1).double(), positive.reshape(-1).bool()
  total = int(positive.sum())
  if total == 0:
    return 1.0
  order = torch.argsort(scores, descending=True, stable=True)
  s, y = scores[order], positive[order].double()
  tp = y.cumsum(0)
  seen = torch.arange(1, len(s) + 1, dtype=torch.float64, device=s.device)
  last = torch.ones_like(y, dtype=torch.bool)  # the last cell of each tie group
  last[:-1] = s[1:] != s[:-1]
  precision = (tp / seen)[last]
  recall = (tp / total)[last]
  steps = torch.diff(recall, prepend=recall.new_zeros(1))
  return float((steps * precision).sum())


def ade_fde(pred: torch.Tensor, true: torch.Tensor) -> tuple[float, float]:
  """Average and final displacement error [m] of waypoints [B, N, 2] (index N-1 is
  the last waypoint, the farthest along the path)."""
  err = (pred - true).norm(dim=-1)
  return float(err.mean()), float(err[:, -1].mean())


def grid_cells(
  points: torch.Tensor, grid: BevGridCfg
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
  """Row, column [...] of yaw-frame points [..., 2] and whether they are on the map."""
  (x0, _), (y0, _) = grid.x_range, grid.y_range
  h, w = grid.map_shape
  i = torch.floor((points[..., 0] - x0) / grid.xy_resolution).long()
  j = torch.floor((points[..., 1] - y0) / grid.xy_resolution).long()
  inside = (i >= 0) & (i < h) & (j >= 0) & (j < w)
  return i.clamp(0, h - 1), j.clamp(0, w - 1), inside


def waypoint_scores(
  pred: torch.Tensor,
  traversability: torch.Tensor,
  grid: BevGridCfg,
  samples_per_cell: int = 2,
) -> dict[str, float]:
  """How the predicted path sits on the frame's map.

  Args:
    pred: [B, N, 2] q̂_k, yaw frame [m], index 0 nearest the robot.
    traversability: [B, H, W] I_t (1 = traversable).
    grid: The map's grid.
    samples_per_cell: Points per cell side along each segment of the polyline.

  Returns:
    ``in_traversable``: the fraction of predicted waypoints on a traversable cell (a
    waypoint off the map counts as traversable: the map cannot say);
    ``collision_free``: the fraction of frames whose polyline robot -> q̂_1 -> ... ->
    q̂_N crosses no non-traversable cell (sampled every cell / ``samples_per_cell``).
  """
  b = pred.shape[0]
  free = traversability > 0.5
  rows = torch.arange(b, device=pred.device)
  i, j, inside = grid_cells(pred, grid)
  on_free = free[rows[:, None], i, j] | ~inside
  path = torch.cat([pred.new_zeros(b, 1, 2), pred], dim=1)  # from the robot
  seg = path[:, 1:] - path[:, :-1]  # [B, N, 2]
  longest = float(seg.norm(dim=-1).max()) if seg.numel() else 0.0
  steps = max(2, int(longest / grid.xy_resolution * samples_per_cell) + 2)
  t = torch.linspace(0, 1, steps, device=pred.device)
  pts = path[:, :-1, None, :] + t[None, None, :, None] * seg[:, :, None, :]
  pi, pj, pin = grid_cells(pts.reshape(b, -1, 2), grid)
  clear = (free[rows[:, None], pi, pj] | ~pin).all(dim=1)
  return {
    "in_traversable": float(on_free.float().mean()),
    "collision_free": float(clear.float().mean()),
  }


def label_ceilings(
  batches, grid: BevGridCfg, valid_channel: int = 3
) -> dict[str, float]:
  """What the frames themselves allow, whatever the model: the ground-truth q_k
  scored like a prediction (``waypoint_scores``: the collision-free ceiling), the
  fraction of cells that are non-traversable, and the fraction of those (and of all
  cells) holding at least one observed point of the cloud.

  Args:
    batches: Frame batches with ``waypoints`` [B, N, 2], ``traversability`` [B, H, W]
      and ``cloud`` [B, P, C] (x, y first; ``valid_channel`` > 0.5 for real points).
    grid: The map's grid.
  """
  wps, travs, seen_all = [], [], []
  for b in batches:
    trav = b["traversability"]
    cloud = b["cloud"].float()
    i, j, inside = grid_cells(cloud[..., :2], grid)
    ok = inside & (cloud[..., valid_channel] > 0.5)
    seen = torch.zeros(trav.shape, dtype=torch.bool, device=trav.device)
    rows = torch.arange(len(cloud), device=trav.device)[:, None].expand_as(i)
    seen[rows[ok], i[ok], j[ok]] = True
    wps.append(b["waypoints"])
    travs.append(trav)
    seen_all.append(seen)
  wp, trav, seen = torch.cat(wps), torch.cat(travs), torch.cat(seen_all)
  blocked = trav < 0.5
  truth = waypoint_scores(wp, trav, grid)
  return {
    "ground_truth_waypoints_in_traversable": truth["in_traversable"],
    "ground_truth_waypoints_collision_free": truth["collision_free"],
    "blocked_fraction": float(blocked.float().mean()),
    "blocked_cells_observed": float(
      (seen & blocked).sum() / blocked.sum().clamp(min=1)
    ),
    "cells_observed": float(seen.float().mean()),
  }
