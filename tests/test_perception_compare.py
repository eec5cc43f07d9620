"""Pretraining runs side by side: settings, held-out tables and the dataset-size
series read back from run folders made by hand."""

import json

import pytest
import torch

from focusnav.evaluation.perception_compare import (
  load_run,
  markdown_tables,
  size_series,
)


def _scores(iou):
  return {"iou": iou, "f1": 0.0, "accuracy": 1.0, "precision": 1.0, "recall": iou}


def _metrics(iou, step):
  return {
    "step": step,
    "loss_traversability": 0.1,
    "loss_waypoints": 0.2,
    "traversability_all": {**_scores(iou), "average_precision": iou + 0.2},
    "traversability_observed": _scores(iou + 0.1),
    "traversability_unobserved": _scores(iou / 2),
    "waypoints": {"ade": 0.3, "fde": 0.4, "in_traversable": 1.0, "collision_free": 0.9},
  }


def _run(root, name, frames, loss, iou, heldout_iou=None):
  folder = root / name
  folder.mkdir()
  config = {"sources": "both", "loss": loss, "train_frames": frames, "dataset": "gone"}
  history = [_metrics(iou / 2, 100), _metrics(iou, 200)]
  torch.save({"config": config, "history": history}, folder / "checkpoint.pt")
  if heldout_iou is not None:
    report = {"scenarios": {"flat-dynamic": _metrics(heldout_iou, 200)}}
    (folder / "heldout_pilot.json").write_text(json.dumps(report))
  return folder


def test_runs_read_back_and_tabulated(tmp_path):
  a = _run(tmp_path, "small", 3072, "focal", 0.4, heldout_iou=0.30)
  b = _run(tmp_path, "large", 49152, "focal", 0.6, heldout_iou=0.55)
  c = _run(tmp_path, "other_loss", 12288, "bce", 0.5)
  d = _run(tmp_path, "unknown_size", None, "focal", 0.5)  # its dataset is gone
  runs = [load_run(p, ("heldout_pilot", "absent")) for p in (a, b, c, d)]
  assert [r.train_frames for r in runs] == [3072, 49152, 12288, None]
  assert "| unknown_size | both | focal | – |" in markdown_tables(runs)
  runs = runs[:3]
  assert runs[0].steps == 200 and set(runs[0].heldout) == {"heldout_pilot"}
  assert runs[2].heldout == {}
  table = markdown_tables(runs)
  # Settings: the final validation IoU of each run.
  assert "| large | both | focal | 49152 | 200 | 0.600 | 0.700 | 0.300 |" in table
  # Held-out: IoU all, observed, AP, unobserved recall, collision-free, ADE.
  assert "| small | 0.300 | 0.400 | 0.500 | 0.150 | 0.900 | 0.300 |" in table
  assert "other_loss |" not in table.split("Held-out")[1]
  # Only the focal runs form a size series (two sizes); in order of frames.
  series = size_series(runs)
  assert list(series) == [("both", "focal")]
  assert [r.name for r in series[("both", "focal")]] == ["small", "large"]


def test_compare_writes_the_table_and_figures_and_refuses_bad_folders(tmp_path):
  from focusnav.workflows.compare_perception import (
    ComparePerceptionConfig,
    compare_perception,
  )

  runs = [
    str(_run(tmp_path, "small", 3072, "focal", 0.4, heldout_iou=0.3)),
    str(_run(tmp_path, "large", 49152, "focal", 0.6, heldout_iou=0.5)),
  ]
  out = tmp_path / "cmp"
  written = compare_perception(
    ComparePerceptionConfig(runs=tuple(runs), heldout=("heldout_pilot",), out=str(out))
  )
  assert set(written) == {"table", "validation", "dataset_size_heldout_pilot"}
  assert all((out / n).stat().st_size > 0 for n in ("comparison.md", "validation.png"))
  with pytest.raises(FileNotFoundError, match="no checkpoint.pt"):
    load_run(tmp_path / "cmp", ())
  with pytest.raises(ValueError, match="at least one"):
    compare_perception(ComparePerceptionConfig(runs=()))
  with pytest.raises(ValueError, match="named twice"):
    compare_perception(ComparePerceptionConfig(runs=(runs[0], runs[0])))
  with pytest.raises(ValueError, match="at least one"):
    compare_perception(ComparePerceptionConfig(runs=()))
  torch.save({"model": 1}, tmp_path / "cmp" / "checkpoint.pt")
  with pytest.raises(ValueError, match="not a focusnav pretrain checkpoint"):
    load_run(tmp_path / "cmp", ())


def test_run_labels_are_the_shortest_distinct_trailing_paths():
  from focusnav.workflows.compare_perception import run_labels

  assert run_labels(("a/x/both", "a/walk/both", "a/walk/lidar")) == [
    "x/both", "walk/both", "walk/lidar",
  ]  # fmt: skip
  assert run_labels(("r/small", "r/large")) == ["small", "large"]
