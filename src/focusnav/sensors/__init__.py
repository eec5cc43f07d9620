"""Sensor code: the only place that talks to MuJoCo Warp directly."""
