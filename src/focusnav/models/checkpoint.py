"""Student checkpoints: the state dict together with the config that built it."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

from focusnav.grid import BevGridCfg
from focusnav.io import (
  CheckpointMismatchError,
  atomic_torch_save,
  check_state_dict_fits,
  read_checkpoint_file,
)
from focusnav.models.config import StudentModelCfg
from focusnav.models.policy import StudentPolicy

FORMAT = "focusnav-student-v1"
NOT_SIZES = ("patch_centres", "action_scale")
"""Model config fields a checkpoint may differ in from the model asked for (an
asked ``action_scale`` of None takes the checkpoint's)."""


def cfg_to_dict(cfg: StudentModelCfg) -> dict:
  return dataclasses.asdict(cfg)


def _tuples(data: dict) -> dict:
  return {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}


def cfg_from_dict(data: dict) -> StudentModelCfg:
  """The model config saved with a checkpoint. One saved before the patch centres
  followed the 3D convolution's geometry gets ``patch_centres="legacy"``: the
  positional encoding it was trained with."""
  data = dict(data)
  data.setdefault("patch_centres", "legacy")
  grid = BevGridCfg(**_tuples(data.pop("grid")))
  return StudentModelCfg(**_tuples(data), grid=grid)


def save_student(policy: StudentPolicy, path: str | os.PathLike, **extra) -> None:
  """Atomically write ``policy`` (weights + config) and any ``extra`` entries; a
  prior head's carries holosoma's attribution (``notice``)."""
  if policy.cfg.head == "prior":
    from focusnav.models.prior_head import NOTICE

    extra.setdefault("notice", NOTICE)
  atomic_torch_save(
    {
      "format": FORMAT,
      "method": policy.cfg.method,
      "model_cfg": cfg_to_dict(policy.cfg),
      "model_state_dict": policy.state_dict(),
      **extra,
    },
    path,
  )


def load_student(
  path: str | os.PathLike, cfg: StudentModelCfg | None = None
) -> StudentPolicy:
  """Rebuild the student of a checkpoint.

  Args:
    path: File written by ``save_student``.
    cfg: The model asked for. None takes the checkpoint's own config; otherwise a
      checkpoint of another method or size is refused, naming the difference.

  Raises:
    FileNotFoundError: No such file.
    CheckpointMismatchError: Not a student checkpoint, or it does not fit ``cfg``.
  """
  path = Path(path)
  data = read_checkpoint_file(path)
  if not isinstance(data, dict) or data.get("format") != FORMAT:
    raise CheckpointMismatchError(f"{path} is not a FocusNav student checkpoint")
  stored = cfg_from_dict(data["model_cfg"])
  if cfg is None:
    cfg = stored
  elif stored.method != cfg.method:
    raise CheckpointMismatchError(
      f"{path} holds a '{stored.method}' student, not '{cfg.method}'"
    )
  else:
    want, have = cfg_to_dict(cfg), cfg_to_dict(stored)
    # Not a size: the same weights take either set of patch centres (the asked one).
    diff = [
      f"{k}: checkpoint {have[k]}, asked {want[k]}"
      for k in want
      if have[k] != want[k] and k not in NOT_SIZES
    ]
    if diff:
      raise CheckpointMismatchError(
        f"{path} was built with other sizes ({'; '.join(diff)})"
      )
  if cfg.action_scale is None and stored.action_scale is not None:
    cfg = dataclasses.replace(cfg, action_scale=stored.action_scale)
  policy = StudentPolicy(cfg)
  check_state_dict_fits(policy.state_dict(), data["model_state_dict"], str(path))
  policy.load_state_dict(data["model_state_dict"])
  return policy
