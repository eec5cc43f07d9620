"""``focusnav compare-perception``: pretraining runs side by side (settings,
validation curves, held-out tables, held-out IoU over the dataset size)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass
class ComparePerceptionConfig:
  """Compare ``focusnav pretrain`` run folders."""

  runs: tuple[str, ...] = ()
  """Run folders (each with ``checkpoint.pt``)."""
  heldout: tuple[str, ...] = ("perception_eval",)
  """Held-out report names to read from each folder (``<name>.json``, as written by
  ``focusnav evaluate-perception --json``)."""
  out: str = "runs/compare_perception"
  """Folder for ``comparison.md``, ``validation.png`` and ``dataset_size_<name>.png``."""


def compare_perception(cfg: ComparePerceptionConfig) -> dict[str, str]:
  """Write the comparison; returns what was written (kind -> path)."""
  from focusnav.evaluation.perception_compare import (
    load_run,
    markdown_tables,
    plot_dataset_size,
  )
  from focusnav.evaluation.perception_figures import plot_history

  if not cfg.runs:
    raise ValueError("--runs: name at least one pretrain run folder")
  runs = [load_run(r, cfg.heldout) for r in cfg.runs]
  names = [r.name for r in runs]
  if len(set(names)) != len(names):
    raise ValueError(f"--runs: folder names must differ to label the runs: {names}")
  out = Path(cfg.out)
  out.mkdir(parents=True, exist_ok=True)
  written = {"table": str(out / "comparison.md")}
  (out / "comparison.md").write_text(markdown_tables(runs))
  written["validation"] = str(
    plot_history({r.name: r.history for r in runs}, out / "validation.png")
  )
  for name in cfg.heldout:
    path = plot_dataset_size(runs, name, out / f"dataset_size_{name}.png")
    if path is not None:
      written[f"dataset_size_{name}"] = str(path)
  return written
