"""The prior head: a student whose action head is the locomotion prior. Its clock
against LocoPrior's by hand, the reset, the latent command's bound, L_cmd by hand,
frozen and fine-tuned parameter groups, checkpoints of both head kinds, the hand-over
of a gait, and parity with LocoPrior over a walking roll-out in the student task."""

from __future__ import annotations

import math

import pytest
import torch

from focusnav.learning.gait import GaitCfg, GaitLearner, gait_input, hand_over
from focusnav.learning.optim import param_groups, prior_parameters
from focusnav.locomotion.prior import ACTION_SCALE, LocoPrior, advance_phase
from focusnav.models.checkpoint import load_student, save_student
from focusnav.models.config import StudentModelCfg
from focusnav.models.policy import StudentInput, StudentPolicy, action_policy
from focusnav.models.prior_head import (
  CLOCK_DIM,
  PROPRIO_DIM,
  PriorHeadPolicy,
  command_loss,
)

SCALE = tuple(0.25 + 0.01 * i for i in range(29))
"""A per-joint action scale (any: the head divides by it)."""


def _cfg(**kw) -> StudentModelCfg:
  return StudentModelCfg(head="prior", action_scale=SCALE, **kw)


@pytest.fixture(scope="module")
def head() -> PriorHeadPolicy:
  torch.manual_seed(0)
  return action_policy(_cfg())


def _x(cfg: StudentModelCfg, b: int, gen: torch.Generator) -> torch.Tensor:
  width = cfg.d_model + cfg.proprio_dim + cfg.command_dim
  return torch.randn(b, width, generator=gen) * 0.3


def test_the_head_is_the_prior_network_on_the_observation_built_from_s_p(head):
  """One step by hand from zeros (the prior's reset): the phase after one advance,
  the previous raw output = action x s / 0.25, the prior's output mapped back."""
  from focusnav.locomotion.prior import build_observation

  cfg = _cfg()
  g = torch.Generator().manual_seed(1)
  x = _x(cfg, 4, g)
  cmd = torch.tensor([[0.5, 0.0, 0.2]] * 3 + [[0.0, 0.0, 0.0]])
  with torch.no_grad():
    a, state = head(x, None, command=cmd)
  d = cfg.d_model
  sp = x[:, d : d + PROPRIO_DIM]
  scale = torch.tensor(SCALE)
  phase, standing = advance_phase(
    torch.tensor([[0.0, math.pi]] * 4), torch.zeros(4, dtype=torch.bool), cmd
  )
  obs = build_observation(
    sp[:, 64:93] * scale / ACTION_SCALE, sp[:, 0:3], cmd, phase, sp[:, 6:35],
    sp[:, 35:64], sp[:, 3:6],
  )  # fmt: skip
  with torch.no_grad():
    want = head.prior(obs).clamp(-100, 100) * ACTION_SCALE / scale
  torch.testing.assert_close(a, want, rtol=0, atol=1e-6)
  assert state.shape == (4, cfg.gru_hidden + CLOCK_DIM)
  torch.testing.assert_close(state[:, -3:-1], phase - torch.tensor([0.0, math.pi]))
  assert state[:, -1].tolist() == [0.0, 0.0, 0.0, 1.0]  # the zero command stands


