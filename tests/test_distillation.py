"""DAgger with eq. 15 on rsl_rl's Distillation: on a fixed synthetic roll-out (no
simulator), the teacher stays bit-identical, every loss term falls, beta = 1 executes
the teacher, and the GRU's gradient stops at a done."""

import pytest
import torch
from rsl_rl.models import MLPModel
from tensordict import TensorDict

from focusnav.learning.distillation import (
  NestedRolloutStorage,
  StudentDistillation,
  StudentModel,
  per_joint_imitation_error,
  relative_imitation_error,
)
from focusnav.models.checkpoint import cfg_to_dict
from focusnav.models.config import StudentModelCfg

B, P, A, S = 4, 128, 29, 93


def _obs(seed=0):
  g = torch.Generator().manual_seed(seed)
  cfg = StudentModelCfg()
  h, w = cfg.grid.map_shape
  cloud = torch.rand(B, P, 5, generator=g)
  cloud[..., 0] = cloud[..., 0] * 4.0
  cloud[..., 1] = cloud[..., 1] * 3.0 - 1.5
  cloud[..., 2] = cloud[..., 2] - 0.7
  cloud[..., 3] = 1.0
  cloud[..., 4] = (cloud[..., 4] > 0.5).float()
  return TensorDict(
    {
      "student": TensorDict(
        {
          "joint_pos": torch.randn(B, S, generator=g),
          "command": torch.randn(B, 4, generator=g),
          "cloud": cloud,
        },
        batch_size=[B],
      ),
      "teacher": torch.randn(B, 12, generator=g),
      "ground_truth": TensorDict(
        {
          "traversability": (torch.rand(B, h, w, generator=g) > 0.3).float(),
          "waypoints": torch.randn(B, cfg.num_waypoints, 2, generator=g),
          "stability": torch.rand(B, 1, generator=g),
        },
        batch_size=[B],
      ),
    },
    batch_size=[B],
  )


def _algorithm(method="focusnav", steps=4, gradient_length=2, beta=0.0, **kw):
  torch.manual_seed(0)
  obs = _obs()
  groups = {"student": ["student"], "teacher": ["teacher"]}
  student = StudentModel(
    obs,
    groups,
    "student",
    A,
    cfg_to_dict(StudentModelCfg(method=method)),
    ("joint_pos",),
  )
  teacher = MLPModel(obs, groups, "teacher", A, hidden_dims=(32,))
  storage = NestedRolloutStorage("distillation", B, steps, obs, [A], "cpu")
  alg = StudentDistillation(
    student,
    teacher,
    storage,
    beta_start=beta,
    gradient_length=gradient_length,
    learning_rate=3e-3,
    **kw,
  )
  return alg, obs


def _rollout(alg, obs, steps, dones_at=()):
  for t in range(steps):
    alg.act(obs)
    done = torch.zeros(B, dtype=torch.bool)
    if t in dones_at:
      done[0] = True
    alg.process_env_step(obs, torch.zeros(B), done, {})


def test_teacher_bit_identical_and_every_loss_falls():
  alg, obs = _algorithm()
  before = {k: v.clone() for k, v in alg.teacher.state_dict().items()}
  history = []
  for _ in range(6):
    _rollout(alg, obs, 4)
    history.append(alg.update())
  for k, v in alg.teacher.state_dict().items():
    assert torch.equal(v, before[k]), k
  assert not any(p.requires_grad for p in alg.teacher.parameters())
  first, last = history[0], history[-1]
  # L_bc over the teacher actions' spread, by hand: the fixed observation gives the
  # (deterministic) teacher the same actions at every step, so the spread is over
  # the B envs of one step.
  a = alg.teacher(obs)
  spread = float(((a - a.mean(0)) ** 2).mean())
  assert last["behavior_relative"] == pytest.approx(last["behavior"] / spread)
  for term in ("behavior", "traversability", "waypoints", "gate"):
    assert last[term] < first[term], (term, first[term], last[term])
  assert last["behavior"] < 0.5 * first["behavior"]


def test_beta_one_executes_the_teacher_and_decays():
  alg, obs = _algorithm(beta=1.0)
  executed = alg.act(obs)
  assert torch.equal(executed, alg.teacher(obs))
  assert not torch.equal(executed, alg.transition.actions)  # the student's is stored
  alg.process_env_step(obs, torch.zeros(B), torch.zeros(B, dtype=torch.bool), {})
  alg.storage.clear()
  alg.beta = 0.0
  assert torch.equal(alg.act(obs), alg.transition.actions)
  with pytest.raises(ValueError, match="beta_start"):
    _algorithm(beta=1.5)


