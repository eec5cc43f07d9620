"""Per-episode records as JSON Lines, appended as episodes finish (resumable)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np


def read_records(path: str | os.PathLike, repair: bool = False) -> list[dict]:
  """The records of ``path`` (none if it does not exist).

  A last line cut short by an interruption is dropped (and, with ``repair``, cut off
  the file so appending can go on); a malformed line elsewhere is an error naming the
  file and the line.
  """
  path = Path(path)
  if not path.is_file():
    return []
  raw = path.read_bytes()
  lines = raw.split(b"\n")
  records, good_bytes = [], 0
  for i, line in enumerate(lines):
    if not line.strip():
      good_bytes += len(line) + 1
      continue
    last = i == len(lines) - 1 or all(not rest.strip() for rest in lines[i + 1 :])
    try:
      records.append(json.loads(line))
    except json.JSONDecodeError as exc:
      if last and not raw.endswith(b"\n"):
        break  # the interrupted write
      raise ValueError(f"{path}:{i + 1}: not a JSON record ({exc.msg})") from exc
    good_bytes += len(line) + 1
  if repair and good_bytes < len(raw):
    with path.open("r+b") as f:
      f.truncate(min(good_bytes, len(raw)))
  return records


class RecordWriter:
  """Appends one JSON record per line, flushed and synced as each is written."""

  def __init__(self, path: str | os.PathLike) -> None:
    self.path = Path(path)
    self.path.parent.mkdir(parents=True, exist_ok=True)
    self._file = self.path.open("a", encoding="utf-8")

  def write(self, record: dict) -> None:
    self._file.write(json.dumps(record, sort_keys=True) + "\n")
    self._file.flush()
    os.fsync(self._file.fileno())

  def close(self) -> None:
    self._file.close()

  def __enter__(self) -> RecordWriter:
    return self

  def __exit__(self, *exc) -> None:
    self.close()


def load_rollout(path: str | Path) -> dict:
  """A recorded episode as a dict of arrays (scalars unwrapped, ``metrics`` parsed)."""
  with np.load(path, allow_pickle=False) as data:
    out = {k: data[k] for k in data.files}
  for k, v in list(out.items()):
    if v.ndim == 0:
      out[k] = v.item()
  out["metrics"] = json.loads(out.pop("metrics_json"))
  out["path"] = str(path)
  return out
