"""Sensor code: the only place that talks to MuJoCo Warp directly.

``Mid360Pattern`` (LiDAR scan pattern), the pinhole depth model, noise and point-cloud
fusion are pure torch/numpy; ``student_sensors`` holds the simulated LiDAR and depth
camera, ``map_sensor`` the privileged map rays, ``group_contact`` contact checks.
"""

from focusnav.sensors.lidar_pattern import Mid360Pattern, Mid360PatternCfg

__all__ = ["Mid360Pattern", "Mid360PatternCfg"]