def test_the_clock_follows_the_priors_rule_and_resets_with_the_episode(head):
  """50 steps of walk, stop, walk: the head's phase in its state equals the prior's
  rule stepped by hand; a done zeroes it, which is the prior's reset (0, pi)."""
  cfg = _cfg()
  g = torch.Generator().manual_seed(2)
  walk, stop = torch.tensor([[0.4, 0.0, 0.0]]), torch.zeros(1, 3)
  phase, standing = torch.tensor([[0.0, math.pi]]), torch.zeros(1, dtype=torch.bool)
  state = None
  for t in range(50):
    cmd = stop if 20 <= t < 25 else walk
    with torch.no_grad():
      _, state = head(_x(cfg, 1, g), state, command=cmd)
    phase, standing = advance_phase(phase, standing, cmd)
    got = state[:, -3:-1] + torch.tensor([0.0, math.pi])
    assert torch.allclose(torch.cos(got), torch.cos(phase), atol=1e-5)
    assert torch.allclose(torch.sin(got), torch.sin(phase), atol=1e-5)
    assert bool(state[0, -1] > 0.5) == bool(standing[0])
  head.state = state.repeat(2, 1)
  head.reset(torch.tensor([True, False]))
  assert torch.equal(head.state[0], torch.zeros_like(head.state[0]))
  assert torch.equal(head.state[1], state[0])
  head.state = None


def test_the_latent_command_stays_in_the_priors_ranges_and_starts_near_zero(head):
  h = torch.randn(64, head.gru_hidden) * 100.0
  u = head.latent_command(h)
  assert bool((u >= -1.0).all() and (u <= 1.0).all())
  small = head.latent_command(torch.randn(64, head.gru_hidden) * 0.5)
  assert float(small.detach().abs().max()) < 0.5


def test_command_loss_by_hand():
  u = torch.tensor([[0.5, 0.0, 0.2], [0.0, 0.1, -0.3]])
  c = torch.tensor([[0.3, 0.0, 0.0], [0.0, 0.0, 0.0]])
  # (0.04 + 0 + 0.04) and (0 + 0.01 + 0.09): mean 0.09
  assert command_loss(u, c).item() == pytest.approx(0.09)


def test_frozen_head_gets_no_gradient_and_a_fine_tuned_one_its_own_rate():
  torch.manual_seed(0)
  frozen = action_policy(_cfg())
  groups = param_groups(frozen, 1e-3, 0.0)
  assert len(groups) == 1
  head_ids = {id(p) for p in prior_parameters(frozen)}
  assert head_ids and not head_ids & {id(p) for p in groups[0]["params"]}
  a, _ = frozen(_x(_cfg(), 3, torch.Generator().manual_seed(3)), None)
  a.square().sum().backward()
  assert all(p.grad is None for p in prior_parameters(frozen))
  assert frozen.command.weight.grad.abs().sum() > 0  # the command learns
  assert frozen.cell.weight_ih.grad.abs().sum() > 0
  tuned = action_policy(_cfg())
  groups = param_groups(tuned, 1e-3, 1e-5)
  assert [g["lr"] for g in groups] == [1e-3, 1e-5]
  assert {id(p) for p in groups[1]["params"]} == {
    id(p) for p in prior_parameters(tuned)
  }
  with pytest.raises(ValueError, match="head_lr"):
    param_groups(tuned, 1e-3, -1.0)


def test_the_student_reads_only_its_observation_and_drives_the_head():
  """A prior-head student: its actions come from StudentInput alone (a second call
  on the same input gives the same), and they are the head's on the GRU input."""
  torch.manual_seed(0)
  cfg = _cfg(method="gallant")
  student = StudentPolicy(cfg).eval()
  assert isinstance(student.policy, PriorHeadPolicy)
  g = torch.Generator().manual_seed(4)
  b, p = 2, 300
  inp = StudentInput(
    torch.rand(b, p, 3, generator=g) * 2.0,
    torch.ones(b, p, dtype=torch.bool),
    torch.zeros(b, p, dtype=torch.long),
    torch.randn(b, cfg.proprio_dim, generator=g) * 0.3,
    torch.randn(b, cfg.command_dim, generator=g),
  )
  with torch.no_grad():
    out = student(inp)
    again = student(inp)
    x, _ = student.encode(inp)
    a, h = student.policy(x, None)
  torch.testing.assert_close(out.actions, again.actions, rtol=0, atol=0)
  torch.testing.assert_close(out.actions, a, rtol=0, atol=0)
  assert out.hidden.shape == (b, cfg.gru_hidden + CLOCK_DIM)


