"""Frames without a walking policy: the robot placed kinematically, the sensors cast.

For each env the base is put at a random free spot of its tile, at standing height
over the ground under it (the default joint pose), with a random yaw and the roll,
pitch, height and body rates a walking gait has (``PlacementCfg``); the goal is put
1.5-6 m away in a random direction inside the tile; every moving obstacle jumps to a
random phase of its motion. Then MuJoCo's kinematics run (``sim.forward``), every
sensor casts a fresh frame with its real pattern and noise (as a reset env does on
its next step), and the observation groups are read: the student's cloud, S_p and c_t,
and the labels I_t, q_k and S_m. No physics step is taken, so no policy is needed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from focusnav.tasks.nav.env_cfgs import DEPTH_SENSOR, GOAL, LIDAR_SENSOR, PROPRIO_TERMS


@dataclass
class PlacementCfg:
  """How the robot is placed for a frame (a walking gait's spread; the paper is silent)."""

  height_std: float = 0.02
  """Base height about standing height [m] (std)."""
  tilt_std_deg: float = 3.0
  """Base roll and pitch [deg] (std each)."""
  rate_std: float = 0.3
  """Base roll and pitch rates [rad/s] (std each; S_m reads them)."""
  edge_margin: float = 1.0
  """Keep the base this far inside its tile [m]."""
  goal_distance: tuple[float, float] = (1.5, 6.0)
  """Goal distance from the base [m]."""
  tries: int = 16
  """Random spots tried per env for one clear of static obstacles."""


def _quat_from_rpy(roll, pitch, yaw) -> torch.Tensor:
  """[K, 4] (w, x, y, z) of intrinsic z-y-x rotations (yaw, then pitch, then roll)."""
  cr, sr = torch.cos(roll / 2), torch.sin(roll / 2)
  cp, sp = torch.cos(pitch / 2), torch.sin(pitch / 2)
  cy, sy = torch.cos(yaw / 2), torch.sin(yaw / 2)
  return torch.stack(
    [
      cr * cp * cy + sr * sp * sy,
      sr * cp * cy - cr * sp * sy,
      cr * sp * cy + sr * cp * sy,
      cr * cp * sy - sr * sp * cy,
    ],
    dim=-1,
  )


def place(env, cfg: PlacementCfg, gen: torch.Generator) -> None:
  """Place every env's robot, goal and moving obstacles (see the module docstring)."""
  command = env.command_manager.get_term(GOAL)
  robot = env.scene["robot"]
  b, dev = env.num_envs, env.device

  def uniform(*shape, lo=0.0, hi=1.0):
    return lo + (hi - lo) * torch.rand(*shape, generator=gen, device=dev)

  def normal(*shape, std=1.0):
    return std * torch.randn(*shape, generator=gen, device=dev)

  half = command.cfg.tile_half - cfg.edge_margin
  centre = env.scene.env_origins[:, :2]
  spots = centre[:, None, :] + uniform(b, cfg.tries, 2, lo=-half, hi=half)
  top, obstacle = command._static_surface(spots)
  free = ~obstacle & torch.isfinite(top)
  pick = torch.where(free.any(dim=1), free.float().argmax(dim=1), 0)
  rows = torch.arange(b, device=dev)
  xy = spots[rows, pick]
  ground = top[rows, pick].nan_to_num(0.0)
  stand = float(robot.cfg.init_state.pos[2])
  yaw = uniform(b, lo=-math.pi, hi=math.pi)
  tilt = math.radians(cfg.tilt_std_deg)
  quat = _quat_from_rpy(normal(b, std=tilt), normal(b, std=tilt), yaw)
  pos = torch.cat([xy, (ground + stand + normal(b, std=cfg.height_std))[:, None]], -1)
  vel = torch.zeros(b, 6, device=dev)
  vel[:, 3:5] = normal(b, 2, std=cfg.rate_std)
  robot.write_root_state_to_sim(torch.cat([pos, quat, vel], dim=-1))
  default = robot.data.default_joint_pos
  robot.write_joint_state_to_sim(default, torch.zeros_like(default))

  # The goal: in a random direction, at most to the tile's edge.
  ids = torch.arange(b, device=dev)
  command.start_w[:, :2] = xy
  command.start_w[:, 2] = ground
  bearing = uniform(b, lo=-math.pi, hi=math.pi)
  direction = torch.stack([bearing.cos(), bearing.sin()], dim=-1)
  dist = uniform(b, lo=cfg.goal_distance[0], hi=cfg.goal_distance[1])
  dist = torch.minimum(dist, command._distance_to_tile_edge(xy, direction, centre))
  env.sim.forward()
  command.start_yaw[:] = yaw
  command.budget_speed[:] = uniform(
    b, lo=command.cfg.speed_range[0], hi=command.cfg.speed_range[1]
  )
  command.set_goal(ids, xy + dist[:, None] * direction)  # T_max of protocol v2
  command.time_left[:] = command.t_max * uniform(b, lo=0.5, hi=1.0)
  command.compute(0.0, ids)  # c_t with this time left

  for name in command.cfg.obstacle_names:
    obstacle = env.scene[name]
    obstacle.set_phase(ids, uniform(b, lo=0.0, hi=2.0))


def capture(env, cfg: PlacementCfg, gen: torch.Generator) -> dict[str, torch.Tensor]:
  """Place (``place``), cast a fresh frame on every sensor, read inputs and labels.

  Returns a dict of [B, ...] tensors: ``cloud`` [B, P, 5] (``focusnav.cloud_layout``),
  ``proprio`` [B, S] (``PROPRIO_TERMS`` concatenated), ``command`` [B, 4],
  ``traversability`` [B, H, W], ``waypoints`` [B, N, 2], ``stability`` [B],
  ``pose`` [B, 7] (base position and quaternion, world frame) and ``terrain`` [B, 2]
  (the tile's level and type).
  """
  place(env, cfg, gen)
  env.sim.forward()
  for name in (LIDAR_SENSOR, DEPTH_SENSOR):
    env.scene[name].reset(None)  # cast on the next sense, as a reset env does
  env.sim.sense()
  return read_frames(env)


def read_frames(env) -> dict[str, torch.Tensor]:
  """The frame fields (see ``capture``) of the env's current state and sensor data:
  after ``capture``'s placement, or after any env step of a roll-out."""
  # compute_group, not compute(): the manager returns its cached step buffer there.
  manager = env.observation_manager
  student = manager.compute_group("student", update_history=False)
  truth = manager.compute_group("ground_truth", update_history=False)
  robot = env.scene["robot"].data
  terrain = env.scene.terrain
  return {
    "cloud": student["cloud"],
    "proprio": torch.cat([student[k] for k in PROPRIO_TERMS], dim=-1),
    "command": student["command"],
    "traversability": truth["traversability"],
    "waypoints": truth["waypoints"],
    "stability": truth["stability"].reshape(-1),
    "pose": torch.cat([robot.root_link_pos_w, robot.root_link_quat_w], dim=-1),
    "terrain": torch.stack([terrain.terrain_levels, terrain.terrain_types], dim=-1),
  }
