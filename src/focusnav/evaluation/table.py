"""Episode records -> the paper's numbers: per-method summaries and Table 1 (pure).

A method's value for a metric is the mean over its training seeds (checkpoints) of the
per-checkpoint value, and its spread the sample standard deviation (ddof 1) over those
checkpoints, as the paper reports. With one checkpoint the spread is over evaluation
seeds instead, and the summary says so (``spread_over``).

A checkpoint's value is the mean over its episodes, except for the collision
frequency: contact onsets per 100 s pooled over the episodes (100 · Σ events /
Σ duration), so that a short episode weighs by its length and not as much as a
long one (``pooled_collision_frequency``; the per-episode rate stays in each record).
"""

from __future__ import annotations

import csv
import io
import math
from collections import defaultdict
from collections.abc import Iterable

import numpy as np

TABLE_METRICS = ("success", "traverse_rate", "collision_frequency", "stability")
"""Table 1's columns, in order."""
PERCENT = {"success", "success_collision_free", "traverse_rate"}
"""Stored as fractions, reported in %."""
HIGHER_IS_BETTER = {
  "success": True,
  "success_collision_free": True,
  "traverse_rate": True,
  "collision_frequency": False,
  "stability": True,
}
HEADERS = {
  "success": ("E_success (%)", r"$E_{\mathrm{success}}(\%)\uparrow$"),
  "traverse_rate": ("E_traverse (%)", r"$E_{\mathrm{traverse}}(\%)\uparrow$"),
  "collision_frequency": ("E_collision (%)", r"$E_{\mathrm{collision}}(\%)\downarrow$"),
  "stability": ("E_stability", r"$E_{\mathrm{stability}}\uparrow$"),
}
TABLE1_LAYOUT = (
  ("Static", (("Flat", "flat-static"), ("Unstructured", "unstructured-static"))),
  ("Dynamic", (("Flat", "flat-dynamic"), ("Unstructured", "unstructured-dynamic"))),
)
"""Table 1: blocks (obstacles) of columns (terrain), each one scenario."""
TABLE1_SCENARIOS = tuple(sc for _, cols in TABLE1_LAYOUT for _, sc in cols)
FIG11_SCENES = (
  "slope-22",
  "stairs-16cm",
  "flat-boxes",
  "slope-dynamic",
  "slope-boxes",
  "stairs-boxes",
)
"""The real-world scenes of paper Fig. 11, as simulated scenarios."""
METHOD_NAMES = {
  "gallant": "Gallant",
  "pgca": "PGCA",
  "wgsca_only": "WGSCA-Only",
  "focusnav": "FocusNav",
}

PAPER_TABLE1: dict[str, dict[str, tuple[tuple[float, float], ...]]] = {
  # method -> scenario -> (success, traverse, collision, stability) as (mean, std).
  "Gallant": {
    "flat-static": ((85.45, 2.12), (88.30, 3.45), (2.65, 0.32), (0.79, 0.04)),
    "unstructured-static": ((60.14, 3.56), (65.55, 4.12), (4.42, 0.45), (0.61, 0.05)),
    "flat-dynamic": ((68.23, 4.15), (72.12, 5.22), (8.45, 0.89), (0.67, 0.05)),
    "unstructured-dynamic": ((50.32, 7.67), (53.15, 8.12), (12.55, 1.25), (0.55, 0.07)),
  },
  "PGCA": {
    "flat-static": ((90.67, 1.55), (92.12, 2.05), (2.24, 0.15), (0.82, 0.03)),
    "unstructured-static": ((71.89, 2.89), (75.34, 3.21), (3.52, 0.25), (0.70, 0.04)),
    "flat-dynamic": ((75.45, 3.25), (78.88, 4.05), (6.62, 0.65), (0.72, 0.04)),
    "unstructured-dynamic": ((63.67, 5.45), (66.23, 5.15), (8.94, 0.88), (0.62, 0.06)),
  },
  "WGSCA-Only": {
    "flat-static": ((95.12, 0.85), (96.45, 1.15), (1.69, 0.06), (0.84, 0.02)),
    "unstructured-static": ((82.23, 2.01), (85.17, 2.55), (2.58, 0.09), (0.73, 0.05)),
    "flat-dynamic": ((84.34, 1.85), (88.12, 2.45), (3.88, 0.22), (0.77, 0.03)),
    "unstructured-dynamic": ((74.15, 3.15), (78.78, 4.25), (4.32, 0.35), (0.68, 0.05)),
  },
  "FocusNav": {
    "flat-static": ((97.54, 0.35), (98.88, 0.52), (1.42, 0.05), (0.88, 0.02)),
    "unstructured-static": ((91.15, 0.88), (93.20, 1.12), (2.08, 0.08), (0.81, 0.03)),
    "flat-dynamic": ((93.45, 1.02), (94.42, 1.85), (3.75, 0.15), (0.84, 0.06)),
    "unstructured-dynamic": ((87.02, 1.15), (89.17, 2.99), (4.56, 0.21), (0.76, 0.04)),
  },
}
"""The paper's Table 1 (3 training seeds x 100 episodes each), for ``--reference
paper``; rows are labelled as the paper's wherever they are shown."""

