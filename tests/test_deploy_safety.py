"""Safety checks of the controller loop: stale data, a fall, NaN actions, limits."""

import math

import numpy as np
import pytest

from focusnav.deploy.robot import ImuReading, JointState, RobotInterface
from focusnav.deploy.safety import SafetyCfg, SafetyMonitor, SafetyStop, tilt_deg

LOWER = np.array([-1.0, -0.5, 0.0])
UPPER = np.array([1.0, 0.5, 2.0])
UPRIGHT = np.array([1.0, 0.0, 0.0, 0.0])


def imu(quat=UPRIGHT, stamp=10.0):
  return ImuReading(angular_velocity=np.zeros(3), orientation=quat, stamp=stamp)


def about_x(deg: float) -> np.ndarray:
  h = math.radians(deg) / 2
  return np.array([math.cos(h), math.sin(h), 0.0, 0.0])


def test_tilt_by_hand():
  assert tilt_deg(UPRIGHT) == pytest.approx(0.0)
  assert tilt_deg(about_x(30.0)) == pytest.approx(30.0)
  assert tilt_deg(2.0 * about_x(75.0)) == pytest.approx(75.0)  # not normalised
  # Yaw alone is no tilt.
  h = math.radians(80.0) / 2
  assert tilt_deg(np.array([math.cos(h), 0.0, 0.0, math.sin(h)])) == pytest.approx(0)
  assert tilt_deg(np.array([np.nan, 0, 0, 0])) == math.inf


def test_fresh_upright_inputs_pass_and_targets_are_clipped():
  mon = SafetyMonitor(LOWER, UPPER)
  mon.check_inputs(10.0, {"joints": 9.99, "imu": 9.99, "lidar": 9.85}, imu())
  out = mon.check_action(np.array([2.0, -0.2, -3.0]))
  np.testing.assert_allclose(out, [1.0, -0.2, 0.0])


def test_stale_data_trips_the_watchdog():
  mon = SafetyMonitor(LOWER, UPPER, SafetyCfg(max_age_s={"lidar": 0.15}))
  with pytest.raises(SafetyStop, match=r"stale lidar reading: 0\.160 s old"):
    mon.check_inputs(10.0, {"joints": 9.99, "lidar": 9.84}, imu())
  with pytest.raises(SafetyStop, match="stale joints"):
    mon.check_inputs(10.0, {"joints": 9.9}, imu())
  with pytest.raises(SafetyStop, match="stale imu"):
    mon.check_inputs(10.0, {"imu": 10.5}, imu())  # a clock that jumped
  with pytest.raises(ValueError, match="no age limit"):
    mon.check_inputs(10.0, {"sonar": 10.0}, imu())


def test_a_fall_trips_the_monitor():
  mon = SafetyMonitor(LOWER, UPPER)
  mon.check_inputs(10.0, {}, imu(about_x(59.0)))
  with pytest.raises(SafetyStop, match=r"fall: base tilted 61\.0 deg"):
    mon.check_inputs(10.0, {}, imu(about_x(61.0)))


def test_nan_or_misshapen_actions_trip_the_monitor():
  mon = SafetyMonitor(LOWER, UPPER)
  with pytest.raises(SafetyStop, match=r"non-finite joint targets at joints \[1\]"):
    mon.check_action(np.array([0.0, np.nan, 0.0]))
  with pytest.raises(SafetyStop, match="shape"):
    mon.check_action(np.zeros(4))
  with pytest.raises(ValueError, match="lower <= upper"):
    SafetyMonitor(UPPER, LOWER)


def test_a_fake_robot_satisfies_the_interface():
  class Fake:
    def now(self):
      return 0.0

    def joint_state(self):
      return JointState(np.zeros(3), np.zeros(3), 0.0)

    def imu(self):
      return imu(stamp=0.0)

    def lidar(self): ...

    def depth(self): ...

    def odometry(self): ...

    def write_joint_targets(self, targets): ...

  assert isinstance(Fake(), RobotInterface)
  assert not isinstance(object(), RobotInterface)
