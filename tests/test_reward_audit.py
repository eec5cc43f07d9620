"""The reward audit: the ledger's per-term returns by hand, and ``focusnav
reward-audit`` on a scripted fall whose returns are known."""

from __future__ import annotations

import pytest
import torch

from focusnav.learning.reward_audit import TOTAL, RewardLedger, audit_table


def test_the_ledger_sums_each_terms_rate_times_dt_over_first_episodes_only():
  ledger = RewardLedger(("alive", "task"), num_envs=2)
  rates = torch.tensor([[5.0, 1.0], [5.0, -2.0]])
  for t in range(6):
    dones = torch.tensor([t == 2 or t == 4, t == 4])  # env 0 ends twice
    ledger.add(rates, 0.02, dones, time_outs=torch.tensor([False, True]))
  assert ledger.done and len(ledger.rows) == 2
  first, second = ledger.rows
  # env 0: 3 steps; env 1: 5 steps (env 0's second episode is not scored)
  assert (first["env"], first["steps"]) == (0, 3)
  assert first["alive"] == pytest.approx(3 * 5.0 * 0.02)
  assert first["task"] == pytest.approx(3 * 1.0 * 0.02)
  assert first[TOTAL] == pytest.approx(0.36) and not first["time_out"]
  assert (second["env"], second["steps"]) == (1, 5) and second["time_out"]
  assert second["task"] == pytest.approx(5 * -2.0 * 0.02)
  summary = ledger.summary()
  assert summary["alive"] == pytest.approx((0.3 + 0.5) / 2)
  assert summary["time_outs"] == 0.5 and summary["mean_steps"] == 4
  table = audit_table({"x": summary}, ledger.terms)
  assert "| **total** | 0.33 |" in table  # (0.36 + 0.5 - 0.2) / 2
  with pytest.raises(ValueError, match="total"):
    RewardLedger(("total",), 1)


def test_an_unfinished_episode_is_not_scored():
  ledger = RewardLedger(("alive",), num_envs=1)
  ledger.add(torch.ones(1, 1), 0.02, torch.tensor([False]))
  assert not ledger.done and ledger.summary()["alive"] is None


def test_an_unknown_behaviour_is_refused_before_any_env():
  from focusnav.workflows.reward_audit import RewardAuditConfig, run_reward_audit

  with pytest.raises(ValueError, match="unknown behaviour"):
    run_reward_audit(RewardAuditConfig(behaviours=("pilot", "dance")))


@pytest.mark.slow
def test_reward_audit_scores_a_scripted_fall_by_hand(tmp_path):
  """fall@5 on 2 envs: 6 steps, held still then on its side. The fall penalty
  pays dt x its weight once; standing still far from the goal stalls on the 5
  steps before; the prior standing does not finish in 30 steps and is not scored."""
  import json

  from focusnav.tasks.nav.env_cfgs import FALL_WEIGHT, GALLANT_WEIGHTS
  from focusnav.workflows.reward_audit import RewardAuditConfig, run_reward_audit

  data = run_reward_audit(
    RewardAuditConfig(
      behaviours=("fall@5", "stand"),
      num_envs=2,
      max_steps=30,
      backend="mujoco-c",
      num_rows=1,
      out=str(tmp_path),
      device="cpu",
    )
  )
  fall = data["behaviours"]["fall@5"]
  dt = 0.02
  assert fall["episodes"] == 2 and fall["mean_steps"] == 6
  assert fall["fall"] == pytest.approx(dt * FALL_WEIGHT)
  stall = dt * GALLANT_WEIGHTS["stall"]
  assert 5 * stall - 1e-6 >= fall["stall"] >= 6 * stall - 1e-6
  assert fall["total"] == pytest.approx(sum(fall[t] for t in data["terms"]))
  assert data["behaviours"]["stand"]["episodes"] == 0
  assert json.loads((tmp_path / "audit.json").read_text())["terms"] == data["terms"]
  assert "fall@5" in (tmp_path / "audit.md").read_text()


ORDER_MARGIN = 2.0
"""The least gap between two behaviours' mean totals the ordering test accepts; the
24-episode audit in docs/reward.md has gaps of 5.7 and more."""


@pytest.mark.slow
def test_the_reward_ranks_arriving_over_arriving_late_standing_walking_away_falling(
  tmp_path,
):
  """The audit's order on 3 short episodes (goals 1.5-2.0 m away): pilot > late
  pilot > stand still > walk away > fall, each by ORDER_MARGIN or more."""
  from focusnav.workflows.reward_audit import (
    BEHAVIOURS,
    RewardAuditConfig,
    run_reward_audit,
  )

  data = run_reward_audit(
    RewardAuditConfig(
      num_envs=3,
      num_rows=1,
      goal_distance=(1.5, 2.0),  # gaps 3.3, 2.4, 7.0, 9.9 when last measured
      backend="mujoco-c",
      out=str(tmp_path),
      device="cpu",
    )
  )
  totals = [data["behaviours"][b]["total"] for b in BEHAVIOURS]
  assert all(data["behaviours"][b]["episodes"] == 3 for b in BEHAVIOURS)
  gaps = [a - b for a, b in zip(totals, totals[1:], strict=False)]
  assert min(gaps) >= ORDER_MARGIN, dict(zip(BEHAVIOURS, totals, strict=True))
