"""Kinematic moving obstacles (paper §III-C: "randomly moving robot entities").

``trajectories`` is pure torch (the deploy runtime uses it without mjlab); the mjlab
entity classes are imported on first use.
"""

from focusnav.obstacles.trajectories import triangle_wave

__all__ = [
  "MovingObstacle",
  "MovingObstacleCfg",
  "make_moving_obstacle_cfgs",
  "triangle_wave",
]


def __getattr__(name: str):
  if name in ("MovingObstacle", "MovingObstacleCfg", "make_moving_obstacle_cfgs"):
    from focusnav.obstacles import moving

    return getattr(moving, name)
  raise AttributeError(f"module 'focusnav.obstacles' has no attribute {name!r}")
