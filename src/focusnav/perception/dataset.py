"""The perception dataset on disk: shards of frames and a manifest (pure numpy/torch).

Layout of a dataset folder::

    manifest.json          format, seed, the generating config, the grid, the frame
                           layout, and per split its terrain seed and finished shards
    train/shard_00000.npz  frames of the training split, ``shard_frames`` each
    val/...  test/...

A frame's fields and their stored dtypes (``FIELDS``): the cloud as float16 points
[P, 3] plus uint8 valid and source [P] (``focusnav.cloud_layout``), S_p [S] and c_t [4]
in float32, I_t [H, W] as uint8, q_k [N, 2] in float32, S_m, the base pose [7] and
the tile (level, type). Each shard's entry in the manifest holds its frame count and
a SHA-256 over its arrays' bytes (not the file's, which carries zip timestamps): the
same seed gives the same hashes. Every shard is written atomically and the manifest
after it, so an interrupted generation resumes at the first missing shard.

The splits come from different terrain seeds, so no tile of the test split was seen in
training.
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from focusnav.cloud_layout import pack_cloud, unpack_cloud
from focusnav.io import atomic_path, write_json

FORMAT = 1
"""Version of the on-disk layout."""
SPLITS = ("train", "val", "test")
FIELDS = {
  "points": np.float16,
  "valid": np.uint8,
  "source": np.uint8,
  "proprio": np.float32,
  "command": np.float32,
  "traversability": np.uint8,
  "waypoints": np.float32,
  "stability": np.float32,
  "pose": np.float32,
  "terrain": np.int16,
}
"""Stored arrays of a shard (leading axis: frames) and their dtypes."""


class DatasetError(ValueError):
  """A dataset folder, manifest or shard that cannot be used as asked."""


def pack_frames(frames: dict[str, torch.Tensor]) -> dict[str, np.ndarray]:
  """Captured frames (``focusnav.perception.capture.capture``) -> stored arrays."""
  points, valid, source = unpack_cloud(frames["cloud"])
  out = {
    "points": points,
    "valid": valid,
    "source": source,
    **{k: frames[k] for k in FIELDS if k in frames},
  }
  return {k: out[k].detach().cpu().numpy().astype(FIELDS[k]) for k in FIELDS}


def unpack_frames(arrays: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
  """Stored arrays -> model-ready tensors: ``cloud`` [F, P, 5] float32 again, I_t
  float32, the rest as float32 (``terrain`` long)."""
  t = {k: torch.from_numpy(np.asarray(v)) for k, v in arrays.items()}
  cloud = pack_cloud(t["points"].float(), t["valid"].bool(), t["source"].long())
  out = {"cloud": cloud, "terrain": t["terrain"].long()}
  for k in ("proprio", "command", "traversability", "waypoints", "stability", "pose"):
    out[k] = t[k].float()
  return out


def frame_layout(frames: dict[str, torch.Tensor]) -> dict:
  """What a model reading these frames must match: cloud points, S_p size, N, map."""
  return {
    "cloud_points": int(frames["cloud"].shape[1]),
    "proprio_dim": int(frames["proprio"].shape[-1]),
    "num_waypoints": int(frames["waypoints"].shape[1]),
    "map_shape": list(frames["traversability"].shape[1:]),
  }


def content_hash(arrays: dict[str, np.ndarray]) -> str:
  """SHA-256 over the arrays' names, dtypes, shapes and bytes, in ``FIELDS`` order."""
  h = hashlib.sha256()
  for k in FIELDS:
    a = np.ascontiguousarray(arrays[k])
    h.update(f"{k}:{a.dtype.str}:{a.shape}".encode())
    h.update(a.tobytes())
  return h.hexdigest()


def write_shard(path: Path, arrays: dict[str, np.ndarray]) -> dict:
  """Write one shard atomically; returns its manifest entry."""
  counts = {len(v) for v in arrays.values()}
  if len(counts) != 1:
    raise DatasetError(f"{path}: fields disagree on the frame count ({counts})")
  with atomic_path(path) as tmp:
    with open(tmp, "wb") as f:
      np.savez(f, **arrays)
  return {"file": path.name, "frames": counts.pop(), "sha256": content_hash(arrays)}


def read_shard(path: Path, entry: dict | None = None) -> dict[str, np.ndarray]:
  """Load a shard; with its manifest ``entry``, check the frame count and hash."""
  if not path.is_file():
    raise DatasetError(f"{path}: shard missing")
  try:
    with np.load(path) as z:
      arrays = {k: z[k] for k in FIELDS}
  except (zipfile.BadZipFile, EOFError, OSError, ValueError) as e:
    raise DatasetError(f"{path}: unreadable shard (truncated or corrupt): {e}") from e
  except KeyError as e:
    raise DatasetError(f"{path}: shard lacks field {e}") from e
  if entry is not None:
    if len(arrays["points"]) != entry["frames"]:
      raise DatasetError(
        f"{path}: {len(arrays['points'])} frames, the manifest says {entry['frames']}"
      )
    if content_hash(arrays) != entry["sha256"]:
      raise DatasetError(f"{path}: contents differ from the manifest's hash")
  return arrays


