"""Which behaviours a reward pays for: each reward term's return per episode.

A reward ranks behaviours right when a policy that reaches its goal earns more than
one that arrives late, which earns more than one that stands still, walks away or
falls. ``RewardLedger`` adds up, per env, each term's rate x dt over the env's first
episode (so that every behaviour is scored on the same episodes: same seed, same
first resets), and keeps one row per finished episode. Pure torch: the workflow
(``focusnav.workflows.reward_audit``) steps the env and feeds it.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

TOTAL = "total"
"""The row key of the terms' sum."""


class RewardLedger:
  """Per-term returns of the first episode of each of B envs.

  Args:
    terms: The reward terms' names, in the order of the rates given to ``add``.
    num_envs: B.
  """

  def __init__(self, terms: Sequence[str], num_envs: int) -> None:
    self.terms = tuple(terms)
    if TOTAL in self.terms:
      raise ValueError(f"a reward term may not be called {TOTAL!r}")
    self.sums = torch.zeros(num_envs, len(self.terms), dtype=torch.float64)
    """[B, K] the running returns of the current episode."""
    self.steps = torch.zeros(num_envs, dtype=torch.long)
    self.open = torch.ones(num_envs, dtype=torch.bool)
    """[B] envs still in their first episode."""
    self.rows: list[dict] = []
    """One per finished first episode: each term's return, ``total``, ``steps``,
    ``env`` and ``time_out``."""

  def add(
    self,
    rates: torch.Tensor,
    dt: float,
    dones: torch.Tensor,
    time_outs: torch.Tensor | None = None,
  ) -> None:
    """One env step: ``rates`` [B, K] each term's reward rate (weight x value, per
    second, as mjlab's reward manager keeps it), ``dt`` the step [s], ``dones`` [B]
    the envs whose episode ended with this step (``time_outs`` [B]: by the time
    limit)."""
    rates = rates.detach().to("cpu", torch.float64)
    dones = dones.detach().to("cpu").bool().reshape(-1)
    counted = self.open.clone()
    self.sums[counted] += rates[counted] * dt
    self.steps[counted] += 1
    ended = counted & dones
    outs = (
      torch.zeros_like(dones)
      if time_outs is None
      else time_outs.detach().to("cpu").bool().reshape(-1)
    )
    for i in ended.nonzero().flatten().tolist():
      row = {t: float(self.sums[i, k]) for k, t in enumerate(self.terms)}
      row[TOTAL] = float(self.sums[i].sum())
      row.update(steps=int(self.steps[i]), env=i, time_out=bool(outs[i]))
      self.rows.append(row)
    self.open &= ~ended

  @property
  def done(self) -> bool:
    """Every env has finished its first episode."""
    return not bool(self.open.any())

  def summary(self) -> dict:
    """Mean over the finished episodes of each term's return and of ``total``, with
    ``episodes``, ``time_outs`` (share) and ``mean_steps``; the means are None
    without a finished episode."""
    n = len(self.rows)
    out: dict = {"episodes": n}
    for key in (*self.terms, TOTAL):
      out[key] = sum(r[key] for r in self.rows) / n if n else None
    out["time_outs"] = sum(r["time_out"] for r in self.rows) / n if n else None
    out["mean_steps"] = sum(r["steps"] for r in self.rows) / n if n else None
    return out


def audit_table(results: dict[str, dict], terms: Sequence[str]) -> str:
  """Markdown: one row per reward term (and ``total``), one column per behaviour
  (``results``: behaviour -> ``RewardLedger.summary``)."""
  names = list(results)
  lines = [
    "| term | " + " | ".join(names) + " |",
    "|---" * (len(names) + 1) + "|",
  ]

  def cell(v) -> str:
    return "" if v is None else f"{v:.2f}"

  for key in (*terms, TOTAL):
    label = f"**{key}**" if key == TOTAL else key
    lines.append(
      f"| {label} | " + " | ".join(cell(results[b][key]) for b in names) + " |"
    )
  lines.append(
    "| episodes (time-outs %) | "
    + " | ".join(
      f"{results[b]['episodes']} ({cell(100 * (results[b]['time_outs'] or 0.0))})"
      for b in names
    )
    + " |"
  )
  return "\n".join(lines)
