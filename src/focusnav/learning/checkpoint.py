"""Checkpoint I/O: atomic writes and a clear message when a checkpoint does not fit."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import torch


class CheckpointMismatchError(ValueError):
  """A checkpoint's tensors do not fit the model built for the task."""


def atomic_torch_save(obj, path: str | os.PathLike) -> None:
  """``torch.save`` to a temp file in the same folder, then rename over ``path``."""
  path = Path(path)
  path.parent.mkdir(parents=True, exist_ok=True)
  fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
  try:
    with os.fdopen(fd, "wb") as f:
      torch.save(obj, f)
      f.flush()
      os.fsync(f.fileno())
    os.replace(tmp, path)
  except BaseException:
    Path(tmp).unlink(missing_ok=True)
    raise


def check_state_dict_fits(
  expected: dict[str, torch.Tensor], found: dict[str, torch.Tensor], what: str
) -> None:
  """Raise ``CheckpointMismatchError`` naming the first missing/extra/misshaped tensor."""
  missing = sorted(set(expected) - set(found))
  extra = sorted(set(found) - set(expected))
  if missing:
    raise CheckpointMismatchError(f"{what}: checkpoint lacks tensor '{missing[0]}'")
  if extra:
    raise CheckpointMismatchError(
      f"{what}: checkpoint has unexpected tensor '{extra[0]}'"
    )
  for key, tensor in expected.items():
    if tuple(found[key].shape) != tuple(tensor.shape):
      raise CheckpointMismatchError(
        f"{what}: tensor '{key}' has shape {tuple(found[key].shape)} in the checkpoint "
        f"but the model built here needs {tuple(tensor.shape)}"
      )


def read_checkpoint_file(path: str | os.PathLike):
  """``torch.load`` on the CPU, with a clear error for a missing or unreadable file."""
  path = Path(path)
  if not path.is_file():
    raise FileNotFoundError(f"checkpoint not found: {path}")
  try:
    return torch.load(path, map_location="cpu", weights_only=False)
  except Exception as exc:  # noqa: BLE001 - any unpickling failure means "not ours"
    raise CheckpointMismatchError(
      f"{path} is not a readable checkpoint ({exc})"
    ) from exc


def load_checkpoint(path: str | os.PathLike) -> dict:
  """Load a runner checkpoint, with a clear error for a missing or foreign file."""
  data = read_checkpoint_file(path)
  if not isinstance(data, dict) or "actor_state_dict" not in data:
    raise CheckpointMismatchError(f"{path} is not a FocusNav/rsl_rl runner checkpoint")
  return data


def checkpoints_in(run_dir: str | os.PathLike) -> list[Path]:
  """``model_<iteration>.pt`` files of a run, oldest iteration first."""
  return sorted(
    Path(run_dir).glob("model_*.pt"), key=lambda p: int(p.stem.split("_")[1])
  )
