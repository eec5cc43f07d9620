"""What the robot senses, in two layers.

Pure torch/numpy, usable without a simulator (and by a robot's runtime):
``lidar_pattern`` (the MID-360 scan pattern), ``pinhole`` (the D435i model),
``noise``, ``point_cloud`` (fusion into P_LC), ``delay_line`` (latency and holding),
``map_pattern`` (the privileged map rays).

On the simulation (MuJoCo Warp ray casting through mjlab): ``student_sensors`` (the
simulated LiDAR and depth camera), ``map_sensor`` (per-step map rays), ``raycast``
(batched ray queries), ``static_map`` (the static surface cache), ``group_contact``
(contact checks from the contact list).
"""

from focusnav.sensors.lidar_pattern import Mid360Pattern, Mid360PatternCfg

__all__ = ["Mid360Pattern", "Mid360PatternCfg"]
