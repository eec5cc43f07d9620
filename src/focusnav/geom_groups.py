"""Geom groups that separate what the privileged maps, the sensors and the contact
checks see. A leaf module: terrains, obstacles, sensors and tasks all import it.

The G1 uses group 2 for visual meshes and 3 for collision capsules; sites live in 5.
"""

TERRAIN_GROUP = 0
"""Ground: flat, stairs, slopes, gaps, rough boxes."""
PILLAR_GROUP = 1
"""Static obstacles (pillar forest)."""
ROBOT_COLLISION_GROUP = 3
"""mjlab's G1 collision geoms (the student's rays hit them only with
``self_occlusion``)."""
MOVING_OBSTACLE_GROUP = 4
"""Kinematic (mocap) moving obstacles."""
OBSTACLE_GROUPS = (PILLAR_GROUP, MOVING_OBSTACLE_GROUP)
