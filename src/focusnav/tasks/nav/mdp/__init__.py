"""MDP terms of the navigation tasks."""

from focusnav.tasks.nav.mdp.bias_decay import VelocityBiasDecay
from focusnav.tasks.nav.mdp.commands import GoalCommand, GoalCommandCfg
from focusnav.tasks.nav.mdp.gait_command import GaitCommand, GaitCommandCfg
from focusnav.tasks.nav.mdp.observations import (
  fused_point_cloud,
  ground_truth_waypoints,
  privileged_maps,
  stability,
  traversability_map,
)
from focusnav.tasks.nav.mdp.recorders import GoalTerminalState
from focusnav.tasks.nav.mdp.rewards import (
  obstacle_collision,
  track_target_orientation,
  track_target_position,
)
from focusnav.tasks.nav.mdp.shaping import (
  failed,
  no_moving_termination,
  reaching_target,
  stall,
  velocity_direction,
)
from focusnav.tasks.nav.mdp.terminations import (
  goal_reached,
  goal_time_out,
  state_blow_up,
)

__all__ = [
  "GaitCommand",
  "GaitCommandCfg",
  "GoalCommand",
  "GoalCommandCfg",
  "GoalTerminalState",
  "goal_reached",
  "goal_time_out",
  "obstacle_collision",
  "fused_point_cloud",
  "ground_truth_waypoints",
  "privileged_maps",
  "stability",
  "traversability_map",
  "VelocityBiasDecay",
  "failed",
  "no_moving_termination",
  "reaching_target",
  "stall",
  "velocity_direction",
  "state_blow_up",
  "track_target_orientation",
  "track_target_position",
]
