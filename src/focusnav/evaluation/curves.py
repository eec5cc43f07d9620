"""Learning curves of a training run, drawn from its tensorboard event files."""

from __future__ import annotations

from pathlib import Path

CURVES = (
  ("Train/mean_reward", "mean episode reward"),
  ("Train/mean_episode_length", "mean episode length [steps]"),
)
"""rsl_rl's scalars that show whether PPO learns at all."""
DISTILL_CURVES = (
  ("Loss/behavior", "L_bc (behaviour cloning)"),
  ("Loss/traversability", "L_t (eq. 7)"),
  ("Loss/waypoints", "L_p (eq. 9)"),
  ("Loss/gate", "L_g (eq. 14)"),
)
"""The terms of eq. 15 a distillation run logs."""
DISTILL_PROGRESS = (
  ("Train/mean_episode_length", "mean episode length [steps]"),
  ("Metrics/goal/success", "success (episodes ended on the step)"),
)
"""Whether the distilled student walks: drawn beside the losses, on linear axes."""
KICKSTART_PANELS = (
  ("reward terms (per episode)", ("Episode_Reward/",), False),
  ("mean episode length [steps]", ("Train/mean_episode_length",), False),
  ("success (episodes ended on the step)", ("Metrics/goal/success",), False),
  ("terrain level (curriculum)", ("Curriculum/terrain_levels/mean_level",), False),
  (
    "kickstart weight, warm-start beta",
    ("Loss/kickstart_weight", "Loss/warm_start_beta"),
    False,
  ),
  ("distance to the pilot (MSE)", ("Loss/warm_start_bc", "Loss/kickstart"), True),
)
"""Panels of a kickstarted oracle run: (title, tags or a tag prefix ending in '/',
log axis)."""
ORACLE_PANELS = (
  ("reward terms (per episode)", ("Episode_Reward/",), False),
  ("mean episode reward", ("Train/mean_reward",), False),
  ("success (episodes ended on the step)", ("Metrics/goal/success",), False),
  ("traverse rate", ("Metrics/goal/traverse_rate",), False),
  ("terrain level (curriculum)", ("Curriculum/terrain_levels/mean_level",), False),
  ("exploration bias scale", ("Curriculum/velocity_bias/scale",), False),
  ("action noise std (PPO's Gaussian)", ("Policy/mean_std",), False),
  ("terminations (mjlab's Episode_Termination)", ("Episode_Termination/",), False),
)
"""Panels of a plain PPO oracle run that logs the goal metrics (the GuideOracle's
tasks do): what it is paid, whether it arrives, how far it gets."""


def _event_files(run_dir: str | Path) -> list[Path]:
  """Event files under ``run_dir``, oldest first (by the time in their names)."""

  def started(path: Path) -> float:
    try:
      return float(path.name.split("tfevents.")[1].split(".")[0])
    except (IndexError, ValueError):
      return 0.0

  return sorted(Path(run_dir).glob("**/events.out.tfevents.*"), key=started)


def read_scalars(run_dir: str | Path, tags=tuple(t for t, _ in CURVES)) -> dict:
  """tag -> (steps, values) from every event file under ``run_dir``. A resumed
  run's file replaces what it redid: from its first step of a tag on, the older
  files' points of that tag are dropped (a run resumed from an earlier checkpoint
  than the last one leaves no stale tail)."""
  from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

  files = _event_files(run_dir)
  if not files:
    raise FileNotFoundError(f"no tensorboard event files under {run_dir}")
  out: dict = {t: ([], []) for t in tags}
  for f in files:
    acc = EventAccumulator(str(f), size_guidance={"scalars": 0})
    acc.Reload()
    for t in tags:
      if t in acc.Tags().get("scalars", []):
        events = acc.Scalars(t)
        if not events:
          continue
        first = min(e.step for e in events)
        kept = [(s, v) for s, v in zip(*out[t], strict=True) if s < first]
        kept += [(e.step, e.value) for e in events]
        out[t] = ([s for s, _ in kept], [v for _, v in kept])
  return out


def scalar_tags(run_dir: str | Path) -> list[str]:
  """Every scalar tag of the event files under ``run_dir``."""
  from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

  tags: set[str] = set()
  for f in _event_files(run_dir):
    acc = EventAccumulator(str(f), size_guidance={"scalars": 1})
    acc.Reload()
    tags.update(acc.Tags().get("scalars", []))
  return sorted(tags)


def _style(ax, label: str) -> None:
  ax.set_xlabel("iteration")
  ax.set_title(label, fontsize=10)
  ax.grid(alpha=0.3)


def _save(fig, path: str | Path, title: str) -> Path:
  """Title, lay out, write (folders made) and close ``fig``; returns the path."""
  import matplotlib.pyplot as plt

  if title:
    fig.suptitle(title, fontsize=10)
  fig.tight_layout()
  path = Path(path)
  path.parent.mkdir(parents=True, exist_ok=True)
  fig.savefig(path, dpi=110)
  plt.close(fig)
  return path