PAPER_SUFFIX = " (paper)"
PM = r"\pm"


def _scale(metric: str) -> float:
  return 100.0 if metric in PERCENT else 1.0


POOLED = "collision_frequency"
"""The metric that is pooled over episodes (a rate per unit time), not averaged."""


def episode_collisions(record: dict) -> float:
  """Contact onsets of one episode record (``collisions``, or recovered from its
  per-episode rate and duration for records written before that key)."""
  if "collisions" in record:
    return float(record["collisions"])
  return float(record["collision_frequency"]) * float(record["duration_s"]) / 100.0


def pooled_collision_frequency(records: Iterable[dict]) -> float:
  """100 · Σ contact onsets / Σ duration [s] over episode records: onsets per 100 s
  (the unit of Table 1's E_collision)."""
  rows = list(records)
  time = sum(float(r["duration_s"]) for r in rows)
  return 100.0 * sum(episode_collisions(r) for r in rows) / max(time, 1e-9)


def _value(rows: list[dict], metric: str) -> float:
  """One group's (checkpoint's, seed's) value of ``metric``, in the table's units."""
  if metric == POOLED and all("duration_s" in r for r in rows):
    return pooled_collision_frequency(rows)
  return float(np.mean([r[metric] for r in rows])) * _scale(metric)


def summarize(
  records: Iterable[dict],
  metrics: tuple[str, ...] = (*TABLE_METRICS, "success_collision_free"),
) -> dict[str, dict[str, dict]]:
  """Records -> ``{method: {scenario: {metric: {mean, std, n}, episodes,
  checkpoints, seeds, spread_over}}}``, metrics in the units of the table.

  Each record needs ``method``, ``scenario``, ``checkpoint`` (index of the training
  seed), ``seed`` (evaluation seed) and the metrics.
  """
  groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
  for r in records:
    groups[(r["method"], r["scenario"])].append(r)
  out: dict[str, dict[str, dict]] = defaultdict(dict)
  for (method, scenario), rows in sorted(groups.items()):
    checkpoints = sorted({r["checkpoint"] for r in rows})
    seeds = sorted({r["seed"] for r in rows})
    if len(checkpoints) > 1:
      by, spread = "checkpoint", "training seeds"
    elif len(seeds) > 1:
      by, spread = "seed", "evaluation seeds"
    else:
      by, spread = None, "episodes"
    entry: dict = {
      "episodes": len(rows),
      "checkpoints": len(checkpoints),
      "seeds": seeds,
      "spread_over": spread,
    }
    entry["outcomes"] = outcomes(rows)
    for m in metrics:
      if by is None and m == POOLED:
        vals = np.array([_value(rows, m)])
      elif by is None:
        vals = np.array([r[m] for r in rows], dtype=float) * _scale(m)
      else:
        keys = sorted({r[by] for r in rows})
        vals = np.array([_value([r for r in rows if r[by] == k], m) for k in keys])
      std = float(vals.std(ddof=1)) if len(vals) > 1 else 0.0
      entry[m] = {"mean": float(vals.mean()), "std": std, "n": len(vals)}
    out[method][scenario] = entry
  return dict(out)