def test_beta_decays_to_its_floor_and_stays_there():
  """beta_k = max(beta_start x decay^k, beta_min) after k updates."""
  alg, obs = _algorithm(beta=0.8, beta_decay=0.5, beta_min=0.15)
  seen = []
  for _ in range(4):
    _rollout(alg, obs, 4)
    alg.update()
    seen.append(alg.beta)
  assert seen == pytest.approx([0.4, 0.2, 0.15, 0.15])
  with pytest.raises(ValueError, match="beta_min"):
    _algorithm(beta=0.5, beta_min=0.6)


def test_gru_gradient_spans_steps_and_stops_at_a_done():
  alg, obs = _algorithm(method="gallant")
  model = alg.student
  inputs, outs = [], []
  for t in range(4):
    o = obs.clone()
    x = o["student"]["joint_pos"].clone().requires_grad_(True)
    o["student"]["joint_pos"] = x
    inputs.append(x)
    outs.append(model(o))
    if t == 1:  # env 0 finishes after step 1
      done = torch.tensor([True, False, False, False])
      model.reset(done)
      model.detach_hidden_state(done)
  g = torch.autograd.grad(outs[3][:, 0].sum(), inputs[2], retain_graph=True)[0]
  assert g.abs().sum() > 0  # step 3 depends on step 2 through the GRU
  g0 = torch.autograd.grad(outs[3][:, 0].sum(), inputs[0])[0].abs().sum(-1)
  assert float(g0[0]) == 0.0  # ... and not across the cut at env 0's done
  assert bool((g0[1:] > 0).all())  # the envs that went on keep their history


def test_command_imitation_by_hand():
  """Two steps: v_x copied at half its swing plus 0.1 (error 0.4 and 0.6 -> RMS
  sqrt(0.26), correlation 1), v_y constant in the teacher (no correlation), w_z
  reversed (correlation -1, error 1 and 1)."""
  from focusnav.learning.distillation import command_imitation

  teacher = torch.tensor([[1.0, 0.0, 0.5], [-1.0, 0.0, -0.5]])
  student = torch.tensor([[0.6, 0.2, -0.5], [-0.4, 0.0, 0.5]])
  got = command_imitation(student, teacher)
  # per step: 0.16 + 0.04 + 1 = 1.2 and 0.36 + 0 + 1 = 1.36: mean 1.28
  assert got["l_cmd"] == pytest.approx(1.28)
  assert got["v_x"]["rms_error"] == pytest.approx(0.26**0.5)
  assert got["v_x"]["correlation"] == pytest.approx(1.0)
  assert got["v_x"]["student_mean"] == pytest.approx(0.1)
  assert got["v_x"]["teacher_mean"] == pytest.approx(0.0)
  assert got["v_y"]["correlation"] is None
  assert got["w_z"]["correlation"] == pytest.approx(-1.0)
  assert got["w_z"]["rms_error"] == pytest.approx(1.0)


def test_command_imitation_by_distance_by_hand():
  """Four steps at 0.2, 0.7, 0.9 and 3 m from the goal: the 0.5-1 m band holds two
  (share 0.5) with a student that stands while the teacher docks at 0.5 m/s
  (l_cmd 0.25), the others one each; an empty band holds only its share."""
  from focusnav.learning.distillation import command_imitation_by_distance

  teacher = torch.tensor(
    [[0.1, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.5, 0.0], [0.6, 0.0, 0.2]]
  )
  student = torch.tensor(
    [[0.1, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.6, 0.0, 0.0]]
  )
  distance = torch.tensor([0.2, 0.7, 0.9, 3.0])
  got = command_imitation_by_distance(student, teacher, distance)
  assert list(got) == ["0-0.5 m", "0.5-1 m", ">1 m"]
  assert [got[b]["share"] for b in got] == [0.25, 0.5, 0.25]
  assert got["0-0.5 m"]["l_cmd"] == pytest.approx(0.0)
  assert got["0.5-1 m"]["l_cmd"] == pytest.approx(0.25)  # (0.25 + 0.25) / 2
  assert got["0.5-1 m"]["v_x"]["teacher_mean"] == pytest.approx(0.25)
  assert got[">1 m"]["l_cmd"] == pytest.approx(0.04)
  empty = command_imitation_by_distance(student, teacher, distance, edges=(0.1,))
  assert empty["0-0.1 m"] == {"share": 0.0}
  with pytest.raises(ValueError, match="increasing"):
    command_imitation_by_distance(student, teacher, distance, edges=(1.0, 0.5))


