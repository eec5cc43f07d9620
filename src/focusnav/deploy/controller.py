"""The controller loop: an exported student policy against any ``RobotInterface``.

Each control step it reads the robot, checks the readings (``SafetyMonitor``),
builds the policy's inputs exactly as the student task does (``focusnav.sensors``'s
pure fusion code: LiDAR frame voxelised in the odometry frame around the sensor,
depth back-projected, both moved into the base's yaw frame and cropped to the BEV
grid; S_p from the IMU and encoders; c_t from a goal in the odometry frame), runs
one ONNX step, checks the action and writes the clipped joint targets.

Needs ``onnxruntime``, numpy and torch (for the fusion code); no simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from focusnav.deploy.metadata import DeployMetadata, read_metadata
from focusnav.deploy.robot import RobotInterface
from focusnav.deploy.safety import SafetyCfg, SafetyMonitor
from focusnav.grid import BevGridCfg
from focusnav.sensors.pinhole import depth_to_world
from focusnav.sensors.point_cloud import fuse_point_cloud, lidar_frame_cloud

STUDENT_PROPRIO = ("base_ang_vel", "projected_gravity", "joint_pos", "joint_vel",
                   "actions")  # fmt: skip
"""The S_p terms the controller can build, by their names in the metadata."""


@dataclass
class Goal:
  """Where to go: a point in the odometry frame and the time budget."""

  xyz: np.ndarray
  """[3] goal position, odometry frame [m]."""
  t_max: float
  """Time budget [s] (the command's t_remaining counts it down)."""


def quat_rotate_inverse(q: np.ndarray, v: np.ndarray) -> np.ndarray:
  """v (world) into the frame of unit quaternion q = (w, x, y, z)."""
  w, u = q[0], -np.asarray(q[1:])
  t = 2.0 * np.cross(u, v)
  return v + w * t + np.cross(u, t)


def yaw_of(q: np.ndarray) -> float:
  """Yaw of a (w, x, y, z) quaternion [rad]."""
  w, x, y, z = q
  return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def command_from_goal(
  goal_xyz: np.ndarray, base_pos: np.ndarray, base_quat: np.ndarray, t_left: float
) -> np.ndarray:
  """c_t = [p_x, p_y, e_yaw, t_remaining] (paper §III-B): the goal in the base's yaw
  frame, its bearing, and the time left (clipped at 0)."""
  yaw = yaw_of(base_quat)
  d = np.asarray(goal_xyz[:2], float) - np.asarray(base_pos[:2], float)
  c, s = math.cos(yaw), math.sin(yaw)
  px, py = c * d[0] + s * d[1], -s * d[0] + c * d[1]
  return np.array([px, py, math.atan2(py, px), max(t_left, 0.0)], dtype=np.float32)


class Controller:
  """Runs an exported student (``focusnav export``) on a robot.

  Args:
    onnx_path: The exported policy; its deploy metadata configures everything.
    safety: Limits of the safety checks (default ``SafetyCfg()``).
    check_stamps: Run the watchdog on reading stamps (off only for replaying
      recorded data).
    threads: onnxruntime threads (None: its default, all cores).
  """

  def __init__(
    self,
    onnx_path: str | Path,
    safety: SafetyCfg | None = None,
    check_stamps: bool = True,
    threads: int | None = None,
  ) -> None:
    import onnxruntime as ort

    self.meta: DeployMetadata = read_metadata(onnx_path)
    if self.meta.policy != "student":
      raise ValueError(
        f"{onnx_path} is a {self.meta.policy} policy; the controller runs students"
      )
    options = ort.SessionOptions()
    if threads is not None:
      options.intra_op_num_threads = threads
      options.inter_op_num_threads = 1
    self.session = ort.InferenceSession(
      str(onnx_path), options, providers=["CPUExecutionProvider"]
    )
    inputs = {i.name: i for i in self.session.get_inputs()}
    self.hidden_size = int(inputs["hidden"].shape[1])
    meta = self.meta
    terms = {t.name: t for t in meta.observations if t.group == "student"}
    missing = [t for t in (*STUDENT_PROPRIO, "command", "cloud") if t not in terms]
    if missing:
      raise ValueError(f"{onnx_path}: the policy's observations lack {missing}")
    self.terms = terms
    self.proprio_order = [
      t.name
      for t in meta.observations
      if t.group == "student" and t.name in STUDENT_PROPRIO
    ]
    depth_pixels = meta.depth["width"] * meta.depth["height"]
    self.lidar_max_points = terms["cloud"].shape[0] - depth_pixels
    self.grid = BevGridCfg(**{k: tuple(v) if isinstance(v, list) else v
                              for k, v in meta.grid.items()})  # fmt: skip
    self.k = torch.tensor(meta.depth["intrinsics"], dtype=torch.float32)
    self.scale = np.asarray(meta.action_scale, dtype=np.float32)
    self.offset = np.asarray(meta.action_offset, dtype=np.float32)
    self.default = np.asarray(meta.default_joint_pos, dtype=np.float64)
    self.safety = SafetyMonitor(
      np.asarray(meta.joint_lower), np.asarray(meta.joint_upper), safety
    )
    self.check_stamps = check_stamps
    self.goal: Goal | None = None
    self.reset()

  def reset(self, goal: Goal | None = None) -> None:
    """Start an episode: zero the GRU state and the last action; set the goal."""
    self.hidden = np.zeros((1, self.hidden_size), dtype=np.float32)
    self.last_action = np.zeros(len(self.meta.joint_names), dtype=np.float32)
    self.steps = 0
    self.goal = goal
    self._lidar_key: float | None = None
    self._lidar_cloud: tuple[torch.Tensor, torch.Tensor] | None = None
    self.last_inputs: dict[str, np.ndarray] | None = None
    self.last_outputs: dict[str, np.ndarray] | None = None

  # -- observations --------------------------------------------------------------

  def _term(self, name: str, value: np.ndarray) -> np.ndarray:
    t = self.terms[name]
    out = np.asarray(value, dtype=np.float32)
    if t.clip is not None:
      out = np.clip(out, t.clip[0], t.clip[1])
    if t.scale is not None:
      out = out * np.asarray(t.scale, dtype=np.float32)
    return out

  def _lidar_world(self, scan) -> tuple[torch.Tensor, torch.Tensor]:
    """The scan voxel-downsampled in the odometry frame (once per LiDAR frame)."""
    if self._lidar_key == scan.stamp and self._lidar_cloud is not None:
      return self._lidar_cloud
    lidar = self.meta.lidar
    pts = torch.as_tensor(np.asarray(scan.points), dtype=torch.float32)
    rot = torch.as_tensor(np.asarray(scan.sensor_rot), dtype=torch.float32)
    pos = torch.as_tensor(np.asarray(scan.sensor_pos), dtype=torch.float32)
    hits = pos + pts @ rot.T
    cloud = lidar_frame_cloud(
      hits[None],
      torch.ones(1, hits.shape[0], dtype=torch.bool),
      pos[None],
      lidar["cloud_radius"],
      lidar["voxel_size"],
      lidar["cloud_max_points"],
    )
    self._lidar_key, self._lidar_cloud = scan.stamp, cloud
    return cloud

  def inputs(self, robot: RobotInterface) -> dict[str, np.ndarray]:
    """The policy's inputs from the robot's readings (batch 1), after the checks."""
    joints, imu, odom = robot.joint_state(), robot.imu(), robot.odometry()
    scan, depth = robot.lidar(), robot.depth()
    if self.check_stamps:
      stamps = {"joints": joints.stamp, "imu": imu.stamp, "odometry": odom.stamp,
                "lidar": scan.stamp, "depth": depth.stamp}  # fmt: skip
      self.safety.check_inputs(robot.now(), stamps, imu)
    gravity = quat_rotate_inverse(np.asarray(imu.orientation), np.array([0, 0, -1.0]))
    values = {
      "base_ang_vel": imu.angular_velocity,
      "projected_gravity": gravity,
      "joint_pos": np.asarray(joints.position) - self.default,
      "joint_vel": joints.velocity,
      "actions": self.last_action,
    }
    proprio = np.concatenate([self._term(n, values[n]) for n in self.proprio_order])
    if self.goal is None:
      raise RuntimeError("no goal: call reset(goal) before stepping")
    t_left = self.goal.t_max - self.steps * self.meta.control_dt
    command = self._term(
      "command",
      command_from_goal(self.goal.xyz, odom.position, odom.orientation, t_left),
    )
    lidar_w, lidar_ok = self._lidar_world(scan)
    img = torch.as_tensor(np.asarray(depth.depth), dtype=torch.float32)[None]
    cam_rot = torch.as_tensor(np.asarray(depth.cam_rot), dtype=torch.float32)
    cam_pos = torch.as_tensor(np.asarray(depth.cam_pos), dtype=torch.float32)
    depth_w, depth_ok = depth_to_world(img, self.k, cam_pos[None], cam_rot[None])
    base = torch.as_tensor(np.asarray(odom.position), dtype=torch.float32)[None]
    yaw = torch.tensor([yaw_of(np.asarray(odom.orientation))], dtype=torch.float32)
    cloud = fuse_point_cloud(
      lidar_w, lidar_ok, depth_w, depth_ok, base, yaw, self.grid,
      self.lidar_max_points,
    )  # fmt: skip
    return {
      "points": cloud.points.numpy(),
      "mask": cloud.mask.numpy(),
      "source": cloud.source.numpy(),
      "proprio": proprio[None].astype(np.float32),
      "command": command[None].astype(np.float32),
      "hidden": self.hidden,
    }

  # -- the loop ------------------------------------------------------------------

  def step(self, robot: RobotInterface) -> np.ndarray:
    """One control step: read, check, infer, write. Returns the joint targets [J].

    Raises:
      SafetyStop: A check failed; nothing was written this step.
    """
    feeds = self.inputs(robot)
    names = [o.name for o in self.session.get_outputs()]
    outs = dict(zip(names, self.session.run(None, feeds), strict=True))
    action = outs["actions"][0]
    targets = self.safety.check_action(action * self.scale + self.offset)
    robot.write_joint_targets(targets)
    self.hidden = outs["hidden_out"]
    self.last_action = action.astype(np.float32)
    self.steps += 1
    self.last_inputs, self.last_outputs = feeds, outs
    return targets
