"""The episode metrics of one robot, with the training task's definitions
(``focusnav.tasks.nav.mdp.commands.GoalCommand``, ``docs/evaluation.md``), for the
sim2sim runtime. Pure numpy and torch.

- success: the base came within ``success_radius`` of the goal before any failure
  (fall, illegal contact, simulator blow-up); the metrics are final at arrival, as
  the evaluation's (``GoalCommandCfg.end_at_arrival``), and later steps are ignored;
- traverse rate: 1 on success, else 1 - (geodesic distance left / at the start),
  clipped to [0, 1];
- collision frequency: obstacle contact onsets per second, x 100;
- stability: mean S_m (eq. 13) over the steps.
"""

from __future__ import annotations

import numpy as np
import torch

from focusnav.planning.geodesic import distance_from_field
from focusnav.stability import stability_metric


class EpisodeMeter:
  """Accumulates one episode, step by step.

  Args:
    goal_xy: [2] goal, world frame [m].
    tile_center: [2] the tile's centre, world frame [m].
    field: [M, M] geodesic distance to the goal over the tile [m].
    geodesic0: Geodesic start-goal distance [m].
    control_dt: [s].
    success_radius, tile_half, metric_cell, clearance: As the scene's settings.
  """

  def __init__(
    self,
    goal_xy,
    tile_center,
    field: np.ndarray,
    geodesic0: float,
    control_dt: float,
    success_radius: float,
    tile_half: float,
    metric_cell: float,
    clearance: float,
  ) -> None:
    self.goal = np.asarray(goal_xy, dtype=np.float64)[:2]
    self.centre = np.asarray(tile_center, dtype=np.float64)[:2]
    self.field = torch.as_tensor(field, dtype=torch.float32)[None]
    self.geodesic0 = max(float(geodesic0), 1e-3)
    self.dt = control_dt
    self.radius = success_radius
    self.geo = (tile_half, metric_cell, clearance)
    self.steps = 0
    self.reached = False
    self.stability_sum = 0.0
    self.collisions = 0
    self._colliding = False
    self.last_xy = None

  def add(
    self,
    base_xy,
    projected_gravity,
    ang_vel_b,
    obstacle_contact: bool,
    can_arrive: bool = True,
  ) -> None:
    """One step's state: base position [2] (world), gravity [3] and angular velocity
    [3] in the base frame, and whether the robot touches an obstacle; a failure's
    last state is added with ``can_arrive`` False (it counts, but not as an arrival)."""
    if self.reached:  # final at arrival
      return
    xy = np.asarray(base_xy, dtype=np.float64)[:2]
    self.last_xy = xy
    if can_arrive:
      self.reached |= bool(np.linalg.norm(self.goal - xy) < self.radius)
    s_m = stability_metric(
      torch.as_tensor(np.asarray(projected_gravity), dtype=torch.float32)[None],
      torch.as_tensor(np.asarray(ang_vel_b), dtype=torch.float32)[None],
    )
    self.stability_sum += float(s_m[0])
    self.steps += 1
    if obstacle_contact and not self._colliding:
      self.collisions += 1
    self._colliding = obstacle_contact

  def remaining(self, xy) -> float:
    """Geodesic distance left from world point ``xy`` [m]."""
    rel = torch.as_tensor(np.asarray(xy)[:2] - self.centre, dtype=torch.float32)
    goal = torch.as_tensor(self.goal - self.centre, dtype=torch.float32)
    return float(distance_from_field(self.field, rel[None], goal[None], *self.geo)[0])

  def finish(self, failed: bool, steps_run: int | None = None) -> dict[str, float]:
    """The episode's metrics. ``failed``: the episode ended in a failure (one
    after arrival does not count); ``steps_run``: the control steps it ran (its
    duration, as the training task's; default the steps added), up to its arrival
    when it arrived."""
    failed = bool(failed) and not self.reached
    success = self.reached
    if self.last_xy is None:
      progress = 0.0
    else:
      progress = 1.0 - self.remaining(self.last_xy) / self.geodesic0
    traverse = 1.0 if success else min(max(progress, 0.0), 1.0)
    run = self.steps if self.reached or steps_run is None else steps_run
    duration = max(run, 1) * self.dt
    return {
      "success": float(success),
      "success_collision_free": float(success and self.collisions == 0),
      "traverse_rate": traverse,
      "collision_frequency": 100.0 * self.collisions / duration,
      "stability": self.stability_sum / max(self.steps, 1),
      "duration_s": duration,
      "collisions": float(self.collisions),
      "failed": float(failed),
    }