def test_relative_imitation_error_by_hand():
  teacher = torch.tensor([[1.0, 0.0], [-1.0, 0.0]])
  assert relative_imitation_error(teacher, teacher) == 0.0
  assert relative_imitation_error(torch.zeros(2, 2), teacher) == pytest.approx(1.0)
  assert relative_imitation_error(0.5 * teacher, teacher) == pytest.approx(0.25)
  # Per joint, each against its own spread: joint 0 swings by 1 (variance 1) and
  # is copied at half its size (error 0.25); joint 1 swings by 0.1 (variance 0.01)
  # and is missed by 0.1 at every step (error 0.01 / 0.01 = 1).
  teacher = torch.tensor([[1.0, 0.1], [-1.0, -0.1]])
  student = torch.tensor([[0.5, 0.0], [-0.5, 0.0]])
  per = per_joint_imitation_error(student, teacher)
  assert per.tolist() == pytest.approx([0.25, 1.0])
  # The whole-action score weights them by their spreads: (0.25 + 0.01) / 1.01.
  assert relative_imitation_error(student, teacher) == pytest.approx(0.26 / 1.01)


def test_storage_keeps_nested_groups_and_counts_its_bytes():
  obs = _obs()
  storage = NestedRolloutStorage("distillation", B, 3, obs, [A], "cpu")
  assert storage.observations["student"]["cloud"].shape == (3, B, P, 5)
  assert storage.observations["student"]["cloud"].dtype == torch.float16
  assert storage.observations["student"]["command"].dtype == torch.float32
  sizes = NestedRolloutStorage.bytes_per_env_step(obs)
  assert sizes["student"] == (S + 4) * 4 + P * 5 * 2  # the cloud in float16
  stored = storage.observations[0]
  assert sizes["student"] == sum(
    t[0].numel() * t.element_size() for t in stored["student"].values(True, True)
  )
  assert sizes["teacher"] == 12 * 4


def _recording(alg):
  """Wrap the update's L_bc and optimiser step: each step's (actions, L_bc), and at
  every optimiser step d(L_bc of the window's last step)/d(stored S_p input)."""
  stored = alg.storage.observations["student"]["joint_pos"]
  stored.requires_grad_(True)
  steps, grads = [], []
  loss_fn, step = alg.loss_fn, alg._step

  def bc(actions, target):
    value = loss_fn(actions, target)
    steps.append((actions.detach().clone(), value))
    return value

  def optimiser_step(loss):
    g = torch.autograd.grad(steps[-1][1], stored, retain_graph=True)[0]
    grads.append((len(steps) - 1, g.abs().sum(-1)))  # [T, B] per stored step, env
    step(loss)

  alg.loss_fn, alg._step = bc, optimiser_step
  return steps, grads


def test_update_backpropagates_through_time_within_a_window_only():
  alg, obs = _algorithm(method="gallant", steps=6, gradient_length=3)
  _rollout(alg, obs, 6, dones_at=(3,))  # env 0 finishes at step 3
  _, grads = _recording(alg)
  alg.update()
  (t0, g0), (t1, g1) = grads
  assert (t0, t1) == (2, 5)
  # Step 2's loss reaches steps 0 and 1 of every env through the GRU ...
  assert bool((g0[0] > 0).all()) and bool((g0[1] > 0).all())
  assert float(g0[3:].abs().sum()) == 0.0  # ... and nothing after it
  # Step 5's loss: back to step 3 for envs 1-3; env 0's done at step 3 cuts it there.
  assert bool((g1[4] > 0).all())
  assert bool((g1[3, 1:] > 0).all()) and float(g1[3, 0]) == 0.0
  assert float(g1[:3].abs().sum()) == 0.0  # nothing across the optimiser step


def test_ground_truth_waypoints_feed_l_p_only():
  results = []
  for shift in (0.0, 1.0):
    alg, obs = _algorithm(method="focusnav", steps=4, gradient_length=10)
    _rollout(alg, obs, 4)
    alg.storage.observations["ground_truth"]["waypoints"] += shift
    steps, _ = _recording(alg)
    torch.manual_seed(3)  # the update's Gumbel samples
    losses = alg.update()
    results.append((steps, losses))
  (a, la), (b, lb) = results
  for (act_a, bc_a), (act_b, bc_b) in zip(a, b, strict=True):
    assert torch.equal(act_a, act_b)
    assert float(bc_a) == float(bc_b)
  assert la["behavior"] == lb["behavior"]
  assert abs(la["waypoints"] - lb["waypoints"]) > 1e-3


