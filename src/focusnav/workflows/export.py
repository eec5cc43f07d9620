"""``focusnav export``: a student checkpoint's inference step as ONNX, checked in
onnxruntime."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from focusnav.models.config import Method, StudentModelCfg


@dataclass
class ExportConfig:
  """Export a student checkpoint's inference step to ONNX and check it in onnxruntime."""

  checkpoint: str
  """Student checkpoint (``focusnav.models.checkpoint.save_student``)."""
  method: Method = "focusnav"
  """Variant the checkpoint must hold: focusnav, wgsca_only, pgca or gallant."""
  model: StudentModelCfg = field(default_factory=StudentModelCfg)
  """Sizes the checkpoint must have (its method comes from ``--method``)."""
  out: str | None = None
  """ONNX file to write; default: the checkpoint's path with ``.onnx``."""
  num_points: int = 4096
  """Points per cloud of the example input (the exported graph takes any P)."""


def run_export(cfg: ExportConfig) -> tuple[Path, float]:
  """Write the ONNX file; returns its path and the largest onnxruntime-vs-torch
  difference of the check.

  Raises:
    FileNotFoundError, CheckpointMismatchError: the checkpoint is missing or does not
      hold a student of ``cfg.method`` with ``cfg.model``'s sizes.
  """
  from focusnav.deploy.onnx_export import check_onnx, export_onnx
  from focusnav.models.checkpoint import load_student

  policy = load_student(cfg.checkpoint, replace(cfg.model, method=cfg.method))
  out = Path(cfg.out) if cfg.out else Path(cfg.checkpoint).with_suffix(".onnx")
  export_onnx(policy, out, cfg.num_points)
  return out, check_onnx(policy, out, cfg.num_points)
