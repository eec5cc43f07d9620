"""Runner checkpoints: which files a run wrote and what a runner checkpoint holds."""

from __future__ import annotations

import os
from pathlib import Path

from focusnav.io import CheckpointMismatchError, read_checkpoint_file


def load_checkpoint(path: str | os.PathLike, raw: bytes | None = None) -> dict:
  """Load a runner checkpoint (from ``raw``, its bytes, when given), with a clear
  error for a missing or foreign file."""
  data = read_checkpoint_file(path, raw)
  if not isinstance(data, dict) or "actor_state_dict" not in data:
    raise CheckpointMismatchError(f"{path} is not a FocusNav/rsl_rl runner checkpoint")
  return data


def newest_checkpoint_under(root: str | os.PathLike) -> Path | None:
  """The newest ``model_<iteration>.pt`` of the run folders ``root/*/*`` (rsl_rl's
  experiment/time layout; a later folder wins a tie), None if there is none."""
  best: tuple[Path | None, int] = (None, -1)
  for run in sorted(p for p in Path(root).glob("*/*") if p.is_dir()):
    ckpts = checkpoints_in(run)
    if ckpts:
      it = int(ckpts[-1].stem.split("_")[1])
      if it >= best[1]:
        best = (ckpts[-1], it)
  return best[0]


def checkpoints_in(run_dir: str | os.PathLike) -> list[Path]:
  """``model_<iteration>.pt`` files of a run, oldest iteration first."""
  return sorted(
    Path(run_dir).glob("model_*.pt"), key=lambda p: int(p.stem.split("_")[1])
  )
