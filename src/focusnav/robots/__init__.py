"""Unitree G1 from mjlab's asset zoo, and the sensor mounts (``docs/sensors.md``)."""

from focusnav.robots.g1 import BASE_BODY, D435_MOUNT, MID360_MOUNT, TORSO_BODY, g1_cfg

__all__ = ["BASE_BODY", "D435_MOUNT", "MID360_MOUNT", "TORSO_BODY", "g1_cfg"]
