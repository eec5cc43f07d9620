"""Warp's log level: its per-module load lines hidden unless asked for."""

from __future__ import annotations

import os

VERBOSE_ENV = "FOCUSNAV_VERBOSE"
"""Set to 1 to keep Warp's info lines (one "Module ... load on device" per kernel
module and device, every run)."""


def quiet_warp() -> None:
  """Raise Warp's log level to warnings (its warnings and errors still print), unless
  ``FOCUSNAV_VERBOSE`` is set to anything but 0."""
  if os.environ.get(VERBOSE_ENV, "0") not in ("", "0"):
    return
  import warp

  if warp.config.log_level < warp.LOG_WARNING:
    warp.config.log_level = warp.LOG_WARNING
