"""What a controller needs from a robot, simulated or real: ``RobotInterface``.

A sim2sim runtime and a hardware adapter implement the same protocol, so the
controller loop that runs an exported policy is the same code against both. Every
reading carries the time it was taken (``stamp`` on the interface's clock), which the
safety checks use to refuse stale data (``focusnav.deploy.safety``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass
class JointState:
  position: np.ndarray
  """[J] joint angles, action order [rad]."""
  velocity: np.ndarray
  """[J] joint velocities, action order [rad/s]."""
  stamp: float
  """When it was read [s, interface clock]."""


@dataclass
class ImuReading:
  angular_velocity: np.ndarray
  """[3] gyro, base (pelvis) frame [rad/s]."""
  orientation: np.ndarray
  """[4] base orientation quaternion (w, x, y, z) in the odometry frame."""
  stamp: float


@dataclass
class LidarScan:
  points: np.ndarray
  """[N, 3] returns in the LiDAR's own frame [m]."""
  stamp: float
  sensor_pos: np.ndarray
  """[3] the LiDAR's position at capture in the odometry frame [m] (on the G1:
  Fast-LIO's LiDAR pose)."""
  sensor_rot: np.ndarray
  """[3, 3] its orientation at capture (columns: sensor axes in the odometry frame)."""


@dataclass
class DepthImage:
  depth: np.ndarray
  """[H, W] z-depth [m], 0 where invalid."""
  stamp: float
  cam_pos: np.ndarray
  """[3] the camera's position at capture in the odometry frame [m] (on the G1: the
  odometry pose, the waist's forward kinematics and the mount)."""
  cam_rot: np.ndarray
  """[3, 3] the camera *link* frame's axes (x forward, y left, z up) at capture."""


@dataclass
class Odometry:
  position: np.ndarray
  """[3] base position in the odometry frame [m] (Fast-LIO on the robot)."""
  orientation: np.ndarray
  """[4] base orientation (w, x, y, z) in the odometry frame."""
  stamp: float


@runtime_checkable
class RobotInterface(Protocol):
  """Read the robot's state and sensors, write joint targets, tell the time."""

  def now(self) -> float:
    """The interface's clock [s]."""
    ...

  def joint_state(self) -> JointState: ...

  def imu(self) -> ImuReading: ...

  def lidar(self) -> LidarScan: ...

  def depth(self) -> DepthImage: ...

  def odometry(self) -> Odometry: ...

  def write_joint_targets(self, targets: np.ndarray) -> None:
    """[J] position targets for the joints' PD loops, action order [rad]."""
    ...
