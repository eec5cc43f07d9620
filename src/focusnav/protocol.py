"""The episode protocol shared by training and evaluation (``docs/evaluation.md``).

One definition of what an episode asks of the robot: how much time it gets to reach
its goal and how slippery its feet are. Its name goes into every evaluation's
identity, so records of two protocols never meet in one folder or one table.

Protocol v2 (this one):

- Time budget ``T_max = L_geo / v + |bearing_0| / omega_turn + slack``, rounded up to
  the env step, with ``L_geo`` the geodesic length of the static world's path from
  the start to the goal, ``bearing_0`` the goal's bearing in the robot's yaw frame at
  the start, ``v ~ U[0.4, 0.6]`` m/s, ``omega_turn = 1`` rad/s and 1 s of slack. No
  episode asks more than 0.6 m/s along its path on average.
- Foot friction ``U[0.5, 1.25]`` (the range the locomotion prior was trained on).

Protocol v1 (superseded) used the straight line, ``v ~ U[0.4, 1.0]``, 2 s of slack,
no turning time, and mjlab's foot friction ``U[0.3, 1.2]``.
"""

from __future__ import annotations

import torch

PROTOCOL = "v2"
"""Name of the protocol, recorded in every evaluation's identity and table footnote."""

SPEED_RANGE = (0.4, 0.6)
"""v of the time budget [m/s]: Gallant's 10 s for goals 4.0-4.47 m away is 0.40-0.45
m/s on average, and its stall penalty accepts 0.4-0.8 m/s; the prior walks at up to
about 0.7 m/s."""
TURN_RATE = 1.0
"""omega_turn of the time budget [rad/s]: the prior turns at up to 1 rad/s."""
TIME_SLACK = 1.0
"""Slack of the time budget [s]."""
FOOT_FRICTION_RANGE = (0.5, 1.25)
"""Sliding friction of the G1's feet (absolute; the feet's friction takes priority
over the ground's 1.0): holosoma trained its G1 prior on U[0.5, 1.25]; mjlab's
default U[0.3, 1.2] reaches below anything the prior saw."""


def time_budget(
  path_length: torch.Tensor,
  bearing: torch.Tensor,
  speed: torch.Tensor,
  step_dt: float,
  turn_rate: float = TURN_RATE,
  slack: float = TIME_SLACK,
) -> torch.Tensor:
  """T_max [B] [s] of protocol v2, a whole number of env steps.

  Args:
    path_length: [B] geodesic length of the path from the start to the goal [m].
    bearing: [B] the goal's bearing in the robot's yaw frame at the start [rad]
      (wrapped into [-pi, pi] here).
    speed: [B] the episode's v [m/s].
    step_dt: The env step [s]; T_max is rounded up to a multiple of it, so that the
      episode's last state is the one at T_max.
    turn_rate: omega_turn [rad/s].
    slack: Extra time [s].
  """
  wrapped = torch.atan2(torch.sin(bearing), torch.cos(bearing))
  raw = path_length / speed + wrapped.abs() / turn_rate + slack
  return torch.ceil(raw / step_dt - 1e-6) * step_dt


def required_speed(path_length: torch.Tensor, t_max: torch.Tensor) -> torch.Tensor:
  """[B] average speed along the path an episode asks for, turning left out [m/s]."""
  return path_length / t_max.clamp(min=1e-6)


def check_protocol(stored: str | None, where: str) -> None:
  """Refuse records of another protocol (None: written before protocols had a
  name, i.e. v1)."""
  name = stored or "v1"
  if name != PROTOCOL:
    raise ValueError(
      f"{where} holds records of protocol {name}; this is protocol {PROTOCOL} "
      "(docs/evaluation.md): the two are never mixed, use another --out"
    )