@pytest.mark.parametrize("head_kind", ["mlp", "prior"])
def test_a_checkpoint_of_each_head_saves_loads_and_resumes(tmp_path, head_kind):
  torch.manual_seed(0)
  cfg = _cfg() if head_kind == "prior" else StudentModelCfg()
  student = StudentPolicy(cfg)
  with torch.no_grad():
    for p in student.policy.parameters():
      p.add_(0.01)
  save_student(student, tmp_path / "s.pt")
  data = torch.load(tmp_path / "s.pt", weights_only=False)
  assert ("notice" in data) == (head_kind == "prior")  # holosoma's attribution
  loaded = load_student(tmp_path / "s.pt")
  assert loaded.cfg.head == head_kind and type(loaded.policy) is type(student.policy)
  for (n, a), (_, b) in zip(
    student.state_dict().items(), loaded.state_dict().items(), strict=True
  ):
    assert torch.equal(a, b), n
  # asked without the env's scale: the checkpoint's is taken
  again = load_student(tmp_path / "s.pt", StudentModelCfg(head=head_kind))
  assert again.cfg.action_scale == cfg.action_scale
  # a gait learner of this head resumes its state
  gcfg = GaitCfg(replay_rollouts=2, rollouts_per_batch=1, epochs=1)
  learner = GaitLearner(action_policy(cfg), gcfg, num_envs=2)
  width = cfg.d_model + cfg.proprio_dim + cfg.command_dim
  for _ in range(3):
    learner.act(torch.randn(2, width) * 0.3, torch.randn(2, 29) * 0.1)
    learner.step_done(torch.zeros(2, dtype=torch.bool))
  learner.update()
  resumed = GaitLearner(action_policy(cfg), gcfg, num_envs=2)
  resumed.load_state_dict(learner.state_dict())
  assert resumed.iteration == 1
  for a, b in zip(
    resumed.policy.parameters(), learner.policy.parameters(), strict=True
  ):
    assert torch.equal(a, b)


def test_an_old_checkpoint_loads_as_mlp(tmp_path):
  from focusnav.models.checkpoint import cfg_from_dict, cfg_to_dict

  data = cfg_to_dict(StudentModelCfg())
  for key in ("head", "prior", "action_scale"):
    data.pop(key)
  assert cfg_from_dict(data).head == "mlp"


def test_a_prior_head_needs_the_scale_and_the_priors_sizes():
  with pytest.raises(ValueError, match="action scale"):
    action_policy(StudentModelCfg(head="prior"))
  with pytest.raises(ValueError, match="S_p"):
    action_policy(_cfg(proprio_dim=90))
  with pytest.raises(ValueError, match="unknown head"):
    StudentModelCfg(head="lstm")


def test_the_command_loss_falls_when_the_gait_learns_the_pilots_commands():
  """DAgger with L_cmd only (a frozen head, the teacher's action = the prior's on its
  own command): the latent command learns a command that is a function of c_t."""
  torch.manual_seed(0)
  cfg = _cfg()
  gcfg = GaitCfg(
    replay_rollouts=4, rollouts_per_batch=2, epochs=8, lambda_cmd=1.0,
    learning_rate=3e-3,
  )  # fmt: skip
  learner = GaitLearner(action_policy(cfg), gcfg, num_envs=8)
  g = torch.Generator().manual_seed(5)
  losses = []
  for _ in range(25):
    for _ in range(6):
      c = torch.randn(8, cfg.command_dim, generator=g)
      x = gait_input(torch.randn(8, cfg.proprio_dim, generator=g) * 0.1, c, 64)
      target_cmd = torch.tanh(c[:, :3]) * 0.5
      learner.act(x, torch.zeros(8, 29), target_cmd)
      learner.step_done(torch.zeros(8, dtype=torch.bool))
    losses.append(learner.update()["command_loss"])
  assert losses[-1] < 0.3 * losses[0]


