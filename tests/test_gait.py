"""The gait warm start: its input, the hand-over to a student, the DAgger learner
(mixing, a loss that falls, beta's schedule, resume) and ``focusnav gait`` on a
smoke-sized student task."""

from __future__ import annotations

import json

import pytest
import torch

from focusnav.learning.gait import (
  GaitCfg,
  GaitLearner,
  gait_input,
  gait_policy,
  hand_over,
)
from focusnav.models.config import StudentModelCfg
from focusnav.models.policy import StudentPolicy


def test_gait_input_is_zero_map_then_proprio_then_command():
  p, c = torch.randn(3, 5), torch.randn(3, 2)
  x = gait_input(p, c, map_dim=4)
  assert x.shape == (3, 11)
  assert torch.equal(x[:, :4], torch.zeros(3, 4))
  assert torch.equal(x[:, 4:9], p) and torch.equal(x[:, 9:], c)


@pytest.mark.parametrize("method", ["focusnav", "gallant"])
def test_hand_over_makes_the_student_the_blind_walker_for_any_map(method):
  torch.manual_seed(0)
  cfg = StudentModelCfg(method=method)
  student = StudentPolicy(cfg)
  gait = gait_policy(cfg)
  d = cfg.d_model
  m_h = torch.randn(6, d) * 3.0
  proprio, command = torch.randn(6, cfg.proprio_dim), torch.randn(6, cfg.command_dim)
  h = torch.randn(6, cfg.gru_hidden)
  blind, h_blind = gait(gait_input(proprio, command, d), h)
  full = torch.cat([m_h, proprio, command], dim=-1)
  before, _ = student.policy(full, h)
  assert not torch.allclose(before, blind, atol=1e-3)
  hand_over(student, gait, d)
  after, h_after = student.policy(full, h)
  torch.testing.assert_close(after, blind, rtol=0, atol=1e-6)
  torch.testing.assert_close(h_after, h_blind, rtol=0, atol=1e-6)
  # the m_h columns learn from there: they get a gradient
  after.square().sum().backward()
  assert student.policy.cell.weight_ih.grad[:, :d].abs().sum() > 0


def _learner(beta=1.0, decay=0.9, **kw):
  torch.manual_seed(0)
  cfg = StudentModelCfg()
  cfg_g = GaitCfg(beta_start=beta, beta_decay=decay, replay_rollouts=8, **kw)
  return GaitLearner(gait_policy(cfg), cfg_g, num_envs=4), cfg


def test_mixing_executes_the_teacher_with_beta_one_and_the_gru_with_beta_zero():
  for beta in (1.0, 0.0):
    learner, cfg = _learner(beta=beta)
    x = torch.randn(4, cfg.d_model + cfg.proprio_dim + cfg.command_dim)
    teacher = torch.full((4, cfg.num_actions), 7.0)
    h = learner.hidden.clone()
    with torch.no_grad():
      student, _ = learner.policy(x, h)
    executed = learner.act(x, teacher)
    assert torch.equal(executed, teacher if beta == 1.0 else student)


def test_the_loss_falls_and_beta_decays_on_a_fixed_teacher():
  """A teacher that is a fixed function of the input: DAgger's loss must fall to a
  small fraction of the first update's, and beta follow beta_start x decay^k."""
  learner, cfg = _learner(beta=0.8, decay=0.9, epochs=8, rollouts_per_batch=2)
  i = cfg.d_model + cfg.proprio_dim + cfg.command_dim
  g = torch.Generator().manual_seed(1)
  w = torch.randn(i, cfg.num_actions, generator=g) / i**0.5
  losses = []
  for k in range(30):
    assert learner.beta == pytest.approx(0.8 * 0.9**k)
    for _ in range(6):
      x = torch.randn(4, i, generator=g)
      learner.act(x, torch.tanh(x @ w))
      learner.step_done(torch.zeros(4, dtype=torch.bool))
    losses.append(learner.update()["loss"])
  assert learner.iteration == 30
  assert losses[-1] < 0.3 * losses[0]


def test_dones_zero_the_gru_state_of_those_envs_only():
  learner, cfg = _learner()
  x = torch.randn(4, cfg.d_model + cfg.proprio_dim + cfg.command_dim)
  learner.act(x, torch.zeros(4, cfg.num_actions))
  learner.step_done(torch.tensor([True, False, False, True]))
  assert torch.equal(learner.hidden[[0, 3]], torch.zeros(2, cfg.gru_hidden))
  assert learner.hidden[[1, 2]].abs().sum() > 0


