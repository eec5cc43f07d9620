"""``report.html``: one self-contained page of an evaluation (images embedded)."""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

from focusnav.evaluation.table import (
  HEADERS,
  METHOD_NAMES,
  PAPER_SUFFIX,
  TABLE1_LAYOUT,
  TABLE_METRICS,
  best_value,
  row_order,
  spread_note,
)

CSS = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1100px; color: #222; }
table { border-collapse: collapse; font-size: 13px; margin: 1em 0; }
th, td { border: 1px solid #bbb; padding: 3px 7px; text-align: center; }
th { background: #eee; } td.method { text-align: left; } tr.block td { background: #f6f6f6;
  font-weight: bold; text-align: left; } tr.paper td { color: #666; font-style: italic; }
.note { color: #a33; } img { max-width: 100%; border: 1px solid #ddd; margin: 4px 0; }
figure { display: inline-block; margin: 6px; vertical-align: top; max-width: 48%; }
figcaption { font-size: 12px; color: #555; } pre { background: #f4f4f4; padding: 8px; }
"""


def _img(path: str | Path) -> str:
  data = base64.b64encode(Path(path).read_bytes()).decode()
  return (
    f'<img alt="{html.escape(Path(path).name)}" src="data:image/png;base64,{data}">'
  )


def table_html(summary: dict) -> str:
  """Table 1 as an HTML table (same layout and bold rule as the Markdown one)."""
  terrains = [t for t, _ in TABLE1_LAYOUT[0][1]]
  head = "".join(f"<th colspan=4>{t} terrain</th>" for t in terrains)
  sub = "".join(f"<th>{HEADERS[m][0]}</th>" for _ in terrains for m in TABLE_METRICS)
  rows = [f"<tr><th rowspan=2>Method</th>{head}</tr>", f"<tr>{sub}</tr>"]
  for block, cols in TABLE1_LAYOUT:
    rows.append(f'<tr class="block"><td colspan=9>{block} obstacles</td></tr>')
    for method in row_order(summary):
      cells = []
      for _, sc in cols:
        for m in TABLE_METRICS:
          e = summary[method].get(sc, {}).get(m)
          if e is None:
            cells.append("<td>-</td>")
            continue
          text = f"{e['mean']:.2f} ± {e['std']:.2f}"
          best = best_value(summary, sc, m)
          bold = (
            best is not None
            and not method.endswith(PAPER_SUFFIX)
            and round(e["mean"], 2) == round(best, 2)
          )
          cells.append(f"<td><b>{text}</b></td>" if bold else f"<td>{text}</td>")
      cls = ' class="paper"' if method.endswith(PAPER_SUFFIX) else ""
      name = html.escape(METHOD_NAMES.get(method, method))
      rows.append(f'<tr{cls}><td class="method">{name}</td>{"".join(cells)}</tr>')
  return '<table id="table1">' + "".join(rows) + "</table>"


def scenarios_html(summary: dict) -> str:
  """Every method and scenario of this run (Table 1's and the others) with all five
  metrics, the episodes and what the spread is over."""
  metrics = (*TABLE_METRICS, "success_collision_free")
  names = {
    **{m: HEADERS[m][0] for m in TABLE_METRICS},
    "success_collision_free": "collision-free success (%)",
  }
  head = "".join(f"<th>{names[m]}</th>" for m in metrics)
  rows = [
    f"<tr><th>Method</th><th>Scenario</th>{head}<th>episodes</th><th>spread over</th></tr>"
  ]
  for method in row_order(summary):
    if method.endswith(PAPER_SUFFIX):
      continue
    for sc, e in summary[method].items():
      cells = "".join(
        f"<td>{e[m]['mean']:.2f} ± {e[m]['std']:.2f}</td>" if m in e else "<td>-</td>"
        for m in metrics
      )
      rows.append(
        f'<tr><td class="method">{html.escape(METHOD_NAMES.get(method, method))}</td>'
        f"<td>{html.escape(sc)}</td>{cells}<td>{e.get('episodes', '-')}</td>"
        f"<td>{html.escape(str(e.get('spread_over', '')))}</td></tr>"
      )
  return '<table id="scenarios">' + "".join(rows) + "</table>"


def outcomes_html(summary: dict) -> str:
  """Why each method's episodes ended, per scenario (``table.outcomes``): the shares
  of successes, falls and time-outs, how far the time-outs got and where their
  time went (turning in place, waiting by a moving obstacle, standing otherwise)."""
  rows = [
    "<tr><th>Method</th><th>Scenario</th><th>success (%)</th><th>falls (%)</th>"
    "<th>time-outs (%)</th><th>time-outs' traverse (%)</th>"
    "<th>time-outs turning / waiting / standing (% of their time)</th>"
    "<th>asked speed, median (m/s)</th><th>walked speed, mean (m/s)</th>"
    "<th>episodes</th></tr>"
  ]

  def fmt(v, digits=1):
    return "-" if v is None else f"{v:.{digits}f}"

  for method in row_order(summary):
    if method.endswith(PAPER_SUFFIX):
      continue
    for sc, e in summary[method].items():
      o = e.get("outcomes")
      if o is None:
        continue
      motion = " / ".join(
        fmt(o.get(f"time_out_{k}")) for k in ("turning", "waiting", "stalled")
      )
      rows.append(
        f'<tr><td class="method">{html.escape(METHOD_NAMES.get(method, method))}</td>'
        f"<td>{html.escape(sc)}</td><td>{fmt(o['success'])}</td>"
        f"<td>{fmt(o['fall'])}</td><td>{fmt(o['time_out'])}</td>"
        f"<td>{fmt(o['time_out_traverse'])}</td><td>{motion}</td>"
        f"<td>{fmt(o['required_speed'], 2)}</td>"
        f"<td>{fmt(o.get('walk_speed'), 2)}</td><td>{e.get('episodes', '-')}</td></tr>"
      )
  table = '<table id="outcomes">' + "".join(rows) + "</table>"
  return table + terrain_outcomes_html(summary)


def terrain_outcomes_html(summary: dict) -> str:
  """The successes, falls and time-outs per sub-terrain (``table.by_terrain``) of
  each scenario whose world mixes several; empty where none does."""
  rows = [
    "<tr><th>Method</th><th>Scenario</th><th>sub-terrain</th><th>episodes</th>"
    "<th>success (%)</th><th>falls (%)</th><th>time-outs (%)</th></tr>"
  ]
  for method in row_order(summary):
    if method.endswith(PAPER_SUFFIX):
      continue
    for sc, e in summary[method].items():
      kinds = (e.get("outcomes") or {}).get("by_terrain") or {}
      for kind, o in kinds.items():
        rows.append(
          f'<tr><td class="method">{html.escape(METHOD_NAMES.get(method, method))}'
          f"</td><td>{html.escape(sc)}</td><td>{html.escape(kind)}</td>"
          f"<td>{o['episodes']}</td><td>{o['success']:.1f}</td>"
          f"<td>{o['fall']:.1f}</td><td>{o['time_out']:.1f}</td></tr>"
        )
  if len(rows) == 1:
    return ""
  return (
    "<h3>Outcomes by sub-terrain</h3>"
    '<table id="outcomes-by-terrain">' + "".join(rows) + "</table>"
  )


def write_report(
  out_dir: str | Path,
  summary: dict,
  figures: dict[str, list[str]],
  config: dict,
  note: str = "",
  title: str = "FocusNav evaluation",
  ordering: str = "",
) -> Path:
  """Write ``out_dir/report.html``: the note, the table, the paper's ordering of the
  methods as measured (``ordering``, a paragraph of
  ``focusnav.evaluation.ordering.ordering_text``), Fig. 11, every figure and the
  configuration (the command's fields and the checkpoints) that produced them."""
  out_dir = Path(out_dir)
  parts = [
    f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>",
    f"<style>{CSS}</style></head><body><h1>{html.escape(title)}</h1>",
  ]
  if note:
    parts.append(f'<p class="note">{html.escape(note)}</p>')
  parts.append("<h2>Table 1 layout</h2>")
  parts.append(table_html(summary))
  note_text = spread_note(summary)
  if note_text:
    parts.append(f"<p>{html.escape(note_text)}.</p>")
  if ordering:
    parts.append('<h2 id="ordering">The paper\'s ordering of the methods</h2>')
    parts.append(f"<p>{html.escape(ordering)}</p>")
  parts.append("<h2>Every scenario of this run</h2>")
  parts.append(scenarios_html(summary))
  parts.append('<h2 id="why">Why the episodes ended</h2>')
  parts.append(outcomes_html(summary))
  captions = {
    "fig11": "Fig. 11 in simulation: success without fall or collision per scene",
    "fig6a": "Fig. 6a: predicted traversability beside the ground truth, cloud overlaid",
    "fig6b": "Fig. 6b: waypoints for goals in four directions",
    "fig7": "Fig. 7: WGSCA attention of the proximal and of the distal waypoint",
    "fig8": "Fig. 8: the gate and S_m along an episode",
    "fig9a": "Fig. 9a: gate truncation rate over the tile",
    "fig9b": "Fig. 9b: stability improvement over WGSCA-only against truncation",
    "tracks": "Top-down tracks of recorded episodes",
  }
  for kind, caption in captions.items():
    files = figures.get(kind, [])
    if not files:
      continue
    parts.append(f'<h2 id="{kind}">{html.escape(caption)}</h2>')
    for f in files:
      parts.append(
        f"<figure>{_img(f)}<figcaption>{html.escape(Path(f).name)}</figcaption></figure>"
      )
  parts.append("<h2>What produced it</h2><pre>")
  parts.append(html.escape(json.dumps(config, indent=2, default=str)))
  parts.append("</pre></body></html>")
  path = out_dir / "report.html"
  tmp = path.with_suffix(".html.tmp")
  tmp.write_text("".join(parts), encoding="utf-8")
  tmp.replace(path)
  return path