def test_hand_over_of_a_prior_gait_and_refusal_of_another_kind():
  torch.manual_seed(0)
  cfg = _cfg()
  gait = action_policy(cfg)
  student = StudentPolicy(cfg)
  hand_over(student, gait, cfg.d_model)
  assert torch.equal(student.policy.command.weight, gait.command.weight)
  assert torch.equal(student.policy.cell.weight_ih[:, : cfg.d_model], torch.zeros(
    student.policy.cell.weight_ih.shape[0], cfg.d_model))  # fmt: skip
  with pytest.raises(ValueError, match="same --head"):
    hand_over(StudentPolicy(StudentModelCfg()), gait, cfg.d_model)


@pytest.mark.slow
def test_the_head_equals_locoprior_over_a_walking_rollout():
  """The student task without sensors or noise, 2 envs: LocoPrior (through the
  pilot's driver) walks them on a command; the head, fed the student group's S_p
  and forced to the same command, gives the same actions within 1e-5 at every step
  of 100 (2 s: a walk, then a stop)."""
  from focusnav.locomotion.env_pilot import PriorDriver, prior_action_scale
  from focusnav.tasks.nav.env_cfgs import (
    PROPRIO_TERMS,
    sensorless_student_env_cfg,
    student_env_cfg,
  )
  from focusnav.workflows.common import build_env

  cfg = sensorless_student_env_cfg(
    student_env_cfg("flat", num_obstacles=0, play=True, num_rows=1),
    keep_teacher=False,
  )
  cfg.scene.num_envs, cfg.sim.backend = 2, "mujoco-c"
  env = build_env(cfg, "cpu")
  try:
    base = env.unwrapped
    driver = PriorDriver(base)
    assert isinstance(driver.prior, LocoPrior)
    mcfg = StudentModelCfg(head="prior", action_scale=prior_action_scale(base))
    head = action_policy(mcfg)
    obs = env.get_observations()
    walk = torch.tensor([[0.5, 0.0, 0.3], [0.3, 0.1, -0.5]])
    state, worst, start = None, 0.0, base.scene["robot"].data.root_link_pos_w.clone()
    for t in range(100):
      cmd = walk if t < 80 else torch.zeros(2, 3)
      st = obs["student"]
      proprio = torch.cat([st[k] for k in PROPRIO_TERMS], dim=-1)
      x = gait_input(proprio, st["command"], mcfg.d_model)
      want = driver.actions(cmd)
      with torch.no_grad():
        got, state = head(x, state, command=cmd)
      worst = max(worst, float((got - want).abs().max()))
      obs, _, dones, _ = env.step(want)
      assert not bool(dones.any())
    moved = (base.scene["robot"].data.root_link_pos_w - start)[:, :2].norm(dim=-1)
  finally:
    env.close()
  assert worst < 1e-5
  assert bool((moved > 0.3).all())  # it walked


def test_the_export_holds_the_head_its_clock_and_the_notice(tmp_path):
  """The ONNX student of a prior head: hidden [B, 131] in and out, onnxruntime equal
  to torch, and holosoma's attribution in the file's metadata; a second step from
  the first's hidden state keeps the clock going as torch does."""
  import onnx
  import onnxruntime as ort

  from focusnav.deploy.onnx_export import check_onnx, example_inputs, export_onnx
  from focusnav.models.prior_head import NOTICE

  torch.manual_seed(0)
  student = StudentPolicy(_cfg(method="pgca")).eval()
  path = export_onnx(student, tmp_path / "s.onnx", num_points=256)
  assert check_onnx(student, path, num_points=256) < 1e-4
  props = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
  assert props["notice"] == NOTICE
  sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
  args = list(example_inputs(student, 2, 256))
  assert args[-1].shape == (2, student.cfg.gru_hidden + CLOCK_DIM)
  names = [i.name for i in sess.get_inputs()]
  h = args[-1]
  for _ in range(2):
    args[-1] = h
    feeds = {n: a.numpy() for n, a in zip(names, args, strict=True)}
    actions, hidden = sess.run(None, feeds)[:2]
    with torch.no_grad():
      want = student(StudentInput(*args[:5]), h)
    assert abs(actions - want.actions.numpy()).max() < 1e-4
    assert abs(hidden - want.hidden.numpy()).max() < 1e-5
    h = want.hidden
  assert float(h[0, -3]) != 0.0  # the clock moved


