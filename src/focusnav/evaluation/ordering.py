"""Whether an evaluation reproduces the paper's ordering of the four methods.

The paper ranks the methods on unstructured terrain with moving obstacles
(Table 1): FocusNav > WGSCA-only > PGCA > Gallant. ``method_ordering`` reads an
evaluation's summary (``focusnav.evaluation.table.summarize``: a mean and a spread
per method over its training seeds) and says, pair by pair down the expected order,
how far apart the methods came out and by how many standard errors.
"""

from __future__ import annotations

import math

PAPER_ORDER = ("focusnav", "wgsca_only", "pgca", "gallant")
"""The paper's ranking on unstructured-dynamic, best first."""

ORDER_SCENARIO = "unstructured-dynamic"

ORDER_METRICS = ("success", "traverse_rate")
"""What an evaluation folder ranks (``ordering.json``): the paper's claim is on
success; the traverse rate still ranks methods where few episodes succeed."""


def method_ordering(
  summary: dict,
  scenario: str = ORDER_SCENARIO,
  metric: str = "success",
  expected: tuple[str, ...] = PAPER_ORDER,
) -> dict | None:
  """The expected order of ``expected`` on ``scenario`` against the measured one.

  Args:
    summary: ``{method: {scenario: {metric: {mean, std, n}, ...}}}``, metrics in
      the table's units (success in %).
    scenario, metric: What is ranked (higher is better).
    expected: Methods, best first.

  Returns:
    None if a method lacks the scenario; else ``{scenario, metric, spread_over,
    expected, observed (best first by mean), holds (every pair in the expected
    order, strictly), methods: {m: {mean, std, n}}, pairs: [{better, worse, gap
    (mean of better minus worse), se (standard error of the gap,
    sqrt(std_a^2 / n_a + std_b^2 / n_b)), z (gap / se; None if se is 0), holds}]}``.
  """
  rows = {}
  for m in expected:
    entry = summary.get(m, {}).get(scenario)
    if entry is None or metric not in entry:
      return None
    rows[m] = entry
  methods = {m: {k: rows[m][metric][k] for k in ("mean", "std", "n")} for m in expected}
  pairs = []
  for a, b in zip(expected, expected[1:], strict=False):
    gap = methods[a]["mean"] - methods[b]["mean"]
    se = math.sqrt(
      methods[a]["std"] ** 2 / methods[a]["n"]
      + methods[b]["std"] ** 2 / methods[b]["n"]
    )
    pairs.append(
      {
        "better": a,
        "worse": b,
        "gap": gap,
        "se": se,
        "z": gap / se if se > 0 else None,
        "holds": gap > 0,
      }
    )
  observed = sorted(expected, key=lambda m: -methods[m]["mean"])
  return {
    "scenario": scenario,
    "metric": metric,
    "spread_over": rows[expected[0]].get("spread_over"),
    "expected": list(expected),
    "observed": observed,
    "holds": all(p["holds"] for p in pairs),
    "methods": methods,
    "pairs": pairs,
  }


def ordering_text(result: dict, names: dict[str, str] | None = None) -> str:
  """One paragraph saying whether the order held and by how much, pair by pair."""
  names = names or {}

  def name(m: str) -> str:
    return names.get(m, m)

  def fmt(v: float) -> str:
    return f"{v:.1f}"

  head = (
    f"The paper's ordering on {result['scenario']} "
    f"({' > '.join(name(m) for m in result['expected'])}, {result['metric']}) "
    + ("holds" if result["holds"] else "does not hold")
    + f": measured {' > '.join(name(m) for m in result['observed'])}"
  )
  parts = []
  for p in result["pairs"]:
    z = "" if p["z"] is None else f", {p['z']:.1f} standard errors"
    parts.append(
      f"{name(p['better'])} minus {name(p['worse'])}: {fmt(p['gap'])} points{z}"
    )
  spread = result.get("spread_over") or "seeds"
  return f"{head} ({'; '.join(parts)}; spread over {spread})."