def outcomes(rows: list[dict]) -> dict[str, float | None]:
  """Why the episodes of ``rows`` ended, as shares in %: ``success``, ``fall`` (a
  failure: a fall, an illegal contact, the simulator), ``time_out`` (neither), with
  ``time_out_traverse`` the mean traverse rate of the time-outs in % (None without
  any), and ``required_speed`` the median geodesic length over the time budget
  [m/s] (None where the records do not hold it). From records with the motion
  diagnostics (``GoalCommand``'s ``MOTION_KEYS``): ``walk_speed`` the mean distance
  walked over duration [m/s], and ``time_out_turning`` / ``_waiting`` /
  ``_stalled`` the share of the time-outs' time spent turning in place, waiting by
  a moving obstacle and standing otherwise [%] (None without them); ``by_terrain``
  the same three shares per sub-terrain (``by_terrain``)."""
  n = max(len(rows), 1)
  success, fall, time_out = _ends(rows)
  moved = [r for r in rows if "path_m" in r and "duration_s" in r]
  speeds = [
    r["geodesic0_m"] / max(r["t_max_s"], 1e-9)
    for r in rows
    if "geodesic0_m" in r and "t_max_s" in r
  ]
  return {
    "success": 100.0 * len(success) / n,
    "fall": 100.0 * len(fall) / n,
    "time_out": 100.0 * len(time_out) / n,
    "time_out_traverse": (
      100.0 * float(np.mean([r["traverse_rate"] for r in time_out]))
      if time_out
      else None
    ),
    "required_speed": float(np.median(speeds)) if speeds else None,
    "walk_speed": (
      float(np.mean([r["path_m"] / max(r["duration_s"], 1e-9) for r in moved]))
      if moved
      else None
    ),
    **{f"time_out_{k}": _time_share(time_out, f"{k}_s") for k in MOTION_SHARES},
    "by_terrain": by_terrain(rows),
  }


def by_terrain(rows: list[dict]) -> dict[str, dict[str, float]] | None:
  """Per sub-terrain of the episodes' tiles (the records' ``terrain``): ``episodes``
  and the shares in % of ``success``, ``fall`` and ``time_out``; None unless the
  records name at least two sub-terrains."""
  kinds = sorted({r["terrain"] for r in rows if "terrain" in r})
  if len(kinds) < 2:
    return None
  out = {}
  for kind in kinds:
    group = [r for r in rows if r.get("terrain") == kind]
    success, fall, time_out = _ends(group)
    out[kind] = {
      "episodes": len(group),
      "success": 100.0 * len(success) / len(group),
      "fall": 100.0 * len(fall) / len(group),
      "time_out": 100.0 * len(time_out) / len(group),
    }
  return out


def _ends(rows: list[dict]) -> tuple[list[dict], list[dict], list[dict]]:
  """``rows`` split by how each episode ended: successes, failures (a fall, an
  illegal contact, the simulator) and time-outs (neither)."""
  success = [r for r in rows if r["success"] >= 0.5]
  fall = [r for r in rows if r["success"] < 0.5 and r.get("failed", 0.0) >= 0.5]
  time_out = [r for r in rows if r["success"] < 0.5 and r.get("failed", 0.0) < 0.5]
  return success, fall, time_out


MOTION_SHARES = ("turning", "waiting", "stalled")
"""The motion diagnostics ``outcomes`` reports for the time-outs."""


def _time_share(rows: list[dict], key: str) -> float | None:
  """Share of the total duration of ``rows`` spent in ``key`` [%] (None where no
  row holds it)."""
  held = [r for r in rows if key in r]
  total = sum(r["duration_s"] for r in held)
  if not held or total <= 0:
    return None
  return 100.0 * sum(r[key] for r in held) / total


def over_budget_share(records: Iterable[dict], top_speed: float) -> dict[str, float]:
  """Per scenario, the share of episodes whose geodesic length over their time budget
  (``geodesic0_m / t_max_s``) exceeds ``top_speed`` [m/s]: a ceiling on the success
  of any policy that walks no faster (each episode counted once, whatever the
  method; records without ``t_max_s`` are skipped)."""
  seen: dict[str, dict[tuple, bool]] = defaultdict(dict)
  for r in records:
    if "t_max_s" not in r or "geodesic0_m" not in r:
      continue
    key = (r.get("seed"), r.get("episode"))
    seen[r["scenario"]][key] = r["geodesic0_m"] / max(r["t_max_s"], 1e-9) > top_speed
  return {sc: sum(v.values()) / len(v) for sc, v in sorted(seen.items()) if v}


def with_paper_reference(summary: dict) -> dict:
  """``summary`` plus the paper's Table 1 rows, named ``<Method> (paper)``."""
  out = dict(summary)
  for method, scenarios in PAPER_TABLE1.items():
    out[method + PAPER_SUFFIX] = {
      sc: {
        m: {"mean": v[0], "std": v[1], "n": 3}
        for m, v in zip(TABLE_METRICS, values, strict=True)
      }
      | {"spread_over": "training seeds (paper)"}
      for sc, values in scenarios.items()
    }
  return out