@pytest.mark.slow
def test_focusnav_gait_with_the_prior_head_runs_and_keeps_its_head(tmp_path):
  """One iteration of 2 envs with L_cmd: the checkpoint holds a prior head (its
  config with the env's action scale, holosoma's notice, L_cmd logged); the same
  folder continued with another head is refused."""
  import json

  from focusnav.models.prior_head import NOTICE
  from focusnav.workflows.common import student_task_cfg
  from focusnav.workflows.gait import GaitConfig, load_gait, run_gait

  def config(head, steer=False):
    g = GaitCfg(
      iterations=1, num_steps_per_env=4, epochs=1, replay_rollouts=2,
      rollouts_per_batch=1, lambda_cmd=1.0,
    )  # fmt: skip
    return GaitConfig(
      env=student_task_cfg(2, "mujoco-c", 1),
      out=str(tmp_path / "gait"),
      gait=g,
      head=head,
      steer=steer,
      save_interval=1,
      device="cpu",
    )

  last = run_gait(config("prior"))
  policy, data = load_gait(last)
  assert isinstance(policy, PriorHeadPolicy) and data["notice"] == NOTICE
  assert len(data["model_cfg"]["action_scale"]) == 29
  record = json.loads((tmp_path / "gait" / "metrics.jsonl").read_text().splitlines()[0])
  assert record["command_loss"] > 0.0
  with pytest.raises(ValueError, match="head"):
    run_gait(config("mlp"))
  with pytest.raises(ValueError, match="--steer"):
    run_gait(config("prior", steer=True))
  # A student started from this gait keeps it: steer is read from the gait.
  from focusnav.workflows.distill import head_of

  assert head_of(None, None, None, None, str(last)) == ("prior", "fastsac", False)
  with pytest.raises(ValueError, match="steer=False"):
    head_of(None, None, True, None, str(last))
  # ``focusnav imitation`` scores a prior-head student's latent command against the
  # pilot's, here on the student's own states (--driver student).
  from focusnav.workflows.imitation import ImitationConfig, run_imitation

  mcfg = StudentModelCfg(
    method="gallant",
    head="prior",
    action_scale=tuple(data["model_cfg"]["action_scale"]),
  )
  student = str(tmp_path / "student.pt")
  save_student(StudentPolicy(mcfg), student)
  imit = run_imitation(
    ImitationConfig(
      teacher="pilot", students=(student,), num_envs=1, steps=3, num_rows=1,
      driver="student",
    )
  )  # fmt: skip
  got = imit["commands"][student]
  assert imit["driver"] == "student" and 0.0 < got["l_cmd"] < 12.0  # |u - c*| <= 2
  assert set(got) == {"l_cmd", "v_x", "v_y", "w_z"}
  # ... and per band of the goal's distance: the bands' shares cover the 3 steps.
  bands = imit["commands_by_goal_distance"][student]
  assert list(bands) == ["0-0.5 m", "0.5-1 m", ">1 m"]
  assert sum(b["share"] for b in bands.values()) == pytest.approx(1.0)


