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
  for run, label in zip(runs, run_labels(cfg.runs), strict=True):
    run.name = label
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


def run_labels(folders: tuple[str, ...]) -> list[str]:
  """Each folder's shortest trailing path that tells it from the others
  (``walk/both`` beside ``both``); the same folder twice is an error."""
  parts = [Path(f).resolve().parts for f in folders]
  if len(set(parts)) != len(parts):
    raise ValueError(f"--runs: a folder is named twice: {list(folders)}")
  depth = 1
  while len({p[-depth:] for p in parts}) != len(parts):
    depth += 1
  return ["/".join(p[-min(depth, len(p)) :]) for p in parts]