def test_a_resumed_learner_continues_beta_iteration_and_draws():
  learner, cfg = _learner(beta=0.9, decay=0.8)
  i = cfg.d_model + cfg.proprio_dim + cfg.command_dim
  for _ in range(3):
    for _ in range(4):
      learner.act(torch.randn(4, i), torch.randn(4, cfg.num_actions))
      learner.step_done(torch.zeros(4, dtype=torch.bool))
    learner.update()
  state = learner.state_dict()
  resumed, _ = _learner(beta=0.9, decay=0.8)
  resumed.load_state_dict(state)
  assert resumed.iteration == 3 and resumed.beta == pytest.approx(0.9 * 0.8**3)
  assert torch.equal(
    torch.rand(5, generator=resumed._gen), torch.rand(5, generator=learner._gen)
  )
  for a, b in zip(
    resumed.policy.parameters(), learner.policy.parameters(), strict=True
  ):
    assert torch.equal(a, b)


def test_update_before_a_rollout_is_refused():
  learner, _ = _learner()
  with pytest.raises(RuntimeError, match="no roll-out"):
    learner.update()


@pytest.mark.parametrize(
  "kw", [dict(beta_start=1.5), dict(beta_decay=0.0), dict(rollouts_per_batch=200)]
)
def test_bad_schedules_are_refused(kw):
  with pytest.raises(ValueError):
    GaitCfg(**kw)


def test_sensorless_config_drops_only_what_perception_reads():
  from focusnav.tasks.nav.env_cfgs import (
    DEPTH_SENSOR,
    LIDAR_SENSOR,
    PROPRIO_TERMS,
    oracle_env_cfg,
    sensorless_student_env_cfg,
    student_env_cfg,
  )

  cfg = student_env_cfg("flat", num_rows=1)
  out = sensorless_student_env_cfg(cfg)
  names = {s.name for s in out.scene.sensors}
  assert LIDAR_SENSOR not in names and DEPTH_SENSOR not in names
  assert set(out.observations["student"].terms) == {*PROPRIO_TERMS, "command"}
  assert "ground_truth" not in out.observations and "teacher" in out.observations
  assert {s.name for s in cfg.scene.sensors} >= {LIDAR_SENSOR, DEPTH_SENSOR}
  assert "cloud" in cfg.observations["student"].terms  # the input is untouched
  lean = sensorless_student_env_cfg(cfg, keep_teacher=False)
  assert list(lean.observations) == ["student"]
  with pytest.raises(ValueError, match="not a student task"):
    sensorless_student_env_cfg(oracle_env_cfg("flat", num_rows=1))


def test_focusnav_gait_runs_resumes_and_hands_over(tmp_path):
  """Two envs of the student task: one iteration, then a rerun on the same folder
  continues to the second; the checkpoint starts a student."""
  from focusnav.io import CheckpointMismatchError
  from focusnav.workflows.common import student_task_cfg
  from focusnav.workflows.gait import GaitConfig, checkpoints, load_gait, run_gait

  def config(iterations):
    g = GaitCfg(
      iterations=iterations,
      num_steps_per_env=4,
      epochs=1,
      replay_rollouts=2,
      rollouts_per_batch=2,
    )
    return GaitConfig(
      env=student_task_cfg(2, "mujoco-c", 1),
      out=str(tmp_path / "gait"),
      gait=g,
      save_interval=1,
      device="cpu",
    )

  first = run_gait(config(1))
  assert first.name == "gait_1.pt"
  last = run_gait(config(2))
  assert [p.name for p in checkpoints(tmp_path / "gait")] == ["gait_1.pt", "gait_2.pt"]
  text = (tmp_path / "gait" / "metrics.jsonl").read_text()
  records = [json.loads(line) for line in text.splitlines()]
  assert [r["iteration"] for r in records] == [1, 2]
  assert records[1]["beta"] == pytest.approx(0.99)
  assert (tmp_path / "gait" / "curves.png").stat().st_size > 0
  policy, data = load_gait(last)
  assert data["learner"]["iteration"] == 2 and data["teacher"] == "pilot"
  student = StudentPolicy(StudentModelCfg())
  hand_over(student, policy, 64)
  assert torch.equal(student.policy.head[0].weight, policy.head[0].weight)
  with pytest.raises(ValueError, match="envs"):
    bad = config(3)
    bad.env.scene.num_envs = 3
    run_gait(bad)
  torch.save({"kind": "other"}, tmp_path / "x.pt")
  with pytest.raises(CheckpointMismatchError, match="not a gait checkpoint"):
    load_gait(tmp_path / "x.pt")
  with pytest.raises(ValueError, match="pilot only"):
    run_gait(GaitConfig(env=config(1).env, teacher="oracle.pt"))
