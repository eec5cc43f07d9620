"""Paper Fig. 11 in simulation: success per real-world scene, a bar group per scene."""

from __future__ import annotations

from pathlib import Path

from focusnav.evaluation.table import FIG11_SCENES, METHOD_NAMES


def plot_fig11(
  summary: dict, out: str | Path, metric: str = "success_collision_free"
) -> Path:
  """Grouped bars of ``metric`` (%, reached without falling or colliding) for the
  scenes of Fig. 11 that ``summary`` (``focusnav.evaluation.table.summarize``) holds."""
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  import numpy as np

  scenes = [s for s in FIG11_SCENES if any(s in v for v in summary.values())]
  if not scenes:
    raise ValueError(f"no Fig. 11 scene ({', '.join(FIG11_SCENES)}) in the summary")
  methods = [m for m in summary if any(s in summary[m] for s in scenes)]
  x = np.arange(len(scenes))
  width = 0.8 / max(len(methods), 1)
  fig, ax = plt.subplots(figsize=(1.6 * len(scenes) + 2, 3.6))
  for i, method in enumerate(methods):
    means = [
      summary[method].get(s, {}).get(metric, {}).get("mean", np.nan) for s in scenes
    ]
    trials = [summary[method].get(s, {}).get("episodes", 0) for s in scenes]
    bars = ax.bar(
      x + (i - (len(methods) - 1) / 2) * width,
      means,
      width,
      label=METHOD_NAMES.get(method, method),
    )
    for bar, n in zip(bars, trials, strict=True):
      if n:
        ax.annotate(
          f"{n}",
          (bar.get_x() + bar.get_width() / 2, bar.get_height()),
          ha="center",
          va="bottom",
          fontsize=6,
          color="0.4",
        )
  ax.set_xticks(x, scenes, rotation=15)
  ax.set_ylim(0, 105)
  ax.set_ylabel("success without fall or collision (%)")
  ax.set_title("Fig. 11 scenes in simulation (labels: trials)", fontsize=10)
  ax.legend(fontsize=8, ncols=min(len(methods), 4))
  ax.grid(axis="y", alpha=0.3)
  fig.tight_layout()
  out = Path(out)
  out.parent.mkdir(parents=True, exist_ok=True)
  fig.savefig(out, dpi=130)
  plt.close(fig)
  return out
