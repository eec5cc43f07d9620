"""Random draws that survive a change of device: generators kept on the CPU.

A CUDA generator's state (16 bytes: seed and offset) does not load into a CPU
generator (5,056 bytes) nor the reverse, so a checkpoint written on a GPU could not be
resumed on a CPU. The learners here draw on a CPU generator and move the draws to
their device; ``restore_generator`` also reads the CUDA states of older checkpoints.
"""

from __future__ import annotations

import hashlib
import warnings

import torch


def cpu_generator(seed: int) -> torch.Generator:
  """A CPU ``torch.Generator`` seeded with ``seed``."""
  return torch.Generator().manual_seed(int(seed))


def rand(
  gen: torch.Generator, shape: tuple[int, ...], device: torch.device | str
) -> torch.Tensor:
  """U[0, 1) draws of ``shape`` from CPU generator ``gen``, on ``device``."""
  return torch.rand(shape, generator=gen).to(device)


def randint(
  gen: torch.Generator, high: int, shape: tuple[int, ...], device: torch.device | str
) -> torch.Tensor:
  """Integers in [0, high) of ``shape`` from CPU generator ``gen``, on ``device``."""
  return torch.randint(high, shape, generator=gen).to(device)


def restore_generator(gen: torch.Generator, state: torch.Tensor, what: str) -> None:
  """Set CPU generator ``gen`` to a saved ``state`` (``get_state()`` of any device).

  A CPU state loads as it is. Any other state (a CUDA generator's, from checkpoints
  written before the learners drew on the CPU) seeds ``gen`` from the state's bytes:
  deterministic, so two resumes of one checkpoint draw the same, but not the draws
  the original device would have made (a warning says so).
  """
  state = torch.as_tensor(state).to("cpu", torch.uint8)
  if state.numel() == gen.get_state().numel():
    gen.set_state(state)
    return
  digest = hashlib.sha256(state.numpy().tobytes()).digest()
  gen.manual_seed(int.from_bytes(digest[:8], "little") & ((1 << 63) - 1))
  warnings.warn(
    f"{what}: the saved generator state ({state.numel()} bytes) is another device's; "
    "the CPU generator is seeded from it instead (deterministic, but not the draws "
    "of the original run)",
    stacklevel=2,
  )
