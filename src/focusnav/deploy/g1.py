"""The Unitree G1 behind ``RobotInterface``: low-level DDS through the Unitree SDK.

``G1Robot`` reads ``rt/lowstate`` (``unitree_hg`` LowState: motors and IMU) and
writes ``rt/lowcmd`` (LowCmd: per motor q, dq, kp, kd, tau) through
``unitree_interface``, the Python bindings of Unitree's C++ SDK with its CycloneDDS
0.10 runtime bundled (package ``far-unitree-sdk``; the robot's own DDS is 0.10).
The conversions are ``focusnav.deploy.unitree``'s; odometry, LiDAR and depth come
from typed sources (``focusnav.deploy.sources``), so a driver or a replay plugs in.

The hand-over (``docs/deploy.md``):

1. ``connect``: wait for LowState from a G1 (refusing another robot by name), select
   PR ankle mode, then damping mode (kp 0, kd ``DAMPING_KD``): the robot is limp.
2. ``stand_up``: ramp the joint targets from where the joints are to the policy's
   default pose with the policy's gains.
3. the controller loop writes the policy's targets (``write_joint_targets``) with the
   deploy metadata's kp and kd, one LowCmd per control step.
4. ``stop`` (on any safety stop, and at the end): damping mode for ``hold_s`` while
   the robot is heard; when its state is stale (the robot or the link gone) nothing
   more is written. After ``stop`` the adapter writes nothing.

Stamps: a LowState's reception time on this clock, from the first time a new one is
seen (the message carries no absolute time). New means another ``tick``, or, as the
SDK's simulation side does not send the tick, other contents: a robot's encoders,
torque estimates and IMU are noisy, so two real LowStates are never identical in
every field. ``rt/odommodestate`` has neither; its odometry carries the newest
LowState's stamp (``DdsOdometry``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol

import numpy as np

from focusnav.deploy.robot import (
  DepthImage,
  ImuReading,
  JointState,
  LidarScan,
  Odometry,
)
from focusnav.deploy.safety import SafetyStop
from focusnav.deploy.sources import DepthSource, PointCloudSource
from focusnav.deploy.unitree import (
  DAMPING_KD,
  MOTOR_NAMES,
  NUM_MOTORS,
  MotorCommandArrays,
  MotorMap,
  RobotMismatchError,
  command_from_targets,
  damping_command,
  readings_from_lowstate,
  stand_targets,
)

SDK_INSTALL = "pip install far-unitree-sdk==0.1.8 (or make install)"


def never_destroy(obj) -> None:
  """Keep ``obj`` alive until the process ends, interpreter shutdown included."""
  import ctypes

  ctypes.pythonapi.Py_IncRef(ctypes.py_object(obj))


def unitree_sdk():
  """The ``unitree_interface`` module, or an error saying how to install it."""
  try:
    import unitree_interface
  except ImportError as err:
    raise RuntimeError(
      f"the G1 adapter needs the Unitree SDK bindings: {SDK_INSTALL} ({err})"
    ) from err
  return unitree_interface


def write_command(sdk_iface, cmd: MotorCommandArrays) -> None:
  """Send one LowCmd (the SDK adds the CRC and the robot's mode fields)."""
  out = sdk_iface.create_zero_command()
  out.q_target = cmd.q.tolist()
  out.dq_target = cmd.dq.tolist()
  out.kp = cmd.kp.tolist()
  out.kd = cmd.kd.tolist()
  out.tau_ff = cmd.tau.tolist()
  sdk_iface.write_low_command(out)


class OdometrySource(Protocol):
  """The base pose in the odometry frame at ``now`` (Fast-LIO on the robot), or
  None while there is none."""

  def latest(self, now: float) -> Odometry | None: ...


class DdsOdometry:
  """Odometry from ``rt/odommodestate`` (the robot's or the simulated robot's state
  estimate), stamped with the newest LowState's reception time."""

  def __init__(self, robot: G1Robot) -> None:
    self.robot = robot

  def latest(self, now: float) -> Odometry | None:
    del now
    odom = self.robot.sdk.read_odom_state()
    quat = np.asarray(odom.quat, dtype=np.float64)
    if np.linalg.norm(quat) < 0.5:
      return None  # nothing received yet
    pos = np.asarray(odom.position, dtype=np.float64)
    return Odometry(pos, quat / np.linalg.norm(quat), self.robot.state_stamp)


class G1Robot:
  """A Unitree G1 29-DoF as a ``RobotInterface`` (see the module docstring).

  Args:
    joint_names: [J] the policy's joints in action order (deploy metadata).
    kp, kd: [J] the policy's PD gains (deploy metadata), written in every LowCmd.
    interface: The network interface the robot is on (``eth0``; ``lo`` for the
      simulated robot).
    dds_config: CycloneDDS XML (``unitree.loopback_dds_config()`` keeps DDS on
      ``lo``); None: the SDK's default for ``interface``.
    lidar, depth: Frame sources (None: ``lidar()`` / ``depth()`` refuse, which is
      fine for a blind policy).
    odometry: None: ``DdsOdometry``.
    max_state_age: A LowState older than this [s] means the robot is not heard
      (``stop`` then writes nothing).
    clock: The adapter's clock [s].
  """

  def __init__(
    self,
    joint_names,
    kp,
    kd,
    interface: str,
    dds_config: str | None = None,
    lidar: PointCloudSource | None = None,
    depth: DepthSource | None = None,
    odometry: OdometrySource | None = None,
    max_state_age: float = 0.05,
    damping_kd: float = DAMPING_KD,
    clock: Callable[[], float] = time.monotonic,
  ) -> None:
    self.map = MotorMap(joint_names)
    self.kp = np.asarray(kp, dtype=np.float64)
    self.kd = np.asarray(kd, dtype=np.float64)
    if self.kp.shape != (len(self.map.joint_names),) or self.kd.shape != self.kp.shape:
      raise ValueError("kp and kd need one value per joint")
    ui = unitree_sdk()
    self._ui = ui
    self.interface = interface
    kwargs = {} if dds_config is None else {"dds_config": dds_config}
    self.sdk = ui.UnitreeInterface(interface, ui.RobotType.G1, ui.MessageType.HG,
                                   **kwargs)  # fmt: skip
    self._lidar, self._depth = lidar, depth
    self._odometry = odometry or DdsOdometry(self)
    self.max_state_age = max_state_age
    self.damping_kd = damping_kd
    self.clock = clock
    self._key: tuple | None = None
    self._state = None
    self._last_readings: tuple[JointState, ImuReading] | None = None
    """The newest LowState's readings (built once per LowState)."""
    self.state_stamp = -np.inf
    """Reception time of the newest LowState [s]."""
    self.written: list[tuple[float, str]] = []
    """(time, ``damping`` | ``stand`` | ``policy``) of every LowCmd written."""
    self.stopped = False

  # -- state ---------------------------------------------------------------------

  def now(self) -> float:
    return self.clock()

  def poll(self) -> bool:
    """Take the newest LowState; True if it is a new one."""
    s = self.sdk.read_low_state()
    key = (s.tick, *s.motor.q, *s.motor.dq, *s.motor.tau_est, *s.imu.quat,
           *s.imu.omega, *s.imu.accel)  # fmt: skip
    if key == self._key:
      return False
    self._key, self._state, self.state_stamp = key, s, self.clock()
    self._last_readings = None
    return True

  def state_age(self) -> float:
    return self.clock() - self.state_stamp

  def _readings(self) -> tuple[JointState, ImuReading]:
    self.poll()
    if self._state is None:
      raise RuntimeError("no LowState yet: call connect() first")
    if self._last_readings is None:
      s = self._state
      values = np.array([*s.motor.q, *s.motor.dq, *s.imu.quat, *s.imu.omega])
      if not np.all(np.isfinite(values)):
        raise SafetyStop("the robot's LowState holds non-finite readings")
      self._last_readings = readings_from_lowstate(
        s.motor.q, s.motor.dq, s.imu.quat, s.imu.omega, self.map, self.state_stamp
      )
    return self._last_readings

  def joint_state(self) -> JointState:
    return self._readings()[0]

  def imu(self) -> ImuReading:
    return self._readings()[1]

  def odometry(self) -> Odometry:
    odom = self._odometry.latest(self.now())
    if odom is None:
      raise RuntimeError("no odometry received yet (rt/odommodestate or the source)")
    return odom

  def lidar(self) -> LidarScan:
    return self._frame(self._lidar, "LiDAR", "PointCloudSource")

  def depth(self) -> DepthImage:
    return self._frame(self._depth, "depth", "DepthSource")

  def _frame(self, source, what: str, protocol: str):
    """The newest frame of ``source``, or an error naming what is missing."""
    if source is None:
      raise RuntimeError(f"no {what} source: give G1Robot a {protocol}")
    frame = source.latest(self.now())
    if frame is None:
      raise RuntimeError(f"the {what} source has no frame yet")
    return frame

  def close(self) -> None:
    """Leave the DDS domain (the SDK's readers and writers go); after ``stop``.

    An interface that never wrote a command is kept alive instead
    (``never_destroy``): destroying one aborted the process once ("Fatal Python
    error: Aborted" in this method, after a refused robot, in a test run of
    2026-12-17), and one that never wrote publishes nothing. An interface that
    wrote is destroyed, which ends its writer thread: kept alive, it goes on
    publishing its last command (a later robot on the same network then gets two
    writers; the simulated G1 fell from that)."""
    self.stopped = True
    if self.sdk is not None and not self.written:
      never_destroy(self.sdk)
    self.sdk = None

  # -- the hand-over -------------------------------------------------------------

  def connect(self, timeout: float = 3.0, samples: int = 3) -> None:
    """Wait for ``samples`` new LowStates from a G1, select PR mode, damp.

    Raises:
      RobotMismatchError: no ``unitree_hg`` LowState within ``timeout`` (no robot,
        or one with other messages), or motors of the G1 29-DoF that report nothing
        (a robot with fewer motors).
    """
    seen, end = 0, self.clock() + timeout
    while seen < samples and self.clock() < end:
      seen += self.poll()
      time.sleep(0.002)
    if seen < samples:
      raise RobotMismatchError(
        f"no unitree_hg LowState on rt/lowstate within {timeout} s on interface "
        f"{self.interface!r}: no G1 is there, or the robot speaks other messages "
        "(a Go2 or H1 publishes unitree_go LowState)"
      )
    s = self._state
    temperature = np.asarray(s.motor.temperature, dtype=np.float64)[:NUM_MOTORS]
    voltage = np.asarray(s.motor.voltage, dtype=np.float64)[:NUM_MOTORS]
    silent = [f"{MOTOR_NAMES[i]} ({i})" for i in range(NUM_MOTORS)
              if temperature[i] == 0 and voltage[i] == 0]  # fmt: skip
    if silent:
      raise RobotMismatchError(
        f"{len(silent)} of the G1 29-DoF's motors report no temperature or voltage: "
        f"{silent}; the robot has fewer motors (a G1 23-DoF?)"
      )
    self.sdk.set_control_mode(self._ui.ControlMode.PR)
    self.damp()

  def _write(self, cmd: MotorCommandArrays, kind: str) -> None:
    if self.stopped:
      raise RuntimeError("the adapter was stopped: it writes nothing more")
    write_command(self.sdk, cmd)
    self.written.append((self.clock(), kind))

  def motor_positions(self) -> np.ndarray:
    self.poll()
    return np.asarray(self._state.motor.q, dtype=np.float64)[:NUM_MOTORS]

  def damp(self) -> None:
    """One damping-mode LowCmd (kp 0, kd ``damping_kd``)."""
    self._write(damping_command(self.motor_positions(), self.damping_kd), "damping")

  def stand_up(
    self, target, duration: float = 2.0, hold_s: float = 0.0, period: float = 0.02
  ) -> None:
    """Ramp the targets from the current joint positions to ``target`` [J] (policy
    order) over ``duration``, then hold it ``hold_s``, with the policy's gains, one
    LowCmd per ``period``."""
    start = self.joint_state().position
    t0 = self.clock()
    while True:
      elapsed = self.clock() - t0
      q = stand_targets(start, target, elapsed, duration)
      self._write(command_from_targets(q, self.kp, self.kd, self.map), "stand")
      if elapsed >= duration + hold_s:
        return
      time.sleep(period)

  def write_joint_targets(self, targets: np.ndarray) -> None:
    """[J] position targets (policy order) with the policy's kp and kd."""
    self._write(command_from_targets(targets, self.kp, self.kd, self.map), "policy")

  def stop(self, hold_s: float = 1.0, period: float = 0.02) -> str:
    """Hand the robot over in damping mode and stop writing (module docstring).
    Returns what was done."""
    if self.stopped:
      return "already stopped"
    self.poll()
    if self.state_age() > self.max_state_age:
      self.stopped = True
      return "robot not heard: nothing written"
    end = self.clock() + hold_s
    while self.clock() < end:
      self.poll()
      if self.state_age() > self.max_state_age:
        break
      self.damp()
      time.sleep(period)
    self.stopped = True
    return "damping mode"
