"""How far the traversability labels agree with the points they are learned from.

A point of the fused cloud that lies on an obstacle's surface should fall in a cell
that I_t calls non-traversable; one that falls in a free cell asks the decoder to call
the same evidence free and blocked at once. These functions find which points lie on
an obstacle (by the signed distance to each obstacle geom, known in simulation) and
count, per obstacle kind, the share that falls in free cells. Pure torch.
"""

from __future__ import annotations

import torch

from focusnav.grid import BevGridCfg
from focusnav.perception.metrics import grid_cells

KINDS = ("pillar", "static_box", "moving_cylinder", "moving_box")
"""Obstacle kinds, in the order of their ids (-1: no obstacle)."""


def cylinder_sdf(
  points: torch.Tensor, centre: torch.Tensor, radius: torch.Tensor, half: torch.Tensor
) -> torch.Tensor:
  """[P, G] signed distance of points [P, 3] to upright cylinders (centres [G, 3],
  radii [G], half heights [G]) [m]; negative inside."""
  d = points[:, None, :] - centre[None]  # [P, G, 3]
  radial = d[..., :2].norm(dim=-1) - radius
  vertical = d[..., 2].abs() - half
  outside = torch.stack([radial, vertical], dim=-1).clamp(min=0.0).norm(dim=-1)
  inside = torch.maximum(radial, vertical).clamp(max=0.0)
  return outside + inside


def box_sdf(
  points: torch.Tensor, centre: torch.Tensor, rot: torch.Tensor, half: torch.Tensor
) -> torch.Tensor:
  """[P, G] signed distance of points [P, 3] to boxes (centres [G, 3], rotations
  [G, 3, 3] box-to-world, half extents [G, 3]) [m]; negative inside."""
  d = points[:, None, :] - centre[None]  # [P, G, 3]
  local = torch.einsum("gji,pgj->pgi", rot, d)  # R^T d
  q = local.abs() - half[None]
  outside = q.clamp(min=0.0).norm(dim=-1)
  inside = q.max(dim=-1).values.clamp(max=0.0)
  return outside + inside


def agreement_counts(
  kind: torch.Tensor,
  points_yaw: torch.Tensor,
  valid: torch.Tensor,
  traversability: torch.Tensor,
  grid: BevGridCfg,
) -> dict[str, dict[str, int]]:
  """Per obstacle kind: how many valid points on it fall inside the map, and how many
  of those in a cell labelled traversable.

  Args:
    kind: [B, P] obstacle kind id of each point (``KINDS``; -1: none).
    points_yaw: [B, P, 3] points in the robot's yaw frame [m].
    valid: [B, P] bool.
    traversability: [B, H, W] I_t (1 traversable).
    grid: The maps' grid.

  Returns:
    {kind: {"points": n, "in_free": m}} for every kind of ``KINDS``.
  """
  i, j, inside = grid_cells(points_yaw[..., :2], grid)
  rows = torch.arange(kind.shape[0], device=kind.device)[:, None].expand_as(i)
  free = traversability[rows, i, j] > 0.5
  use = valid & inside
  out = {}
  for k, name in enumerate(KINDS):
    on = use & (kind == k)
    out[name] = {"points": int(on.sum()), "in_free": int((on & free).sum())}
  return out


def merge_counts(total: dict, add: dict) -> dict:
  """``total`` plus ``add`` (both as ``agreement_counts`` returns), in place."""
  for name, c in add.items():
    t = total.setdefault(name, {k: 0 for k in c})
    for k, v in c.items():
      t[k] = t.get(k, 0) + v
  return total