def test_rollout_thresholds_the_gate():
  alg, obs = _algorithm(method="focusnav")
  for _ in range(10):
    alg.act(obs)
    out = alg.student.last_output
    threshold = (out.gate_logits[:, 1] > out.gate_logits[:, 0]).float()
    assert torch.equal(out.gate, threshold)


def test_mixing_draws_resume_from_the_checkpoint():
  alg, obs = _algorithm(beta=0.5)
  alg.act(obs)
  saved = alg.save()
  expected = torch.rand(8, generator=alg._gen)
  other, _ = _algorithm(beta=0.5)
  other.load(saved, None, True)
  assert torch.equal(torch.rand(8, generator=other._gen), expected)
  assert other.beta == saved["dagger_beta"]
  fresh, _ = _algorithm(beta=0.5)
  assert not torch.equal(torch.rand(8, generator=fresh._gen), expected)


def test_a_checkpoint_of_another_generator_kind_resumes(recwarn):
  """A CUDA generator's state (16 bytes: seed, offset) cannot ``set_state`` into a
  CPU generator: today's learners draw on the CPU, and a CUDA state of an older
  checkpoint seeds them deterministically instead of failing."""
  alg, obs = _algorithm(beta=0.5)
  assert alg._gen.device.type == "cpu" and alg._replay_gen.device.type == "cpu"
  saved = alg.save()
  cuda_like = torch.tensor(
    list((1234).to_bytes(8, "little")) + list((64).to_bytes(8, "little")),
    dtype=torch.uint8,
  )
  with pytest.raises(RuntimeError):
    torch.Generator().set_state(cuda_like)  # what the old load did
  saved["dagger_generator"] = cuda_like
  runs = []
  for _ in range(2):
    other, _ = _algorithm(beta=0.5)
    other.load(saved, None, True)
    runs.append(torch.rand(8, generator=other._gen))
  assert torch.equal(runs[0], runs[1])
  assert any("another device" in str(w.message) for w in recwarn.list)
  # Draws for another device come from the same CPU stream, moved there.
  from focusnav.learning import rng

  a, b = rng.cpu_generator(3), rng.cpu_generator(3)
  on_meta = rng.rand(a, (4, 1), "meta")
  assert on_meta.device.type == "meta" and on_meta.shape == (4, 1)
  assert torch.equal(rng.rand(a, (4,), "cpu"), torch.rand(8, generator=b)[4:])


def test_the_student_reads_only_its_own_group():
  """Privileged groups (the teacher's, the labels) never reach the student's action:
  changing them leaves its actions and GRU state as they were."""
  alg, obs = _algorithm(method="focusnav")
  model = alg.student
  other = obs.clone()
  other["teacher"] = other["teacher"] + 5.0
  for key in ("traversability", "waypoints", "stability"):
    other["ground_truth"][key] = other["ground_truth"][key] * 0 + 3.0
  model.reset()
  a = model(obs).detach()
  h = model.get_hidden_state().detach()
  model.reset()
  b = model(other).detach()
  assert torch.equal(a, b) and torch.equal(h, model.get_hidden_state())
  # ... and the update's action path does not read them either (same Gumbel draws).
  model.in_update = True
  outs = []
  for o in (obs, other):
    torch.manual_seed(5)
    model.reset()
    outs.append(model(o).detach())
  model.in_update = False
  assert torch.equal(outs[0], outs[1])


class _StatefulTeacher(torch.nn.Module):
  """A teacher with a state of its own, told what was executed (as the pilot is)."""

  def __init__(self):
    super().__init__()
    self.seen = None

  def forward(self, obs):
    return torch.ones(obs.batch_size[0], A)

  def executed(self, actions):
    self.seen = actions.clone()

  def reset(self, dones=None, hidden_state=None):
    pass


def test_a_teacher_with_state_is_told_the_executed_actions():
  alg, obs = _algorithm(beta=0.5)
  alg.use_teacher(_StatefulTeacher())
  executed = alg.act(obs)
  assert torch.equal(alg.teacher.seen, executed)
  assert alg.teacher_loaded


def _assert_same_update(alg, losses, other, other_losses, atol):
  """Two updates gave the same losses and left the same parameters."""
  for key, value in losses.items():
    assert value == pytest.approx(other_losses[key], rel=1e-5, abs=1e-7), key
  for (name, a), (_, b) in zip(
    alg.student.named_parameters(), other.student.named_parameters(), strict=True
  ):
    torch.testing.assert_close(a, b, rtol=1e-5, atol=atol, msg=name)