def _display(method: str) -> str:
  return METHOD_NAMES.get(method, method)


def best_value(summary: dict, scenario: str, metric: str) -> float | None:
  """Best mean of ``metric`` on ``scenario`` among this run's methods (not the paper's
  rows), or None when no method has it."""
  vals = [
    s[scenario][metric]["mean"]
    for method, s in summary.items()
    if not method.endswith(PAPER_SUFFIX)
    and scenario in s
    and not math.isnan(s[scenario][metric]["mean"])
  ]
  if not vals:
    return None
  return max(vals) if HIGHER_IS_BETTER[metric] else min(vals)


def _cell(
  summary: dict, method: str, scenario: str, metric: str, bold: str
) -> str | None:
  """``mean ± std`` of one method, scenario and metric (None if not run); ``bold``
  formats the best value of this run's methods."""
  entry = summary[method].get(scenario, {}).get(metric)
  if entry is None:
    return None
  text = f"{entry['mean']:.2f} ± {entry['std']:.2f}"
  best = best_value(summary, scenario, metric)
  if (
    best is not None
    and not method.endswith(PAPER_SUFFIX)
    and round(entry["mean"], 2) == round(best, 2)
  ):
    return bold.format(text)
  return text


def row_order(summary: dict) -> list[str]:
  order = list(METHOD_NAMES)
  ours = sorted(
    (m for m in summary if not m.endswith(PAPER_SUFFIX)),
    key=lambda m: (order.index(m) if m in order else -1, m),
  )
  paper = [m for m in summary if m.endswith(PAPER_SUFFIX)]
  return ours + paper


def spread_note(summary: dict) -> str:
  """The "mean ± std over ..." line of this run's methods ("" when none says)."""
  spreads = sorted(
    {
      e.get("spread_over", "")
      for method, s in summary.items()
      if not method.endswith(PAPER_SUFFIX)
      for e in s.values()
    }
    - {""}
  )
  return (
    "mean ± sample std (ddof 1) over "
    + " / ".join(spreads)
    + "; E_collision: contact onsets per 100 s pooled over each one's episodes"
    if spreads
    else ""
  )


def other_scenarios(summary: dict) -> list[str]:
  """The scenarios of this run's methods (not the paper's rows) that are not Table
  1's: Fig. 11's scenes first, in the figure's order, then the rest by name."""
  ran = {
    sc
    for method, s in summary.items()
    if not method.endswith(PAPER_SUFFIX)
    for sc in s
    if sc not in TABLE1_SCENARIOS
  }
  return [sc for sc in FIG11_SCENES if sc in ran] + sorted(ran - set(FIG11_SCENES))


def _share(entry: dict, key: str) -> str:
  value = (entry.get("outcomes") or {}).get(key)
  return "-" if value is None else f"{value:.1f}"


def scenes_markdown(summary: dict) -> str:
  """The scenarios outside Table 1 (``other_scenarios``) as Markdown, one row per
  scenario and method: success, falls and time-outs (with the time-outs' traverse
  rate) in % of the episodes, then the traverse rate, collisions per 100 s and
  stability as mean ± std; "" when there are none."""
  scenes = other_scenarios(summary)
  if not scenes:
    return ""
  head = [
    "Scenario", "Method", "success (%)", "falls (%)", "time-outs (%) (traverse %)",
    "E_traverse (%)", "E_collision (/100 s)", "E_stability", "episodes",
  ]  # fmt: skip
  lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
  for sc in scenes:
    for method in row_order(summary):
      entry = summary[method].get(sc)
      if entry is None or method.endswith(PAPER_SUFFIX):
        continue
      traverse = (entry.get("outcomes") or {}).get("time_out_traverse")
      time_out = _share(entry, "time_out") + (
        f" ({traverse:.0f})" if traverse is not None else ""
      )
      cells = [
        sc,
        _display(method),
        _cell(summary, method, sc, "success", "**{}**") or "-",
        _share(entry, "fall"),
        time_out,
        *(
          _cell(summary, method, sc, m, "**{}**") or "-"
          for m in ("traverse_rate", "collision_frequency", "stability")
        ),
        str(entry.get("episodes", "-")),
      ]
      lines.append("| " + " | ".join(cells) + " |")
  return "\n".join(lines) + "\n"