def plot_kickstart_curves(
  run_dir: str | Path,
  path: str | Path,
  title: str = "",
  tags: list[str] | None = None,
  panel_spec: tuple = KICKSTART_PANELS,
) -> Path:
  """``panel_spec`` (default ``KICKSTART_PANELS``, of a ``focusnav train
  --kickstart`` run) of a run; returns the PNG. ``tags``: the run's scalar tags
  when the caller has read them already."""
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  tags = scalar_tags(run_dir) if tags is None else tags
  panels = []
  for label, wanted, log in panel_spec:
    chosen = [
      t
      for t in tags
      for w in wanted
      if (t.startswith(w) if w.endswith("/") else t == w)
    ]
    if chosen:
      panels.append((label, chosen, log))
  data = read_scalars(run_dir, tuple(t for _, chosen, _ in panels for t in chosen))
  fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 3.8))
  for ax, (label, chosen, log) in zip(axes, panels, strict=True):
    for tag in chosen:
      steps, values = data[tag]
      if log:  # a log axis shows the positive points only
        keep = [i for i, v in enumerate(values) if v > 0]
        steps, values = [steps[i] for i in keep], [values[i] for i in keep]
      ax.plot(steps, values, lw=1.0, label=tag.rsplit("/", 1)[-1])
    if log:
      ax.set_yscale("log")
    if len(chosen) > 1:
      ax.legend(fontsize=6 if len(chosen) > 4 else 8, ncol=2 if len(chosen) > 8 else 1)
    _style(ax, label)
  return _save(fig, path, title)


def plot_curves(run_dir: str | Path, path: str | Path, title: str = "") -> Path:
  """One panel per ``CURVES`` tag against the iteration, or per eq. 15 term
  (``DISTILL_CURVES``) for a distillation run, ``KICKSTART_PANELS`` for a
  kickstarted oracle, ``ORACLE_PANELS`` for another oracle run that logs the goal
  metrics; returns the PNG path."""
  tags = scalar_tags(run_dir)
  if "Loss/kickstart_weight" in tags:
    return plot_kickstart_curves(run_dir, path, title, tags)
  if "Metrics/goal/success" in tags and "Loss/behavior" not in tags:
    return plot_kickstart_curves(run_dir, path, title, tags, ORACLE_PANELS)
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  distill = read_scalars(
    run_dir, tuple(t for t, _ in (*DISTILL_CURVES, *DISTILL_PROGRESS))
  )
  curves = CURVES
  data = None
  if distill["Loss/behavior"][0]:
    # Terms a variant does not have (L_p, L_g of gallant) are logged as 0: left out.
    curves = tuple(c for c in DISTILL_CURVES if any(v != 0 for v in distill[c[0]][1]))
    curves += tuple(c for c in DISTILL_PROGRESS if distill[c[0]][0])
    data = distill
  if data is None:
    data = read_scalars(run_dir)
  fig, axes = plt.subplots(1, len(curves), figsize=(5.0 * len(curves), 3.6))
  for ax, (tag, label) in zip(axes, curves, strict=True):
    steps, values = data[tag]
    ax.plot(steps, values, lw=1.2)
    if data is distill and tag.startswith("Loss/"):
      ax.set_yscale("log")
    _style(ax, label)
  return _save(fig, path, title)


GAIT_PANELS = (
  ("L_bc (MSE to the teacher)", ("loss",), True),
  ("falls / episodes ended", ("fall_share",), False),
  ("mean episode length [steps]", ("mean_length",), False),
  ("beta (teacher's share)", ("beta",), False),
)
"""Panels of a ``focusnav gait`` run: (title, fields of metrics.jsonl, log axis)."""


def read_gait_metrics(path: str | Path) -> list[dict]:
  """The records of a gait run's ``metrics.jsonl`` (one per iteration, the last
  kept where a resumed run wrote an iteration twice), with ``fall_share`` added."""
  import json

  by_it: dict[int, dict] = {}
  for line in Path(path).read_text().splitlines():
    if line.strip():
      r = json.loads(line)
      r["fall_share"] = r["falls"] / r["episodes"] if r.get("episodes") else None
      by_it[int(r["iteration"])] = r
  return [by_it[k] for k in sorted(by_it)]


def plot_gait_curves(metrics: str | Path, path: str | Path, title: str = "") -> Path:
  """``GAIT_PANELS`` of a gait run's ``metrics.jsonl``, smoothed over 10 iterations
  (the raw values thin behind); returns the PNG."""
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  import numpy as np

  records = read_gait_metrics(metrics)
  fig, axes = plt.subplots(1, len(GAIT_PANELS), figsize=(4.4 * len(GAIT_PANELS), 3.6))
  for ax, (label, fields, log) in zip(axes, GAIT_PANELS, strict=True):
    for name in fields:
      pts = [(r["iteration"], r[name]) for r in records if r.get(name) is not None]
      if not pts:
        continue
      x, y = (np.asarray(v, dtype=float) for v in zip(*pts, strict=True))
      ax.plot(x, y, lw=0.6, alpha=0.35, color="C0")
      k = min(10, len(y))
      ax.plot(x[k - 1 :], np.convolve(y, np.ones(k) / k, "valid"), lw=1.4, color="C0")
    if log:
      ax.set_yscale("log")
    _style(ax, label)
  return _save(fig, path, title)