@pytest.mark.parametrize("method", ["gallant", "wgsca_only"])
def test_a_window_encoded_in_one_batch_equals_step_by_step(method):
  """The update encodes a window's samples in one batch; step by step gives the same
  losses and the same parameters after the update (the gate-free variants: the
  Gumbel draws are the only difference otherwise)."""
  import copy

  alg, obs = _algorithm(method=method, steps=5, gradient_length=3)
  _rollout(alg, obs, 5, dones_at=(1,))
  alg.student.last_output = None  # the roll-out's graph: not copied
  alg.student.detach_hidden_state()
  alg.last_hidden_states = tuple(
    h.detach() if h is not None else None for h in alg.last_hidden_states
  )
  # Plain SGD: Adam would blow float noise on zero gradients (an attention key's
  # bias) up to a full step.
  alg.optimizer = torch.optim.SGD(alg.student.parameters(), lr=1e-2)
  other = copy.deepcopy(alg)
  alg.window_steps, other.window_steps = 3, 1  # the whole window; step by step
  batched, stepwise = alg.update(), other.update()
  _assert_same_update(alg, batched, other, stepwise, atol=1e-6)


def test_more_epochs_take_more_optimiser_steps_per_roll_out():
  from focusnav.tasks.nav.rl_cfg import student_distillation_cfg

  assert (
    student_distillation_cfg(num_learning_epochs=3)["algorithm"]["num_learning_epochs"]
    == 3
  )
  steps = []
  for epochs in (1, 3):
    alg, obs = _algorithm(method="gallant", steps=4, gradient_length=2)
    alg.num_learning_epochs = epochs
    _rollout(alg, obs, 4)
    alg.update()
    state = next(iter(alg.optimizer.state.values()))
    steps.append(int(state["step"]))
  assert steps == [2, 6]  # 4 steps in windows of 2, once or three times


def test_frozen_perception_stays_put_while_the_rest_learns():
  from focusnav.learning.distillation import FROZEN_PERCEPTION

  alg, obs = _algorithm(freeze_perception=True)
  policy = alg.student.policy
  before = {k: v.clone() for k, v in policy.state_dict().items()}
  history = []
  for _ in range(3):
    _rollout(alg, obs, 4)
    history.append(alg.update())
  after = policy.state_dict()
  frozen = [k for k in before if k.startswith(FROZEN_PERCEPTION)]
  assert frozen and all(torch.equal(before[k], after[k]) for k in frozen)
  moved = [
    k
    for k in before
    if not k.startswith(FROZEN_PERCEPTION) and not torch.equal(before[k], after[k])
  ]
  assert any(k.startswith("policy.") for k in moved)
  assert any(k.startswith("waypoint_predictor.") for k in moved)
  assert history[-1]["behavior"] < history[0]["behavior"]


@pytest.mark.parametrize("method", ["focusnav", "pgca"])
def test_kept_perception_gives_the_update_of_the_stored_clouds(method):
  """A frozen perception's F_bev and Î_t kept from the roll-out (made in inference
  mode, as the runner's) give the update the same losses and parameters as encoding
  the stored clouds again; the update then runs no BEV encoder. (The features of a
  batch of 4 and of 12 differ by float rounding; L_p of 45 at lr 1e-2 carries it to
  about 3e-6 in the parameters.)"""
  import copy

  alg, obs = _algorithm(
    method=method, steps=5, gradient_length=3, freeze_perception=True
  )
  other = copy.deepcopy(alg)
  alg.cache_perception, other.cache_perception = True, False
  for a in (alg, other):
    with torch.inference_mode():
      _rollout(a, obs, 5, dones_at=(1,))
    a.student.last_output = None
    a.optimizer = torch.optim.SGD(a.student.parameters(), lr=1e-2)
  assert alg._kept is not None and other._kept is None
  kept_bev = alg._kept["bev"]
  assert kept_bev.shape[:2] == (5, B) and not kept_bev.is_inference()
  calls = []
  alg.student.policy.bev.register_forward_hook(lambda *a: calls.append(1))
  torch.manual_seed(1)
  kept = alg.update()
  torch.manual_seed(1)
  again = other.update()
  assert calls == []
  _assert_same_update(alg, kept, other, again, atol=1e-5)


def test_kept_perception_is_refused_for_a_learning_perception():
  alg, obs = _algorithm(method="gallant")
  alg.cache_perception = True
  with pytest.raises(RuntimeError, match="freeze_perception"):
    alg.act(obs)