def test_a_steering_head_starts_as_the_steering_law_on_c_t():
  """steer: with the command layer at zero, u_t is the steering law's command on the
  c_t of x (by hand: goal 2 m ahead and 0.5 rad left: v_x = 0.6 cos 0.5, w_z = 0.5;
  goal behind: v_x = 0, w_z at its 0.8 bound; goal within 0.3 m: stand); the layer's
  output is added before the bound."""
  from focusnav.models.prior_head import steering_command

  cfg = _cfg(steer=True)
  torch.manual_seed(0)
  head = action_policy(cfg)
  assert head.steer and head.command_start == cfg.d_model + PROPRIO_DIM
  with torch.no_grad():
    head.command.weight.zero_()
  x = _x(cfg, 3, torch.Generator().manual_seed(4))
  c = torch.tensor([[2.0, 0.5, 0.5, 5.0], [-2.0, 0.1, 3.0, 5.0], [0.1, 0.1, 1.0, 5.0]])
  x[:, -4:] = c
  h = torch.randn(3, head.gru_hidden)
  want = torch.tensor(
    [[0.6 * math.cos(0.5), 0.0, 0.5], [0.0, 0.0, 0.8], [0.0, 0.0, 0.0]]
  )
  with torch.no_grad():
    torch.testing.assert_close(head.latent_command(h, x), want, atol=1e-6, rtol=0)
    torch.testing.assert_close(steering_command(c), want, atol=1e-6, rtol=0)
    head.command.bias.copy_(torch.tensor([0.3, 0.0, 0.0]))
    u = head.latent_command(h, x)
  # atanh(0.6 cos 0.5) + 0.3 through tanh
  assert float(u[0, 0]) == pytest.approx(
    math.tanh(math.atanh(0.6 * math.cos(0.5)) + 0.3)
  )
  with pytest.raises(ValueError, match="needs the input x"):
    head.latent_command(h)
  with pytest.raises(ValueError, match="steer needs the prior head"):
    StudentModelCfg(steer=True)


@pytest.mark.parametrize("dock", [0.0, 1.0])
def test_a_steering_students_export_holds_the_steering_law(tmp_path, dock):
  """The steering law (with its docking walk, ``dock``) is part of the exported
  graph: onnxruntime equals torch."""
  from focusnav.deploy.onnx_export import check_onnx, export_onnx

  torch.manual_seed(0)
  student = StudentPolicy(_cfg(method="gallant", steer=True, steer_dock=dock)).eval()
  path = export_onnx(student, tmp_path / "s.onnx", num_points=256)
  assert check_onnx(student, path, num_points=256) < 1e-4


