"""MDP terms of the navigation tasks."""

from focusnav.tasks.nav.mdp.commands import GoalCommand, GoalCommandCfg
from focusnav.tasks.nav.mdp.observations import privileged_maps
from focusnav.tasks.nav.mdp.rewards import (
  obstacle_collision,
  track_target_orientation,
  track_target_position,
)
from focusnav.tasks.nav.mdp.terminations import goal_time_out, state_blow_up

__all__ = [
  "GoalCommand",
  "GoalCommandCfg",
  "goal_time_out",
  "obstacle_collision",
  "privileged_maps",
  "state_blow_up",
  "track_target_orientation",
  "track_target_position",
]