def test_the_student_task_gives_the_student_only_onboard_terms():
  """The observation the student model is built on and reads: the student group of
  the student task, whose terms are S_p (IMU and encoders, no base velocity, no gait
  phase), c_t and the fused cloud; the privileged groups go to the teacher (and the
  labels to the update) only."""
  from mjlab.tasks.registry import load_env_cfg

  from focusnav.tasks.nav import STUDENT_ROUGH
  from focusnav.tasks.nav.env_cfgs import PROPRIO_TERMS
  from focusnav.tasks.nav.rl_cfg import student_distillation_cfg

  cfg = load_env_cfg(STUDENT_ROUGH)
  terms = list(cfg.observations["student"].terms)
  assert terms == [*PROPRIO_TERMS, "command", "cloud"]
  assert not {"base_lin_vel", "phase", "maps", "elevation"} & set(terms)
  agent = student_distillation_cfg("focusnav")
  assert agent["obs_groups"]["student"] == ["student"]
  assert "student" not in agent["obs_groups"]["teacher"]
  # The model reads that one group: an observation without the others is enough.
  alg, obs = _algorithm()
  model = alg.student
  only = TensorDict({"student": obs["student"]}, batch_size=obs.batch_size)
  a = model(only).detach()
  model.reset()
  assert torch.equal(a, model(obs).detach())


def test_replayed_roll_outs_feed_every_epoch_but_the_last():
  """``replay_rollouts``: the update keeps the latest K roll-outs (copies); each
  epoch but the last passes over one drawn from them, the last over the newest; the
  optimiser takes as many steps as without; the draws resume from the checkpoint."""
  alg, obs = _algorithm(method="gallant", steps=4, gradient_length=2)
  alg.replay_rollouts, alg.num_learning_epochs = 2, 3
  alg.replay = type(alg.replay)(maxlen=2)
  seen = []
  real = alg._window_loss

  def spy(window, totals, start=0, perception=None, commands=None):
    seen.append(window[0].observations)
    return real(window, totals, start, perception, commands)

  alg._window_loss = spy
  history = []
  for k in range(4):
    o = obs.clone()
    o["student"]["command"] = o["student"]["command"] + k  # tells roll-outs apart
    _rollout(alg, o, 4)
    seen.clear()
    history.append(alg.update())
    assert len(alg.replay) == min(k + 1, 2)
    newest = alg.replay[-1].observations[0]["student"]["command"]
    assert torch.equal(newest, o["student"]["command"])
    assert len(seen) == 6  # 3 passes x 2 windows
    assert torch.equal(seen[-1]["student"]["command"], o["student"]["command"])
  state = next(iter(alg.optimizer.state.values()))
  assert int(state["step"]) == 4 * 6
  assert history[-1]["behavior"] < history[0]["behavior"]
  saved = alg.save()
  a = torch.randint(2, (5,), generator=alg._replay_gen)
  alg._replay_gen.manual_seed(123)
  alg.load(saved, None, True)
  assert torch.equal(torch.randint(2, (5,), generator=alg._replay_gen), a)
  with pytest.raises(ValueError, match="replay_rollouts"):
    _algorithm(replay_rollouts=-1)


def test_frozen_waypoints_stay_put_and_the_update_runs_nothing_before_wgsca():
  """``freeze_waypoints``: the tokens' projection and the waypoint predictor are
  held too; WGSCA, the gate and the GRU learn from the kept tokens and waypoints
  (the update runs neither the BEV encoder nor the waypoint predictor); L_p is the
  free-running error, logged."""
  from focusnav.learning.distillation import FROZEN_PERCEPTION, FROZEN_WAYPOINTS

  alg, obs = _algorithm(freeze_perception=True, freeze_waypoints=True)
  policy = alg.student.policy
  before = {k: v.clone() for k, v in policy.state_dict().items()}
  calls = []
  for m in (policy.bev, policy.waypoint_predictor, policy.patch_embed):
    m.register_forward_hook(lambda *a: calls.append(alg.student.in_update))
  history = []
  for it in range(3):
    _rollout(alg, obs, 4)
    if it == 0:
      # No Î_t: a frozen decoder has nothing to learn from it.
      assert set(alg._kept) == {"tokens", "waypoints", "latents"}
      free = alg.student.last_output.waypoints.waypoints
    history.append(alg.update())
  assert calls and not any(calls)  # in the roll-outs only
  after = policy.state_dict()
  frozen = [k for k in before if k.startswith(FROZEN_PERCEPTION + FROZEN_WAYPOINTS)]
  assert any(k.startswith("waypoint_predictor.") for k in frozen)
  assert all(torch.equal(before[k], after[k]) for k in frozen)
  for part in ("wgsca.", "gate.", "policy."):
    assert any(
      k.startswith(part) and not torch.equal(before[k], after[k]) for k in before
    ), part
  assert history[-1]["behavior"] < history[0]["behavior"]
  # The same observation every step: the logged L_p is this decoding's error.
  truth = obs["ground_truth"]["waypoints"]
  by_hand = float((free - truth).square().sum(dim=(1, 2)).mean())
  assert history[0]["waypoints"] == pytest.approx(by_hand, rel=1e-5)
  with pytest.raises(ValueError, match="freeze_perception"):
    _algorithm(freeze_waypoints=True)