def read_manifest(root: str | Path) -> dict:
  """The manifest of dataset folder ``root`` (clear errors when absent or malformed)."""
  path = Path(root) / "manifest.json"
  if not path.is_file():
    raise DatasetError(f"{path}: no manifest (not a dataset folder, or not generated)")
  try:
    manifest = json.loads(path.read_text())
  except json.JSONDecodeError as e:
    raise DatasetError(f"{path}: malformed manifest: {e}") from e
  if manifest.get("format") != FORMAT:
    raise DatasetError(
      f"{path}: format {manifest.get('format')!r}, this version reads {FORMAT}"
    )
  for key in ("splits", "layout", "grid"):
    if key not in manifest:
      raise DatasetError(f"{path}: manifest lacks {key!r}")
  return manifest


def write_manifest(root: str | Path, manifest: dict) -> None:
  write_json(manifest, Path(root) / "manifest.json")


def check_compatible(manifest: dict, grid: dict, layout: dict, where: str) -> None:
  """Raise ``DatasetError`` unless the dataset was made on ``grid`` with ``layout``
  (plain dicts, as stored): a model of another grid or sensor budget cannot use it."""
  if manifest["grid"] != grid:
    raise DatasetError(f"{where}: dataset grid {manifest['grid']} != expected {grid}")
  for key, want in layout.items():
    got = manifest["layout"].get(key)
    if got != want:
      raise DatasetError(f"{where}: dataset {key} = {got}, expected {want}")


@dataclass
class FrameSet:
  """All frames of one split in memory, as model-ready tensors."""

  tensors: dict[str, torch.Tensor]
  """Field -> [F, ...] (see ``unpack_frames``)."""

  def __len__(self) -> int:
    return len(self.tensors["cloud"])

  def batch(self, index: torch.Tensor) -> dict[str, torch.Tensor]:
    """Frames ``index`` [K] of every field."""
    return {k: v[index] for k, v in self.tensors.items()}

  def batches(
    self, batch_size: int, generator: torch.Generator | None = None
  ) -> Iterator[dict[str, torch.Tensor]]:
    """One pass in random order (``generator`` None: in order), last batch smaller."""
    n = len(self)
    order = torch.randperm(n, generator=generator) if generator else torch.arange(n)
    for i in range(0, n, batch_size):
      yield self.batch(order[i : i + batch_size])


def load_split(root: str | Path, split: str, max_frames: int | None = None) -> FrameSet:
  """Every shard of ``split`` checked against the manifest and concatenated.

  ``max_frames``: only the split's first frames, in shard order (a dataset-size
  study); the shards past them are not read. More than the split holds is an error.
  """
  if split not in SPLITS:
    raise DatasetError(f"unknown split {split!r}; valid: {', '.join(SPLITS)}")
  root = Path(root)
  manifest = read_manifest(root)
  entries = manifest["splits"].get(split, {}).get("shards", [])
  if not entries:
    raise DatasetError(f"{root}: split {split!r} has no frames")
  if max_frames is not None:
    held = sum(e["frames"] for e in entries)
    if not 0 < max_frames <= held:
      raise DatasetError(
        f"{root}: {max_frames} {split} frames asked for, the split holds {held}"
      )
    kept, count = [], 0
    for e in entries:
      if count >= max_frames:
        break
      kept.append(e)
      count += e["frames"]
    entries = kept
  parts = [read_shard(root / split / e["file"], e) for e in entries]
  arrays = {k: np.concatenate([p[k] for p in parts]) for k in FIELDS}
  if max_frames is not None:
    arrays = {k: v[:max_frames] for k, v in arrays.items()}
  return FrameSet(unpack_frames(arrays))


class FrameWriter:
  """Append frames to one split of a dataset folder, shard by shard (roll-outs).

  ``add`` takes captured frames ([B, ...] tensors, ``capture`` or ``read_frames``);
  every ``shard_frames`` frames a shard and the manifest are written atomically;
  ``close`` writes the rest. The manifest's ``config`` records ``source`` (what made
  the frames, e.g. the policy checkpoint).
  """

  def __init__(
    self,
    root: str | Path,
    grid: dict,
    source: dict,
    split: str = "train",
    shard_frames: int = 512,
  ) -> None:
    if split not in SPLITS:
      raise DatasetError(f"unknown split {split!r}; valid: {', '.join(SPLITS)}")
    self.root = Path(root)
    self.split = split
    self.shard_frames = shard_frames
    if (self.root / "manifest.json").exists():
      self.manifest = read_manifest(self.root)
      if self.manifest["grid"] != grid:
        raise DatasetError(f"{self.root}: holds frames of another grid")
    else:
      self.manifest = {
        "format": FORMAT,
        "config": {"source": source},
        "grid": grid,
        "splits": {s: {"terrain_seed": None, "shards": []} for s in SPLITS},
      }
    self._pending: list[dict[str, np.ndarray]] = []
    self._count = 0

  def add(self, frames: dict[str, torch.Tensor]) -> None:
    if "layout" not in self.manifest:
      self.manifest["layout"] = frame_layout(frames)
    arrays = pack_frames(frames)
    self._pending.append(arrays)
    self._count += len(arrays["points"])
    while self._count >= self.shard_frames:
      self._flush(self.shard_frames)

  def _flush(self, count: int) -> None:
    arrays = {k: np.concatenate([p[k] for p in self._pending]) for k in FIELDS}
    shards = self.manifest["splits"][self.split]["shards"]
    name = f"shard_{len(shards):05d}.npz"
    entry = write_shard(
      self.root / self.split / name, {k: v[:count] for k, v in arrays.items()}
    )
    shards.append(entry)
    write_manifest(self.root, self.manifest)
    rest = {k: v[count:] for k, v in arrays.items()}
    self._pending = [rest] if len(rest["points"]) else []
    self._count -= count

  def close(self) -> None:
    if self._count:
      self._flush(self._count)
