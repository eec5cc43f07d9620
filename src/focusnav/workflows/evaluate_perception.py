"""``focusnav evaluate-perception``: a pretrained perception on fresh held-out frames.

The frames are generated from the evaluation seed on the test split's terrain of that
seed (``focusnav dataset`` with only a test split), so neither the tiles nor the
placements were seen in training; they are kept beside the report and reused when
the same evaluation runs again.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass
class EvaluatePerceptionConfig:
  """Held-out perception metrics (and the paper's Fig. 6 pictures)."""

  checkpoint: str = ""
  """A ``focusnav pretrain`` checkpoint."""
  model: str = "checkpoint"
  """``checkpoint`` (the learned decoder) or ``geometric``: the rule of
  ``focusnav.perception.geometric`` (height above a local ground, vertical extent per
  cell), its thresholds tuned on ``--dataset``'s ``val`` split and scored on its
  ``--split`` (a floor for the learned decoders)."""
  scenarios: tuple[str, ...] = ("unstructured-dynamic",)
  seed: int = 1
  """Evaluation seed: its test-split terrain and placements."""
  samples: int = 256
  """Frames per scenario."""
  driver: str = "kinematic"
  """How the held-out frames are made (``focusnav dataset --driver``): kinematic
  placements, or ``pilot`` roll-outs (the gait, tilt and head motion a walking
  student sees)."""
  num_envs: int = 16
  json: str | None = None
  """Report path; default beside the checkpoint, ``perception_eval.json``."""
  figures: str | None = None
  """Folder for Fig. 6a / 6b PNGs (none when unset)."""
  frames_dir: str | None = None
  """Where the held-out frames go; default ``<checkpoint dir>/heldout``."""
  dataset: str | None = None
  """Score a split of this dataset folder instead of fresh held-out frames (e.g. the
  training split, to tell a model that underfits from one that overfits);
  ``scenarios``, ``seed``, ``samples`` and ``driver`` are then unused."""
  split: str = "train"
  """``dataset``'s split to score."""
  max_frames: int | None = None
  """``dataset``: only the split's first this many frames."""
  batch_size: int = 32
  device: str | None = None
  sources: str | None = None
  """Override the checkpoint's sources (lidar, depth, both)."""


def evaluate_perception(cfg: EvaluatePerceptionConfig) -> dict:
  """Generate (or reuse) held-out frames per scenario, evaluate, write the report."""
  import torch

  from focusnav.io import write_json
  from focusnav.perception.dataset import (
    check_compatible,
    load_split,
    read_manifest,
  )
  from focusnav.perception.metrics import label_ceilings
  from focusnav.perception.pretrain import evaluate, load_pretrained
  from focusnav.workflows.common import default_device
  from focusnav.workflows.dataset import DatasetConfig, make_dataset

  if cfg.model == "geometric":
    return _evaluate_geometric(cfg)
  if cfg.model != "checkpoint":
    raise ValueError(f"--model is checkpoint or geometric, got {cfg.model!r}")
  if not cfg.checkpoint:
    raise ValueError("--checkpoint is required")
  device = cfg.device or default_device()
  model, train_cfg = load_pretrained(cfg.checkpoint, device)
  sources = cfg.sources or train_cfg.get("sources", "both")
  ckpt_dir = Path(cfg.checkpoint).parent
  frames_root = Path(cfg.frames_dir or ckpt_dir / "heldout")
  from focusnav.io import plain_data

  report: dict = {
    "checkpoint": str(cfg.checkpoint),
    "method": model.cfg.method,
    "sources": sources,
    "seed": cfg.seed,
    "driver": cfg.driver,
    "scenarios": {},
  }
  if cfg.dataset:
    return _evaluate_split(cfg, model, sources, report, device)
  for name in cfg.scenarios:
    tag = "" if cfg.driver == "kinematic" else f"_{cfg.driver}"
    root = frames_root / f"{name}{tag}_seed{cfg.seed}_{cfg.samples}"
    make_dataset(
      DatasetConfig(
        out=str(root),
        scenario=name,
        train_frames=0,
        val_frames=0,
        test_frames=cfg.samples,
        num_envs=cfg.num_envs,
        shard_frames=max(cfg.num_envs, 256),
        seed=cfg.seed,
        device=device,
        driver=cfg.driver,
      )
    )
    manifest = read_manifest(root)
    check_compatible(
      manifest,
      plain_data(model.cfg.grid),
      {
        "proprio_dim": model.cfg.proprio_dim,
        "num_waypoints": model.cfg.num_waypoints,
      },
      str(cfg.checkpoint),
    )
    frames = load_split(root, "test")

    def prepared(batch):
      return _prepared(batch, sources, device)

    metrics = evaluate(model, (prepared(b) for b in frames.batches(cfg.batch_size)))
    metrics["terrain_seed"] = manifest["splits"]["test"]["terrain_seed"]
    metrics["label_ceilings"] = label_ceilings(
      (prepared(b) for b in frames.batches(cfg.batch_size)), model.cfg.grid
    )
    report["scenarios"][name] = metrics
    if cfg.figures:
      from focusnav.evaluation.perception_figures import (
        plot_traversability,
        plot_waypoint_directions,
      )

      batch = prepared(frames.batch(torch.arange(min(4, len(frames)))))
      out = Path(cfg.figures)
      plot_traversability(model, batch, out / f"fig6a_{name}.png")
      plot_waypoint_directions(model, batch, out / f"fig6b_{name}.png")
  path = Path(cfg.json) if cfg.json else ckpt_dir / "perception_eval.json"
  write_json(report, path)
  report["json"] = str(path)
  return report


def _evaluate_split(cfg, model, sources: str, report: dict, device: str) -> dict:
  """``--dataset``: the metrics of one split of an existing dataset."""
  from focusnav.io import plain_data, write_json
  from focusnav.perception.dataset import check_compatible, load_split, read_manifest
  from focusnav.perception.pretrain import evaluate

  manifest = read_manifest(cfg.dataset)
  check_compatible(
    manifest,
    plain_data(model.cfg.grid),
    {"proprio_dim": model.cfg.proprio_dim, "num_waypoints": model.cfg.num_waypoints},
    str(cfg.checkpoint),
  )
  frames = load_split(cfg.dataset, cfg.split, cfg.max_frames)

  batches = frames.batches(cfg.batch_size)
  metrics = evaluate(model, (_prepared(b, sources, device) for b in batches))
  metrics["terrain_seed"] = manifest["splits"][cfg.split]["terrain_seed"]
  name = manifest["config"].get("scenario", "dataset")
  report.update(dataset=str(cfg.dataset), split=cfg.split, seed=None, driver=None)
  report["scenarios"][name] = metrics
  path = (
    Path(cfg.json)
    if cfg.json
    else Path(cfg.checkpoint).parent / (f"perception_eval_{cfg.split}.json")
  )
  write_json(report, path)
  report["json"] = str(path)
  return report


def _evaluate_geometric(cfg: EvaluatePerceptionConfig) -> dict:
  """``--model geometric``: tune the rule on ``--dataset``'s val split, score it on
  ``--split``."""
  from dataclasses import asdict

  from focusnav.grid import BevGridCfg
  from focusnav.io import write_json
  from focusnav.perception.dataset import load_split, read_manifest
  from focusnav.perception.geometric import score_geometric, tune_geometric

  if not cfg.dataset:
    raise ValueError("--model geometric needs --dataset (its val split tunes the rule)")
  if cfg.split == "val":
    raise ValueError("--model geometric is tuned on the val split: score another")
  manifest = read_manifest(cfg.dataset)
  grid = BevGridCfg(**manifest["grid"])
  sources = cfg.sources or "both"
  device = cfg.device or "cpu"

  def batches(split, limit=None):
    frames = load_split(cfg.dataset, split, limit)
    return [_prepared(b, sources, device) for b in frames.batches(cfg.batch_size)]

  rule, val_iou = tune_geometric(batches("val"), grid)
  metrics = score_geometric(batches(cfg.split, cfg.max_frames), grid, rule)
  metrics["terrain_seed"] = manifest["splits"][cfg.split]["terrain_seed"]
  name = manifest["config"].get("scenario", "dataset")
  report = {
    "model": "geometric",
    "rule": asdict(rule),
    "val_observed_iou": val_iou,
    "sources": sources,
    "dataset": str(cfg.dataset),
    "split": cfg.split,
    "scenarios": {name: metrics},
  }
  path = Path(cfg.json) if cfg.json else Path(cfg.dataset) / "geometric_eval.json"
  write_json(report, path)
  report["json"] = str(path)
  return report


def _prepared(batch: dict, sources: str, device: str) -> dict:
  """A frame batch on ``device`` with only ``sources``' points valid."""
  from focusnav.perception.pretrain import select_sources

  batch = {k: v.to(device) for k, v in batch.items()}
  batch["cloud"] = select_sources(batch["cloud"], sources)
  return batch