def test_frozen_waypoints_learn_the_same_without_the_waypoint_labels():
  """A roll-out without the planner's labels (``distillation_env_cfg`` leaves them
  out when the predictor is frozen): the same update, L_p not logged."""
  import copy

  alg, obs = _algorithm(freeze_perception=True, freeze_waypoints=True)
  other = copy.deepcopy(alg)
  bare = obs.clone()
  del bare["ground_truth"]["waypoints"]
  for a, o in ((alg, obs), (other, bare)):
    a.storage = NestedRolloutStorage("distillation", B, 4, o, [A], "cpu")
    torch.manual_seed(3)
    _rollout(a, o, 4)
  torch.manual_seed(4)
  with_labels = alg.update()
  torch.manual_seed(4)
  without = other.update()
  assert "waypoints" in with_labels and "waypoints" not in without
  assert "traversability" not in with_labels  # a frozen perception: L_t not measured
  for k in ("behavior", "gate"):
    assert without[k] == pytest.approx(with_labels[k], rel=1e-6), k
  for (k, v), w in zip(
    alg.student.state_dict().items(), other.student.state_dict().values(), strict=True
  ):
    assert torch.allclose(v, w, atol=1e-6), k
  # A waypoint predictor that learns cannot go without its labels.
  learning, _ = _algorithm(freeze_perception=True)
  learning.storage = NestedRolloutStorage("distillation", B, 4, bare, [A], "cpu")
  _rollout(learning, bare, 4)
  with pytest.raises(KeyError, match="waypoints"):
    learning.update()


def test_a_frozen_perception_decodes_no_traversability_and_needs_no_labels():
  """A frozen decoder has nothing to learn from Î_t: the roll-out leaves it out
  (NaN), the env can leave I_t out (``distillation_env_cfg``), and the update is
  the same to the bit with or without the labels; L_t is not logged."""
  import copy

  alg, obs = _algorithm(freeze_perception=True)
  other = copy.deepcopy(alg)
  bare = obs.clone()
  del bare["ground_truth"]["traversability"]
  for a, o in ((alg, obs), (other, bare)):
    a.storage = NestedRolloutStorage("distillation", B, 4, o, [A], "cpu")
    torch.manual_seed(3)
    _rollout(a, o, 4)
  assert torch.isnan(alg.student.last_output.traversability_logits).all()
  torch.manual_seed(4)
  with_labels = alg.update()
  torch.manual_seed(4)
  without = other.update()
  assert "traversability" not in with_labels and "traversability" not in without
  assert with_labels == without
  for (k, v), w in zip(
    alg.student.state_dict().items(), other.student.state_dict().values(), strict=True
  ):
    assert torch.equal(v, w), k
  # A learning perception still decodes Î_t and learns L_t from I_t.
  learning, obs = _algorithm()
  _rollout(learning, obs, 4)
  assert torch.isfinite(learning.student.last_output.traversability_logits).all()
  assert learning.update()["traversability"] > 0


@pytest.mark.parametrize("method", ["focusnav", "pgca", "gallant"])
def test_kept_tokens_and_waypoints_give_the_update_of_the_stored_clouds(method):
  """A frozen perception, token projection and waypoint predictor: the features
  kept from the roll-out give the same losses and parameters as computing them
  again from the stored clouds."""
  import copy

  alg, obs = _algorithm(
    method=method,
    steps=5,
    gradient_length=3,
    freeze_perception=True,
    freeze_waypoints=True,
  )
  other = copy.deepcopy(alg)
  alg.cache_perception, other.cache_perception = True, False
  for a in (alg, other):
    with torch.inference_mode():
      _rollout(a, obs, 5, dones_at=(1,))
    a.student.last_output = None
    a.optimizer = torch.optim.SGD(a.student.parameters(), lr=1e-2)
  assert "tokens" in alg._kept and other._kept is None
  torch.manual_seed(1)
  kept = alg.update()
  torch.manual_seed(1)
  again = other.update()
  _assert_same_update(alg, kept, other, again, atol=1e-5)


