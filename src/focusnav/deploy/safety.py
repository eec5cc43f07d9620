"""Safety checks between a policy and a robot: what must stop the loop, and what is
clipped, before a joint target is written.

``SafetyMonitor.check_inputs`` refuses stale readings (a watchdog on each reading's
stamp) and a fallen robot (base tilt from the IMU past a limit); ``check_action``
refuses a non-finite action and returns the joint targets clipped to the joint
limits. A refusal raises ``SafetyStop`` naming the reason; the controller loop stops
and holds (``docs/deploy.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from focusnav.deploy.robot import ImuReading


class SafetyStop(RuntimeError):
  """The loop must stop: the message says why."""


@dataclass
class SafetyCfg:
  max_age_s: dict[str, float] | None = None
  """Oldest reading accepted per source [s]; default: joints and IMU 0.05, depth
  0.1, LiDAR 0.2, odometry 0.1."""
  max_tilt_deg: float = 60.0
  """A base tilted further from upright is a fall (the training fall limit)."""
  clip_to_joint_limits: bool = True
  """Clip targets to the joint limits. The training simulator does not (its
  actuators take any target and the limit is a constraint), so a policy that aims
  past a limit moves differently with the clip."""


_DEFAULT_AGE = {
  "joints": 0.05,
  "imu": 0.05,
  "depth": 0.1,
  "lidar": 0.2,
  "odometry": 0.1,
}


def tilt_deg(quat_wxyz: np.ndarray) -> float:
  """Angle between the base's z axis and the world's z axis [deg]."""
  w, x, y, z = (float(v) for v in quat_wxyz)
  n = w * w + x * x + y * y + z * z
  if not math.isfinite(n) or n == 0:
    return math.inf
  # z component of the base z axis in the world: 1 - 2 (x^2 + y^2), unit quaternion.
  cz = 1.0 - 2.0 * (x * x + y * y) / n
  return math.degrees(math.acos(max(-1.0, min(1.0, cz))))


class SafetyMonitor:
  """The checks of one controller loop.

  Args:
    lower, upper: [J] joint limits, action order [rad].
    cfg: Limits of the checks.
  """

  def __init__(
    self, lower: np.ndarray, upper: np.ndarray, cfg: SafetyCfg | None = None
  ):
    self.lower = np.asarray(lower, dtype=np.float64)
    self.upper = np.asarray(upper, dtype=np.float64)
    if self.lower.shape != self.upper.shape or (self.lower > self.upper).any():
      raise ValueError("joint limits: lower and upper must match and lower <= upper")
    self.cfg = cfg or SafetyCfg()
    self.max_age = {**_DEFAULT_AGE, **(self.cfg.max_age_s or {})}

  def check_inputs(self, now: float, stamps: dict[str, float], imu: ImuReading) -> None:
    """Raise ``SafetyStop`` if a reading is older than its limit (or from the future)
    or the robot has fallen."""
    for source, stamp in stamps.items():
      limit = self.max_age.get(source)
      if limit is None:
        raise ValueError(f"no age limit for reading {source!r}")
      age = now - stamp
      if not math.isfinite(age) or age > limit or age < -limit:
        raise SafetyStop(f"stale {source} reading: {age:.3f} s old (limit {limit} s)")
    tilt = tilt_deg(imu.orientation)
    if tilt > self.cfg.max_tilt_deg:
      raise SafetyStop(
        f"fall: base tilted {tilt:.1f} deg (limit {self.cfg.max_tilt_deg} deg)"
      )

  def check_action(self, targets: np.ndarray) -> np.ndarray:
    """Raise ``SafetyStop`` on a non-finite target; return the targets clipped to the
    joint limits."""
    targets = np.asarray(targets, dtype=np.float64)
    if targets.shape != self.lower.shape:
      raise SafetyStop(
        f"action has shape {targets.shape}, the robot {self.lower.shape[0]} joints"
      )
    bad = np.flatnonzero(~np.isfinite(targets))
    if bad.size:
      raise SafetyStop(f"non-finite joint targets at joints {bad.tolist()}")
    if not self.cfg.clip_to_joint_limits:
      return targets
    return np.clip(targets, self.lower, self.upper)
