"""Kinematic moving obstacles (paper §III-C: "randomly moving robot entities")."""

from focusnav.obstacles.moving import (
  MovingObstacle,
  MovingObstacleCfg,
  make_moving_obstacle_cfgs,
  triangle_wave,
)

__all__ = [
  "MovingObstacle",
  "MovingObstacleCfg",
  "make_moving_obstacle_cfgs",
  "triangle_wave",
]
