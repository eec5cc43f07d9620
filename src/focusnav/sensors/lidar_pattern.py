"""Livox MID-360 scan pattern (paper §IV-A.1): non-repetitive, 360° x (-7°, 52°).

The real sensor's rosette pattern never repeats: successive frames look in different
directions and coverage of the field of view fills in over time. The procedural
default reproduces that with a 2D low-discrepancy (R2) sequence running on across
frames: frame f holds samples f*N .. f*N+N-1, azimuth uniform in [0, 2π), elevation
uniform in sin(elevation) (uniform on the sphere band). A recorded pattern — an array
of (azimuth, elevation) pairs in radians, sensor frame — can be played instead as a
rolling window of N rays per frame.

Sensor frame: x forward, y left, z up; azimuth about +z from +x, elevation from the
x-y plane towards +z.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

_PLASTIC = 1.324717957244746
"""Root of x^3 = x + 1; its powers give the R2 sequence's additive constants."""


@dataclass
class Mid360PatternCfg:
  """MID-360 pattern parameters (defaults: ``docs/sensors.md``).

  Also an mjlab ray pattern (``generate_rays``): it sizes the sensor's buffers with
  frame 0; the sensor sets each frame's directions when it casts.
  """

  rays_per_frame: int = 20_000
  """N: 200k points/s at 10 Hz."""
  elevation_range_deg: tuple[float, float] = (-7.0, 52.0)
  pattern_file: str | None = None
  """Recorded (azimuth, elevation) pairs [rad], .npy [M, 2] or text with two columns;
  None for the procedural pattern."""

  def generate_rays(self, mj_model, device: str) -> tuple[torch.Tensor, torch.Tensor]:
    """(local offsets [N, 3] (zeros), local directions [N, 3]) of frame 0."""
    del mj_model
    d = Mid360Pattern(self).directions(0).to(device)
    return torch.zeros_like(d), d


class PatternFileError(ValueError):
  """A recorded scan pattern that cannot be used."""


def load_pattern_file(path: str | Path) -> np.ndarray:
  """Read and check a recorded pattern: [M, 2] finite (azimuth, elevation) [rad].

  Raises:
    PatternFileError: naming the file and the problem.
  """
  path = Path(path)
  if not path.is_file():
    raise PatternFileError(f"scan pattern file {path}: not found")
  try:
    if path.suffix == ".npy":
      arr = np.load(path, allow_pickle=False)
    else:
      arr = np.loadtxt(path, delimiter="," if path.suffix == ".csv" else None, ndmin=2)
  except Exception as exc:  # noqa: BLE001 - any parse failure is "malformed"
    raise PatternFileError(f"scan pattern file {path}: unreadable ({exc})") from exc
  arr = np.asarray(arr, dtype=np.float64)
  if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] == 0:
    raise PatternFileError(
      f"scan pattern file {path}: expected an [M, 2] array of (azimuth, elevation), "
      f"got shape {arr.shape}"
    )
  if not np.isfinite(arr).all():
    bad = int(np.argwhere(~np.isfinite(arr))[0, 0])
    raise PatternFileError(f"scan pattern file {path}: non-finite value in row {bad}")
  az, el = arr[:, 0], arr[:, 1]
  if (np.abs(az) > 2 * math.pi + 1e-9).any():
    bad = int(np.argmax(np.abs(az) > 2 * math.pi + 1e-9))
    raise PatternFileError(
      f"scan pattern file {path}: azimuth {az[bad]:.3f} rad in row {bad} is outside "
      "[-2π, 2π] (angles must be in radians)"
    )
  if (np.abs(el) > math.pi / 2 + 1e-9).any():
    bad = int(np.argmax(np.abs(el) > math.pi / 2 + 1e-9))
    raise PatternFileError(
      f"scan pattern file {path}: elevation {el[bad]:.3f} rad in row {bad} is outside "
      "[-π/2, π/2] (angles must be in radians)"
    )
  return arr


class Mid360Pattern:
  """Ray directions of each LiDAR frame, without a simulator."""

  def __init__(self, cfg: Mid360PatternCfg | None = None) -> None:
    self.cfg = cfg or Mid360PatternCfg()
    if self.cfg.rays_per_frame < 1:
      raise ValueError(
        f"rays_per_frame must be positive, got {self.cfg.rays_per_frame}"
      )
    self._recorded = (
      load_pattern_file(self.cfg.pattern_file) if self.cfg.pattern_file else None
    )

  @property
  def rays_per_frame(self) -> int:
    return self.cfg.rays_per_frame

  def angles(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
    """(azimuth [N], elevation [N]) of frame ``frame`` [rad], sensor frame."""
    n = self.cfg.rays_per_frame
    k = frame * n + np.arange(n, dtype=np.int64)
    if self._recorded is not None:
      rows = self._recorded[k % len(self._recorded)]
      return rows[:, 0], rows[:, 1]
    a1, a2 = 1.0 / _PLASTIC, 1.0 / _PLASTIC**2
    u = np.mod(0.5 + k * a1, 1.0)
    v = np.mod(0.5 + k * a2, 1.0)
    lo, hi = (math.radians(e) for e in self.cfg.elevation_range_deg)
    s = math.sin(lo) + v * (math.sin(hi) - math.sin(lo))
    return 2 * math.pi * u, np.arcsin(s)

  def directions(self, frame: int) -> torch.Tensor:
    """[N, 3] unit ray directions of frame ``frame`` in the sensor frame (float32)."""
    az, el = self.angles(frame)
    d = np.stack(
      [np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1
    )
    return torch.from_numpy(d.astype(np.float32))
