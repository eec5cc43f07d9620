"""Pretraining runs side by side: their settings, validation and held-out metrics.

A run is a ``focusnav pretrain`` folder: ``checkpoint.pt`` (its config and validation
history) and the held-out reports that ``focusnav evaluate-perception`` wrote into it
(``--json``). The comparison is a Markdown table per held-out report name, the
validation curves, and the held-out IoU against the training frames for the runs that
differ only in their data size (same sources and loss).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class PerceptionRun:
  """One pretraining run as read from its folder."""

  name: str
  """The folder's name."""
  config: dict
  """``focusnav pretrain``'s config as saved (sources, loss, train_frames, ...)."""
  train_frames: int | None
  """Training frames it saw (``train_frames`` or the split's size; None when the
  dataset folder is gone and the run did not name a count)."""
  history: list[dict]
  """Validation metrics per evaluation step."""
  heldout: dict[str, dict] = field(default_factory=dict)
  """Report name (file stem) -> ``evaluate-perception`` report."""

  @property
  def steps(self) -> int:
    return int(self.history[-1]["step"]) if self.history else 0


def _split_frames(dataset: str | None) -> int | None:
  """Frames in the training split of a dataset folder (None when it is gone)."""
  if not dataset:
    return None
  path = Path(dataset) / "manifest.json"
  if not path.is_file():
    return None
  manifest = json.loads(path.read_text())
  return sum(e["frames"] for e in manifest["splits"]["train"]["shards"])


def load_run(folder: str | Path, heldout: tuple[str, ...]) -> PerceptionRun:
  """Read a run folder; ``heldout`` names the report files (``<name>.json``) to read,
  those missing are left out."""
  from focusnav.io import read_checkpoint_file

  folder = Path(folder)
  ckpt_path = folder / "checkpoint.pt"
  if not ckpt_path.is_file():
    raise FileNotFoundError(f"{folder}: no checkpoint.pt (not a pretrain run folder)")
  ckpt = read_checkpoint_file(ckpt_path)
  if "history" not in ckpt or "config" not in ckpt:
    raise ValueError(f"{ckpt_path}: not a focusnav pretrain checkpoint")
  config = ckpt["config"]
  frames = config.get("train_frames") or _split_frames(config.get("dataset"))
  reports = {}
  for name in heldout:
    path = folder / f"{name}.json"
    if path.is_file():
      reports[name] = json.loads(path.read_text())
  count = int(frames) if frames else None
  return PerceptionRun(folder.name, config, count, ckpt["history"], reports)


HELDOUT_COLUMNS = (
  ("IoU all", lambda m: m["traversability_all"]["iou"]),
  ("IoU observed", lambda m: m["traversability_observed"]["iou"]),
  ("AP", lambda m: m["traversability_all"].get("average_precision")),
  ("recall unobserved", lambda m: m.get("traversability_unobserved", {}).get("recall")),
  ("collision-free", lambda m: m.get("waypoints", {}).get("collision_free")),
  ("ADE [m]", lambda m: m.get("waypoints", {}).get("ade")),
)
"""Per scenario: (column, metric of a report's scenario entry)."""


def _fmt(value) -> str:
  return "–" if value is None else f"{value:.3f}"


def markdown_tables(runs: list[PerceptionRun]) -> str:
  """One table of settings and final validation, then one per held-out report name
  (rows: runs; columns: each scenario's ``HELDOUT_COLUMNS``)."""
  lines = [
    "| run | sources | loss | train frames | steps | val IoU all | val IoU observed | val ADE [m] |",
    "|---|---|---|---|---|---|---|---|",
  ]  # fmt: skip
  for r in runs:
    last = r.history[-1] if r.history else {}
    lines.append(
      f"| {r.name} | {r.config.get('sources')} | {r.config.get('loss', 'bce')} "
      f"| {r.train_frames or '–'} | {r.steps} "
      f"| {_fmt(last.get('traversability_all', {}).get('iou'))} "
      f"| {_fmt(last.get('traversability_observed', {}).get('iou'))} "
      f"| {_fmt(last.get('waypoints', {}).get('ade'))} |"
    )
  names = sorted({n for r in runs for n in r.heldout})
  for name in names:
    scenarios = sorted(
      {s for r in runs for s in r.heldout.get(name, {}).get("scenarios", {})}
    )
    head = ["run"] + [f"{s}: {c}" for s in scenarios for c, _ in HELDOUT_COLUMNS]
    lines += ["", f"Held-out `{name}`:", "", "| " + " | ".join(head) + " |"]
    lines.append("|" + "---|" * len(head))
    for r in runs:
      report = r.heldout.get(name)
      if report is None:
        continue
      cells = [r.name]
      for s in scenarios:
        m = report["scenarios"].get(s)
        cells += [_fmt(get(m) if m else None) for _, get in HELDOUT_COLUMNS]
      lines.append("| " + " | ".join(cells) + " |")
  return "\n".join(lines) + "\n"


def size_series(
  runs: list[PerceptionRun],
) -> dict[tuple[str, str], list[PerceptionRun]]:
  """(sources, loss) -> its runs by training frames, where at least two sizes exist."""
  groups: dict[tuple[str, str], list[PerceptionRun]] = {}
  for r in runs:
    if r.train_frames is None:
      continue
    groups.setdefault(
      (r.config.get("sources"), r.config.get("loss", "bce")), []
    ).append(r)
  return {
    k: sorted(v, key=lambda r: r.train_frames)
    for k, v in groups.items()
    if len({r.train_frames for r in v}) >= 2
  }


def plot_dataset_size(
  runs: list[PerceptionRun], heldout: str, path: Path
) -> Path | None:
  """Held-out non-traversable IoU (all and observed cells) and collision-free paths
  against the training frames, one line per scenario and series; None when no
  series has two sizes with the report."""
  import matplotlib

  from focusnav.evaluation.curves import _save

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  import matplotlib.ticker

  series = {
    k: [r for r in v if heldout in r.heldout] for k, v in size_series(runs).items()
  }
  series = {k: v for k, v in series.items() if len(v) >= 2}
  if not series:
    return None
  panels = tuple(
    c for c in HELDOUT_COLUMNS if c[0] in ("IoU all", "IoU observed", "collision-free")
  )
  fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.4))
  for ax, (title, get) in zip(axes, panels, strict=True):
    for (sources, loss), rs in series.items():
      scenarios = sorted(rs[0].heldout[heldout]["scenarios"])
      for s in scenarios:
        xs = [r.train_frames for r in rs]
        ys = [get(r.heldout[heldout]["scenarios"][s]) for r in rs]
        ax.plot(xs, ys, "o-", label=f"{s} ({sources}, {loss})")
    ax.set_xscale("log")
    sizes = sorted({r.train_frames for rs in series.values() for r in rs})
    ax.set_xticks(sizes, [f"{n / 1000:.3g}k" for n in sizes])
    ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
    ax.set_xlabel("training frames")
    ax.set_title(f"held-out {title}", fontsize=10)
    ax.grid(alpha=0.3)
  axes[0].legend(fontsize=7)
  return _save(fig, path, f"Dataset size (held-out frames: {heldout})")