def table_markdown(summary: dict) -> str:
  """Table 1 as Markdown, in the paper's layout: flat and unstructured columns (four
  metrics each), a static and a dynamic block of rows, the best value of this run's
  methods in bold, and what the spread is over. Scenarios outside Table 1 (Fig.
  11's scenes, the crowd) follow in a table of their own (``scenes_markdown``); a
  run of those alone gets that table only."""
  note = spread_note(summary)
  scenes = scenes_markdown(summary)
  ours = [m for m in summary if not m.endswith(PAPER_SUFFIX)]
  if scenes and not any(sc in summary[m] for m in ours for sc in TABLE1_SCENARIOS):
    return scenes + (f"\n{note}.\n" if note else "")
  terrains = [terrain for terrain, _ in TABLE1_LAYOUT[0][1]]
  head = ["Method"] + [f"{t} {HEADERS[m][0]}" for t in terrains for m in TABLE_METRICS]
  lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
  for block, cols in TABLE1_LAYOUT:
    lines.append(f"| **{block} obstacles** |" + " |" * (len(head) - 1))
    for method in row_order(summary):
      cells = [
        _cell(summary, method, sc, m, "**{}**") or "-"
        for _, sc in cols
        for m in TABLE_METRICS
      ]
      lines.append("| " + " | ".join([_display(method), *cells]) + " |")
  table = "\n".join(lines) + "\n"
  if scenes:
    table += "\nOther scenarios:\n\n" + scenes
  return table + (f"\n{note}.\n" if note else "")


def table_csv(summary: dict) -> str:
  """Table 1 as CSV, one line per method, scenario and metric (mean, std, n); the
  scenarios outside Table 1 (``other_scenarios``) after Table 1's."""
  buf = io.StringIO()
  writer = csv.writer(buf, lineterminator="\n")
  writer.writerow(["method", "scenario", "metric", "mean", "std", "n", "spread_over"])
  scenarios = [*TABLE1_SCENARIOS, *other_scenarios(summary)]
  for method in row_order(summary):
    for sc in scenarios:
      entry = summary[method].get(sc)
      if entry is None:
        continue
      for m in TABLE_METRICS:
        e = entry[m]
        writer.writerow(
          [
            _display(method),
            sc,
            m,
            f"{e['mean']:.4f}",
            f"{e['std']:.4f}",
            e["n"],
            entry.get("spread_over", ""),
          ]
        )
  return buf.getvalue()


def table_latex(summary: dict) -> str:
  """Table 1 in the paper's LaTeX layout: flat / unstructured columns, the static and
  the dynamic block as row groups, the best value in bold."""
  head = " & ".join(HEADERS[m][1] for m in TABLE_METRICS)
  lines = [
    r"\begin{tabular}{l cccc cccc}",
    r"\toprule",
    r"\multirow{2}{*}{\textbf{Method}} & \multicolumn{4}{c}{Flat Terrain} & "
    r"\multicolumn{4}{c}{Unstructured Terrain} \\",
    r"\cmidrule(lr){2-5} \cmidrule(lr){6-9}",
    f"& {head} & {head} \\\\",
  ]
  for block, cols in TABLE1_LAYOUT:
    lines += [
      r"\midrule",
      rf"\multicolumn{{9}}{{l}}{{\textbf{{{block} Obstacle Environment}}}}\\",
      r"\cmidrule{1-9}",
    ]
    for method in row_order(summary):
      cells = []
      for _, sc in cols:
        for m in TABLE_METRICS:
          text = _cell(summary, method, sc, m, r"\mathbf{{{}}}")
          cells.append("--" if text is None else "$" + text.replace(" ± ", PM) + "$")
      name = _display(method).replace("_", r"\_")
      lines.append(" & ".join([name, *cells]) + r" \\")
  lines += [r"\bottomrule", r"\end{tabular}"]
  return "\n".join(lines) + "\n"


def format_summary(summary: dict) -> str:
  """Plain text for the terminal: one line per method and scenario, mean ± std of
  every metric, the episodes and what the spread is over."""
  metrics = (*TABLE_METRICS, "success_collision_free")
  head = ["method", "scenario", *metrics, "episodes", "spread over"]
  rows = [head]
  for method in row_order(summary):
    for sc, e in summary[method].items():
      rows.append(
        [
          _display(method),
          sc,
          *(
            f"{e[m]['mean']:.2f} ± {e[m]['std']:.2f}" if m in e else "-"
            for m in metrics
          ),
          str(e.get("episodes", "-")),
          e.get("spread_over", ""),
        ]
      )
  widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
  return "\n".join(
    "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows
  )
