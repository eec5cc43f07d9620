"""File I/O shared by every stage: atomic writes, checkpoint reading with clear errors,
and JSON results. Pure code (torch and the standard library only)."""

from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import torch


class CheckpointMismatchError(ValueError):
  """A checkpoint's tensors do not fit the model built for the task."""


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
  """Yield a temporary path beside ``path``; on success rename it over ``path``.

  A crash or an exception leaves ``path`` as it was (and no temporary file behind).
  """
  path = Path(path)
  path.parent.mkdir(parents=True, exist_ok=True)
  fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
  os.close(fd)
  os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual mode
  try:
    yield Path(tmp)
    with open(tmp, "rb") as f:
      os.fsync(f.fileno())
    os.replace(tmp, path)
  except BaseException:
    Path(tmp).unlink(missing_ok=True)
    raise


def _umask() -> int:
  mask = os.umask(0)
  os.umask(mask)
  return mask


def atomic_torch_save(obj, path: str | os.PathLike) -> None:
  """``torch.save`` to a temporary file in the same folder, then rename over it."""
  with atomic_path(path) as tmp:
    torch.save(obj, tmp)


def file_sha256(path: str | os.PathLike) -> str:
  """The SHA-256 of a file's bytes, as 64 hex digits (read in 1 MiB blocks)."""
  digest = hashlib.sha256()
  with open(path, "rb") as f:
    for block in iter(lambda: f.read(1 << 20), b""):
      digest.update(block)
  return digest.hexdigest()


def write_json(data, path: str | os.PathLike) -> Path:
  """Write ``data`` as indented JSON, atomically; returns the path."""
  with atomic_path(path) as tmp:
    tmp.write_text(json.dumps(data, indent=2) + "\n")
  return Path(path)


def plain_data(obj, where: str = "cfg"):
  """A config as plain data (dicts, lists, strings, numbers, booleans, None) that
  ``yaml.safe_load`` and ``json`` read back: dataclasses become dicts, tuples lists,
  functions and classes their ``module.qualname``, enums their value.

  Raises:
    TypeError: naming the field (``where``) of anything else, such as a tensor: a
      config holds only what a user could type.
  """
  import dataclasses
  import enum

  if isinstance(obj, enum.Enum):  # before str: some enums are str subclasses
    return plain_data(obj.value, where)
  if obj is None or isinstance(obj, (bool, int, float, str)):
    return obj
  if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
    return {
      f.name: plain_data(getattr(obj, f.name), f"{where}.{f.name}")
      for f in dataclasses.fields(obj)
    }
  if isinstance(obj, dict):
    return {str(k): plain_data(v, f"{where}.{k}") for k, v in obj.items()}
  if isinstance(obj, (list, tuple, set, frozenset)):
    items = sorted(obj, key=repr) if isinstance(obj, (set, frozenset)) else obj
    return [plain_data(v, f"{where}[{i}]") for i, v in enumerate(items)]
  if isinstance(obj, slice):
    return f"slice({obj.start}, {obj.stop}, {obj.step})"
  if isinstance(obj, type) or callable(obj):
    name = getattr(obj, "__qualname__", None) or type(obj).__qualname__
    return f"{getattr(obj, '__module__', '?')}.{name}"
  raise TypeError(f"{where}: {type(obj).__name__} is not plain config data")


def write_yaml(data, path: str | os.PathLike) -> Path:
  """Write ``plain_data(data)`` as YAML (``yaml.safe_load`` reads it), atomically.

  Through libyaml's safe dumper where PyYAML has it: an env config took 0.19 s in
  the pure-Python dumper."""
  import yaml

  dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
  with atomic_path(path) as tmp:
    tmp.write_text(yaml.dump(plain_data(data), Dumper=dumper, sort_keys=False))
  return Path(path)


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


def read_checkpoint_file(path: str | os.PathLike, raw: bytes | None = None):
  """``torch.load`` on the CPU, with a clear error for a missing or unreadable file.

  Args:
    path: The checkpoint file.
    raw: Its bytes, when already read (``path`` then only names it in errors).
  """
  path = Path(path)
  if raw is None and not path.is_file():
    raise FileNotFoundError(f"checkpoint not found: {path}")
  try:
    source = io.BytesIO(raw) if raw is not None else path
    return torch.load(source, map_location="cpu", weights_only=False)
  except Exception as exc:  # noqa: BLE001 - any unpickling failure means "not ours"
    raise CheckpointMismatchError(
      f"{path} is not a readable checkpoint ({exc})"
    ) from exc
