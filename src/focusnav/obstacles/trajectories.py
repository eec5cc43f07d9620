"""Random obstacle segments inside an env tile, some crossing the robot-goal line."""

from __future__ import annotations

import math

import torch


def triangle_wave(s: torch.Tensor) -> torch.Tensor:
  """Back-and-forth fraction in [0, 1]: 0 -> 1 for s in [0, 1], 1 -> 0 for [1, 2]."""
  s = torch.remainder(s, 2.0)
  return torch.where(s <= 1.0, s, 2.0 - s)


def sample_segments(
  robot_xy: torch.Tensor,
  goal_xy: torch.Tensor,
  tile_center_xy: torch.Tensor,
  tile_half: float,
  radius: float,
  cross_prob: float = 0.5,
  half_length_range: tuple[float, float] = (1.0, 3.0),
  clearance: float = 0.8,
) -> tuple[torch.Tensor, torch.Tensor]:
  """Sample one segment per env, world frame.

  Args:
    robot_xy: [K, 2] robot position at episode start.
    goal_xy: [K, 2] goal position.
    tile_center_xy: [K, 2] centre of each env's tile.
    tile_half: Half side of the tile [m]; segments stay ``radius`` inside it.
    radius: Obstacle footprint radius [m].
    cross_prob: Probability that the segment's midpoint lies on the robot-goal line
      (and its direction is within 45 deg of perpendicular to it).
    half_length_range: Range of the segment's half length [m].
    clearance: The start point is at least ``radius + clearance`` from the robot.

  Returns:
    (start [K, 2], end [K, 2]), both inside the tile.
  """
  k = robot_xy.shape[0]
  dev = robot_xy.device
  line = goal_xy - robot_xy
  crossing = torch.rand(k, device=dev) < cross_prob
  u = torch.empty(k, device=dev).uniform_(0.3, 0.9)
  mid_line = robot_xy + u.unsqueeze(-1) * line
  mid_free = tile_center_xy + torch.empty(k, 2, device=dev).uniform_(-1, 1) * tile_half
  mid = torch.where(crossing.unsqueeze(-1), mid_line, mid_free)

  line_yaw = torch.atan2(line[:, 1], line[:, 0])
  perp = (
    line_yaw + math.pi / 2 + torch.empty(k, device=dev).uniform_(-1, 1) * math.pi / 4
  )
  free = torch.empty(k, device=dev).uniform_(-math.pi, math.pi)
  yaw = torch.where(crossing, perp, free)
  direction = torch.stack([torch.cos(yaw), torch.sin(yaw)], dim=-1)
  half_len = torch.empty(k, 1, device=dev).uniform_(*half_length_range)

  lo = tile_center_xy - (tile_half - radius)
  hi = tile_center_xy + (tile_half - radius)
  start = torch.maximum(torch.minimum(mid - half_len * direction, hi), lo)
  end = torch.maximum(torch.minimum(mid + half_len * direction, hi), lo)

  # Never start on top of the robot: begin at whichever end is farther from it.
  too_close = (start - robot_xy).norm(dim=-1) < radius + clearance
  swap = too_close & ((end - robot_xy).norm(dim=-1) > (start - robot_xy).norm(dim=-1))
  start, end = (
    torch.where(swap.unsqueeze(-1), end, start),
    torch.where(swap.unsqueeze(-1), start, end),
  )
  return start, end