def test_roll_outs_side_by_side_make_one_batch_per_pass():
  """``rollouts_per_batch`` k: every pass is k roll-outs as k x B envs (the newest
  among those of the last), so the optimiser takes the same steps over k times the
  samples; the replay's copies leave the cloud out when features are kept."""
  alg, obs = _algorithm(
    method="gallant",
    steps=4,
    gradient_length=2,
    freeze_perception=True,
    freeze_waypoints=True,
    replay_rollouts=4,
    rollouts_per_batch=3,
  )
  alg.num_learning_epochs = 2
  sizes = []
  alg.student.policy.policy.cell.register_forward_hook(
    lambda m, i, o: sizes.append(i[0].shape[0])
  )
  seen = []
  real = alg._window_loss

  def spy(window, totals, start=0, kept=None, commands=None):
    seen.append(window[0].observations)
    return real(window, totals, start, kept, commands)

  alg._window_loss = spy
  for k in range(3):
    o = obs.clone()
    o["student"]["command"] = o["student"]["command"] + k
    _rollout(alg, o, 4)
    sizes.clear(), seen.clear()
    alg.update()
    assert sizes == [3 * B] * 8  # 2 passes x 4 steps
    assert alg.student.hidden.shape[0] == B  # the next roll-out goes on from it
    last = seen[-1]["student"]["command"][:B]
    assert torch.equal(last, o["student"]["command"])  # the newest leads the last
  assert "cloud" not in alg.replay[-1].observations["student"].keys()
  state = next(iter(alg.optimizer.state.values()))
  assert int(state["step"]) == 3 * 2 * 2
  with pytest.raises(ValueError, match="replay_rollouts"):
    _algorithm(rollouts_per_batch=2)


def test_a_resumed_distillation_seeds_its_env_past_the_episodes_it_ran(tmp_path):
  from focusnav.io import CheckpointMismatchError
  from focusnav.learning.distill_runner import resumed_env_seed

  assert resumed_env_seed(42, None) == 42
  path = tmp_path / "model_9.pt"
  torch.save({"iter": 9, "student_state_dict": {}}, path)
  assert resumed_env_seed(42, str(path)) == 52  # goes on with iteration 10
  torch.save({"weights": 1}, tmp_path / "other.pt")
  with pytest.raises(CheckpointMismatchError):
    resumed_env_seed(42, str(tmp_path / "other.pt"))


class _CommandTeacher(MLPModel):
  """A fixed teacher that also says which velocity command it issued (as the
  pilot does): a fixed function of the student's command c_t."""

  last_command = None

  def forward(self, obs, *args, **kwargs):
    self.last_command = torch.tanh(obs["student"]["command"][:, :3]) * 0.5
    return super().forward(obs, *args, **kwargs)


def test_l_cmd_trains_a_prior_heads_latent_command_towards_the_issued_one():
  from focusnav.models.prior_head import PriorHeadPolicy, command_loss

  torch.manual_seed(0)
  obs = _obs()
  groups = {"student": ["student"], "teacher": ["teacher"]}
  cfg = StudentModelCfg(method="gallant", head="prior", action_scale=(0.5,) * A)
  student = StudentModel(obs, groups, "student", A, cfg_to_dict(cfg), ("joint_pos",))
  assert isinstance(student.policy.policy, PriorHeadPolicy)
  teacher = _CommandTeacher(obs, groups, "teacher", A, hidden_dims=(32,))
  storage = NestedRolloutStorage("distillation", B, 4, obs, [A], "cpu")
  alg = StudentDistillation(
    student, teacher, storage, gradient_length=2, learning_rate=3e-3, lambda_cmd=1.0
  )
  # the update's L_cmd on its first step, by hand: the latent command at step 0
  # from zeros against the issued command
  _rollout(alg, obs, 4)
  assert torch.equal(alg._commands[0], teacher.last_command)
  history = [alg.update()]
  for _ in range(7):
    _rollout(alg, obs, 4)
    history.append(alg.update())
  assert history[-1]["command"] < 0.5 * history[0]["command"]
  with torch.no_grad():
    x, _ = student.encode(obs)
    student.policy.policy(x, None)
    u = student.policy.policy.last_command
  assert command_loss(u, teacher.last_command).item() < history[0]["command"]
  # without the weight no command is kept or logged; an MLP head is refused one
  plain, obs = _algorithm()
  _rollout(plain, obs, 4)
  assert plain._commands is None and "command" not in plain.update()
  with pytest.raises(ValueError, match="prior head"):
    _algorithm(lambda_cmd=1.0)