def test_the_docking_law_by_hand_and_as_the_pilots_docking_walk():
  """docking_command on c_t's bearing e, by hand: ahead, 0.55 / 0.7 forward; left,
  0.55 / 0.5 = 1.1 sideways scaled to 0.5, turning at the 0.8 bound; behind, 0.55 /
  0.8 backward; 45 deg left, (0.556, 0.778) scaled by 0.5 / 0.778 to (0.357, 0.5),
  turning pi / 4 (under its 1 - 0.5 x 0.357 limit). It is the pilot's dock_command on
  random goals, and steering_command uses it within dock_radius only."""
  from focusnav.locomotion.pilot import PilotCfg, dock_command
  from focusnav.models.prior_head import docking_command, steering_command

  e = torch.tensor([0.0, math.pi / 2, math.pi, math.pi / 4])
  c = torch.stack([e.cos(), e.sin(), e, torch.full_like(e, 5.0)], dim=-1)
  s = 0.5 / (0.55 * math.sqrt(0.5) / 0.5)
  want = torch.tensor(
    [
      [0.55 / 0.7, 0.0, 0.0],
      [0.0, 0.5, 0.8],
      [-0.55 / 0.8, 0.0, 0.8],
      [0.55 * math.sqrt(0.5) / 0.7 * s, 0.5, math.pi / 4],
    ]
  )
  torch.testing.assert_close(docking_command(c), want, atol=1e-6, rtol=0)
  # The pilot's docking walk on the same goals, from random poses.
  gen = torch.Generator().manual_seed(0)
  pos = torch.rand(64, 2, generator=gen) * 4 - 2
  yaw = torch.rand(64, generator=gen) * 6.28 - 3.14
  goal = pos + torch.rand(64, 2, generator=gen) * 1.6 - 0.8
  pilot, _ = dock_command(PilotCfg(), pos, yaw, goal)
  d = goal - pos
  cs, sn = yaw.cos(), yaw.sin()
  p_yaw = torch.stack([cs * d[:, 0] + sn * d[:, 1], -sn * d[:, 0] + cs * d[:, 1]], -1)
  bearing = torch.atan2(p_yaw[:, 1], p_yaw[:, 0])
  ct = torch.cat([p_yaw, bearing[:, None], torch.full_like(bearing, 5.0)[:, None]], -1)
  torch.testing.assert_close(docking_command(ct), pilot, atol=1e-5, rtol=0)
  # Within the radius the law docks, beyond it steers, within 0.3 m it stands.
  far = torch.tensor([[2.0 * math.cos(1.2), 2.0 * math.sin(1.2), 1.2, 5.0]])
  near = far * torch.tensor([0.4, 0.4, 1.0, 1.0])  # 0.8 m away, the same bearing
  close = far * torch.tensor([0.1, 0.1, 1.0, 1.0])  # 0.2 m
  for ct, want in (
    (far, steering_command(far)),
    (near, docking_command(near)),
    (close, torch.zeros(1, 3)),
  ):
    got = steering_command(ct, dock_radius=1.0)
    torch.testing.assert_close(got, want, atol=1e-6, rtol=0)
  assert float(steering_command(near)[0, 1]) == 0.0  # the old law never side-steps


def test_a_docking_head_starts_as_the_docking_law_and_keeps_its_radius(tmp_path):
  """steer_dock: with the command layer at zero, u_t within the radius is the docking
  law's command (inside the bound); the radius is in the model config, so a saved
  student reloads with it; it needs steer; distill fills it in from the run it
  continues and refuses another."""
  from focusnav.models.prior_head import docking_command
  from focusnav.workflows.distill import head_of, saved_model_cfg, steer_dock_of

  cfg = _cfg(steer=True, steer_dock=1.0)
  torch.manual_seed(0)
  head = action_policy(cfg)
  assert head.steer_dock == 1.0
  with torch.no_grad():
    head.command.weight.zero_()
  x = _x(cfg, 1, torch.Generator().manual_seed(4))
  c = torch.tensor([[0.0, -0.7, -math.pi / 2, 5.0]])  # 0.7 m to the right
  x[:, -4:] = c
  with torch.no_grad():
    u = head.latent_command(torch.randn(1, head.gru_hidden), x)
  torch.testing.assert_close(u, docking_command(c), atol=1e-6, rtol=0)
  assert float(u[0, 1]) == pytest.approx(-0.5)  # sideways, to the right
  with pytest.raises(ValueError, match="needs steer"):
    _cfg(steer_dock=1.0)
  path = tmp_path / "student.pt"
  save_student(StudentPolicy(cfg), str(path))
  again = load_student(path)
  assert again.cfg.steer_dock == 1.0 and again.policy.steer_dock == 1.0
  assert steer_dock_of(None, str(path)) == 1.0
  assert steer_dock_of(1.0, str(path)) == 1.0
  with pytest.raises(ValueError, match="steer_dock=1"):
    steer_dock_of(0.0, str(path))
  assert steer_dock_of(None, None) == 0.0 and steer_dock_of(0.5, None) == 0.5
  # distill reads the model config once and hands it to both: the same answers
  saved = saved_model_cfg(str(path))
  assert steer_dock_of(None, str(path), saved=saved) == 1.0
  assert head_of(None, None, None, str(path), None, saved=saved) == (
    "prior",
    "fastsac",
    True,
  )
