"""Per-env delay line of sensor frames: what a sensor delivers ``latency`` frames late
and holds between its frames. Pure torch; shared by the LiDAR and the depth camera."""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class FrameField:
  """One tensor of a sensor frame."""

  shape: tuple[int, ...]
  """Per-env shape."""
  dtype: torch.dtype = torch.float32
  fill: float | bool | torch.Tensor = 0.0
  """Value before the first frame and after a reset (broadcast to ``shape``)."""


class DelayLine:
  """The last ``latency + 1`` frames of every env, newest at slot 0.

  ``push`` shifts the line of the envs that captured a frame and writes the new frame
  at slot 0; ``read()`` returns slot ``latency`` for every env: the frame captured
  ``latency`` frames before the env's newest, held until the env captures again.

  Args:
    latency: Frames of delay (0 delivers the newest frame).
    num_envs: B.
    fields: Name -> ``FrameField``; each buffer is [latency + 1, B, *shape].
    device: Torch device.
  """

  def __init__(
    self,
    latency: int,
    num_envs: int,
    fields: dict[str, FrameField],
    device: str | torch.device,
  ) -> None:
    if latency < 0:
      raise ValueError(f"latency must be >= 0 frames, got {latency}")
    self.latency = latency
    self._fields = fields
    self._bufs = {
      name: torch.empty(latency + 1, num_envs, *f.shape, dtype=f.dtype, device=device)
      for name, f in fields.items()
    }
    self.clear(slice(None))

  def clear(self, ids: torch.Tensor | slice) -> None:
    """Back to the empty line (every slot at its field's fill) for envs ``ids``."""
    for name, f in self._fields.items():
      buf = self._bufs[name]
      buf[:, ids] = torch.as_tensor(f.fill, dtype=f.dtype, device=buf.device)

  def push(self, due: torch.Tensor, **frame: torch.Tensor) -> None:
    """Write a frame for the envs where ``due`` [B] is True.

    Args:
      due: [B] bool, the envs that captured.
      **frame: Every field, [K, *shape] for the K due envs in order.
    """
    if set(frame) != set(self._bufs):
      raise KeyError(f"a frame has fields {sorted(self._bufs)}, got {sorted(frame)}")
    for name, buf in self._bufs.items():
      if self.latency:
        buf[1:, due] = buf[:-1, due].clone()
      buf[0, due] = frame[name]

  def read(self) -> dict[str, torch.Tensor]:
    """Name -> [B, *shape], the delivered frame of every env."""
    return {name: buf[self.latency] for name, buf in self._bufs.items()}
