"""PPO from the prior head (``focusnav.learning.prior_head_ppo``): the clock travels
with the roll-out, so PPO's update sees each step's action as it was drawn; a run
trains, saves its head and the bias decay's state, resumes both, and evaluates."""

import math
from types import SimpleNamespace

import pytest
import torch
import yaml
from tensordict import TensorDict

from focusnav.learning.prior_head_ppo import (
  ALGORITHM_CLASS,
  CLOCK_KEY,
  INIT_STD,
  NOISE_KEY,
  NOISE_TIME,
  SAMPLE_KEY,
  PriorClockPPO,
  PriorHeadActor,
  prior_head_agent,
)
from focusnav.models.prior_head import PROPRIO_LAYOUT
from focusnav.prior_contract import GAIT_PERIOD, POLICY_DT

B = 3
ACTOR_TERMS = (("base_lin_vel", 3), *PROPRIO_LAYOUT, ("command", 4))
"""The oracle's actor group, in order (100 values)."""


def _slices():
  out, start = {}, 0
  for name, n in ACTOR_TERMS:
    out[name] = (start, n)
    start += n
  return {name: out[name] for name, _ in PROPRIO_LAYOUT}


def _obs(seed: int = 0) -> TensorDict:
  g = torch.Generator().manual_seed(seed)
  return TensorDict(
    {
      "actor": 0.1 * torch.randn(B, 100, generator=g),
      "critic": 0.1 * torch.randn(B, 103, generator=g),
      "maps": torch.rand(B, 2, 40, 32, generator=g),
    },
    batch_size=[B],
  )


def _agent() -> dict:
  from dataclasses import asdict

  from focusnav.tasks.nav.rl_cfg import cpu_smoke, oracle_ppo_runner_cfg

  agent = asdict(cpu_smoke(oracle_ppo_runner_cfg()))
  agent["multi_gpu"] = None
  for key in ("rnn_type", "rnn_hidden_dim", "rnn_num_layers"):  # as mjlab's runner
    agent["critic"].pop(key, None)
  return prior_head_agent(agent, [0.5] * 29, _slices())


def _algorithm(walk: bool = True) -> PriorClockPPO:
  """PPO on a fake env of B envs; ``walk``: the command layer's bias set so that
  the mean command is (0.46, 0, 0) (it starts near zero: the prior standing)."""
  agent = _agent()
  assert agent["algorithm"]["class_name"] == ALGORITHM_CLASS
  env = SimpleNamespace(num_envs=B, num_actions=29)
  alg = PriorClockPPO.construct_algorithm(_obs(), env, agent, "cpu")
  if walk:
    last = [m for m in alg.actor.mlp.modules() if isinstance(m, torch.nn.Linear)][-1]
    with torch.no_grad():
      last.bias.copy_(torch.tensor([0.5, 0.0, 0.0]))
  return alg


def test_the_clock_advances_with_each_step_and_resets_with_the_episode():
  """The stored clock of step t is the clock before it; after a step a walking
  env's phase has moved by 2 pi dt / period; a finished env's clock is zeros
  again, the prior's reset."""
  torch.manual_seed(0)
  alg = _algorithm()
  assert isinstance(alg.actor, PriorHeadActor)
  assert not any(p.requires_grad for p in alg.actor.prior.parameters())
  obs = _obs()
  alg.act(obs)
  assert torch.equal(alg.transition.observations[CLOCK_KEY], torch.zeros(B, 3))
  step = 2 * math.pi * POLICY_DT / GAIT_PERIOD
  assert (alg.clock[:, 2] == 0).all()  # walking
  phase = alg.clock[:, :2] + torch.tensor([0.0, math.pi])  # the feet's phases
  start = torch.tensor([0.0, math.pi])
  want = torch.atan2(torch.sin(start + step), torch.cos(start + step))
  torch.testing.assert_close(phase, want.expand(B, 2))
  alg.process_env_step(
    obs, torch.zeros(B), torch.tensor([0, 1, 0]), {"time_outs": torch.zeros(B)}
  )
  assert torch.equal(alg.clock[1], torch.zeros(3)) and bool(
    alg.clock[0].abs().sum() > 0
  )


def test_the_mean_command_starts_near_zero_and_the_prior_stands():
  """z_0's mean is near zero (the command layer's last weights at 0.1 x, zero bias):
  with the mean command the prior's phase rule holds the feet, so the clock says
  standing; the roll-out draws commands around it, the noise's innovation at
  INIT_STD x sqrt(1 - rho^2) (a stationary std of INIT_STD), rho = exp(-0.02 / 0.5)."""
  torch.manual_seed(0)
  alg = _algorithm(walk=False)
  actor = alg.actor
  actor(_obs())  # the mean policy (inference clock)
  assert actor.last_command.abs().max() < 0.01 and (actor.clock[:, 2] == 1).all()
  alg.act(_obs())
  rho = math.exp(-0.02 / NOISE_TIME)
  assert actor.rho == pytest.approx(rho)
  innovation = INIT_STD * math.sqrt(1 - rho**2)
  torch.testing.assert_close(actor.output_std, torch.full((B, 3), innovation))
  assert actor.last_draw.abs().max() > 0.05


def test_ppos_update_scores_the_stored_command_draws():
  """The roll-out stores each step's draw z_t, the noise before it and the clock
  with its observation; each step's stored noise is the last draw less its mean; on
  those stored observations the actor's log-probability equals the roll-out's (ratio
  1, the normaliser held still) and is the log-density of z_t under N(mean + rho x
  noise, sigma), whatever env actions are passed; without them (inference) the actor
  returns the prior driven by the mean command."""
  torch.manual_seed(0)
  alg = _algorithm()
  stored, means = [], []
  for t in range(3):
    obs = _obs(t)
    alg.act(obs)
    tr = alg.transition
    assert SAMPLE_KEY in tr.observations.keys() and CLOCK_KEY in tr.observations.keys()
    if stored:
      prev = stored[-1][0]
      torch.testing.assert_close(
        tr.observations[NOISE_KEY], prev[SAMPLE_KEY] - means[-1]
      )
    else:
      assert torch.equal(tr.observations[NOISE_KEY], torch.zeros(B, 3))
    means.append(alg.actor.last_mean.clone())
    stored.append((tr.observations, tr.actions, tr.actions_log_prob))
    tr.clear()  # no env step: the normaliser's statistics stay put
  actor = alg.actor
  for obs, actions, log_prob in stored:
    actor(obs, stochastic_output=True)
    torch.testing.assert_close(actor.get_output_log_prob(actions), log_prob)
    torch.testing.assert_close(
      actor.get_output_log_prob(torch.zeros_like(actions)), log_prob
    )
    mean, std = actor.output_mean, actor.output_std
    torch.testing.assert_close(mean, actor.last_mean + actor.rho * obs[NOISE_KEY])
    z = obs[SAMPLE_KEY]
    by_hand = (
      -((z - mean) ** 2) / (2 * std**2) - std.log() - 0.5 * math.log(2 * math.pi)
    ).sum(-1)
    torch.testing.assert_close(log_prob, by_hand)
  obs2 = stored[2][0].copy()
  del obs2[SAMPLE_KEY]
  executed = actor(obs2, stochastic_output=False)
  assert executed.shape == (B, 29) and torch.isfinite(executed).all()
  assert not torch.allclose(executed, stored[2][1])  # the draw was not the mean


def test_a_kickstarted_prior_head_run_and_a_bad_head_are_refused():
  from mjlab.tasks.registry import load_env_cfg, load_rl_cfg

  from focusnav.tasks.nav import ORACLE_FLAT
  from focusnav.workflows.train import TrainConfig, agent_dict

  cfg = TrainConfig(env=load_env_cfg(ORACLE_FLAT), agent=load_rl_cfg(ORACLE_FLAT))
  cfg.head, cfg.kickstart = "prior", "pilot"
  with pytest.raises(ValueError, match="kickstart"):
    agent_dict(cfg)
  cfg.head, cfg.kickstart = "resnet", None
  with pytest.raises(ValueError, match="unknown --head"):
    agent_dict(cfg)


def test_the_command_noise_is_held_at_its_bound():
  """``max_std`` clamps the Gaussian's std (the noise's innovation) at max_std x
  sqrt(1 - rho^2): a std parameter grown past it (as the entropy bonus grew it)
  draws at the bound, one inside it draws as it is; train's default bound is the
  initial std, 0 lifts it, a bound below the start or a bound without the prior
  head is refused."""
  from mjlab.tasks.registry import load_env_cfg, load_rl_cfg

  from focusnav.learning.prior_head_ppo import noise_rho
  from focusnav.tasks.nav import ORACLE_FLAT
  from focusnav.workflows.train import TrainConfig, agent_dict, prior_noise_bound

  innovation = math.sqrt(1.0 - noise_rho(NOISE_TIME) ** 2)
  agent = _agent()
  agent = prior_head_agent(agent, [0.5] * 29, _slices(), max_std=0.3)
  assert agent["actor"]["distribution_cfg"]["std_range"][1] == pytest.approx(
    0.3 * innovation
  )
  env = SimpleNamespace(num_envs=B, num_actions=29)
  alg = PriorClockPPO.construct_algorithm(_obs(), env, agent, "cpu")
  distribution = alg.actor.distribution
  for param, expected in ((1.0, 0.3 * innovation), (0.01, 0.01)):
    with torch.no_grad():
      distribution.std_param.fill_(param)
    alg.act(_obs(1))
    assert torch.allclose(alg.actor.output_std, torch.full((3,), expected), atol=1e-7)
  with pytest.raises(ValueError, match="below the initial std"):
    prior_head_agent(_agent(), [0.5] * 29, _slices(), init_std=0.25, max_std=0.2)

  assert prior_noise_bound(None, None) == INIT_STD
  assert prior_noise_bound(0.4, None) == 0.4
  assert prior_noise_bound(None, 0.5) == 0.5
  assert prior_noise_bound(None, 0.0) is None
  for bad, match in ((0.1, "below the initial std"), (-1.0, ">= 0")):
    with pytest.raises(ValueError, match=match):
      prior_noise_bound(None, bad)
  cfg = TrainConfig(env=load_env_cfg(ORACLE_FLAT), agent=load_rl_cfg(ORACLE_FLAT))
  cfg.max_std = 0.5
  with pytest.raises(ValueError, match="use --head prior"):
    agent_dict(cfg)


@pytest.mark.slow
def test_train_with_the_prior_head_saves_resumes_and_evaluates(tmp_path):
  """Two smoke iterations with ``--head prior``; the checkpoint names the head (with
  holosoma's notice) and holds the bias decay's state; a resume without the flag
  keeps the head and continues the decay from the state it finds; the evaluation
  loads the checkpoint into a prior-head actor whose clock resets with the episode."""
  from mjlab.tasks.registry import load_env_cfg, load_rl_cfg

  from focusnav.evaluation.policies import OraclePolicy, load_policy
  from focusnav.io import atomic_torch_save
  from focusnav.learning.checkpoint import checkpoints_in
  from focusnav.learning.prior_head_ppo import HEAD_INFO
  from focusnav.learning.runner import CURRICULUM_STATE
  from focusnav.models.prior_head import NOTICE
  from focusnav.tasks.nav import ORACLE_FLAT
  from focusnav.workflows.common import build_env
  from focusnav.workflows.play import _policy_for
  from focusnav.workflows.train import TrainConfig, run_train

  def small(log_root):
    env = load_env_cfg(ORACLE_FLAT)
    env.scene.num_envs = 2
    env.scene.terrain.terrain_generator.num_rows = 1
    env.scene.terrain.max_init_terrain_level = 0
    env.sim.backend = "mujoco-c"
    cfg = TrainConfig(env=env, agent=load_rl_cfg(ORACLE_FLAT), log_root=str(log_root))
    cfg.smoke, cfg.device = True, "cpu"
    cfg.agent.max_iterations = 2
    return cfg

  cfg = small(tmp_path / "a")
  cfg.head = "prior"
  run = run_train(ORACLE_FLAT, cfg)
  first = checkpoints_in(run)[-1]
  saved_env = yaml.safe_load((run / "params" / "env.yaml").read_text())
  noise = {
    k: t["noise"] for k, t in saved_env["observations"]["actor"]["terms"].items()
  }
  assert noise["base_ang_vel"] is None and noise["projected_gravity"] is None
  assert (noise["joint_pos"]["n_max"], noise["joint_vel"]["n_max"]) == (0.01, 0.1)
  data = torch.load(first, weights_only=False)
  head = data["infos"][HEAD_INFO]
  assert head["head"] == "prior" and head["notice"] == NOTICE
  assert any(k.startswith("prior.") for k in data["actor_state_dict"])
  state = data["infos"][CURRICULUM_STATE]["velocity_bias"]
  assert set(state) == {"mean_task", "episodes", "progress"}
  from focusnav.learning.runner import TERRAIN_STATE

  assert data["infos"][TERRAIN_STATE]["levels"].shape == (2,)  # each env's row
  state.update(progress=100.0, mean_task=7.0, episodes=40)  # a run well into the decay
  atomic_torch_save(data, first)

  resumed = small(tmp_path / "b")
  resumed.resume = str(first)
  second = checkpoints_in(run_train(ORACLE_FLAT, resumed))[-1]
  data2 = torch.load(second, weights_only=False)
  assert resumed.head == "prior" and data2["infos"][HEAD_INFO]["head"] == "prior"
  state2 = data2["infos"][CURRICULUM_STATE]["velocity_bias"]
  steps = (  # the env steps the resumed run made
    data2["infos"]["env_state"]["common_step_counter"]
    - data["infos"]["env_state"]["common_step_counter"]
  )
  assert steps >= resumed.agent.num_steps_per_env
  assert state2["progress"] == pytest.approx(100.0 + steps)
  assert state2["episodes"] >= 40

  policy = load_policy(str(second))
  assert isinstance(policy, OraclePolicy) and policy.head["head"] == "prior"
  play = load_env_cfg(ORACLE_FLAT, play=True)
  play.scene.num_envs = 2
  play.scene.terrain.terrain_generator.num_rows = 1
  play.sim.backend = "mujoco-c"
  env = build_env(play, "cpu")
  try:
    policy.bind(env)
    obs = env.get_observations()
    for _ in range(3):
      actions = policy.act(obs)
      assert actions.shape == (2, 29) and torch.isfinite(actions).all()
      obs, *_ = env.step(actions)
    actor = policy._policy
    assert actor.command_slice == tuple(head["command_slice"]) == (96, 4)  # --steer
    assert bool(actor.clock[:, :2].abs().sum() > 0)
    policy.reset(torch.tensor([True, False]))
    assert torch.equal(actor.clock[0], torch.zeros(3))
    # `focusnav play` builds the same actor from the checkpoint.
    played = _policy_for(str(second), ORACLE_FLAT, env, load_rl_cfg(ORACLE_FLAT), "cpu")
    assert played(obs).shape == (2, 29)
  finally:
    env.close()
  from focusnav.learning.prior_head_ppo import refuse_prior_head

  with pytest.raises(NotImplementedError, match="prior-head oracle"):
    refuse_prior_head(second, "the ONNX export")


def test_the_steering_law_by_hand():
  """Goal 2 m ahead: v_x 0.6, no turn. Goal 1 m to the left (e_yaw pi/2): turn at
  the 0.8 rad/s cap, no forward speed (cos 0). Goal 0.4 m ahead at 30 degrees:
  v_x = 0.6 cos(30 deg) x 0.4 / 0.5, w_z = pi / 6. Within 0.3 m: all zero."""
  from focusnav.models.prior_head import steering_command

  e = math.pi / 6
  c = torch.tensor(
    [
      [2.0, 0.0, 0.0, 5.0],
      [0.0, 1.0, math.pi / 2, 5.0],
      [0.4 * math.cos(e), 0.4 * math.sin(e), e, 5.0],
      [0.1, 0.1, math.pi / 4, 5.0],
    ]
  )
  want = torch.tensor(
    [
      [0.6, 0.0, 0.0],
      [0.0, 0.0, 0.8],
      [0.6 * math.cos(e) * 0.8, 0.0, e],
      [0.0, 0.0, 0.0],
    ]
  )
  torch.testing.assert_close(steering_command(c), want, atol=1e-6, rtol=0)


def test_with_the_steering_law_the_mean_command_is_the_laws():
  """The actor's learned command starts near zero, so with the steering law its
  mean command is the law's (up to the bound's 95 % clip)."""
  from focusnav.models.prior_head import steering_command

  torch.manual_seed(0)
  agent = _agent()
  agent["actor"]["command_slice"] = [96, 4]  # c_t closes the oracle's actor group
  alg = PriorClockPPO.construct_algorithm(
    _obs(), SimpleNamespace(num_envs=B, num_actions=29), agent, "cpu"
  )
  obs = _obs()
  obs["actor"][:, 96:] = torch.tensor([[2.0, 0.5, 0.245, 5.0]] * B)
  alg.actor(obs)
  torch.testing.assert_close(
    alg.actor.last_command, steering_command(obs["actor"][:, 96:]), atol=0.02, rtol=0
  )


def test_prior_noise_is_holosomas_on_the_actor_only():
  """``with_prior_noise``: the actor's terms the prior reads carry holosoma's noise
  (none on the IMU, 0.01 rad and 0.1 rad/s on the joints), the critic keeps
  mjlab's, the input config is not changed, and a group the env lacks is refused."""
  from mjlab.tasks.registry import load_env_cfg

  from focusnav.tasks.nav import ORACLE_FLAT
  from focusnav.tasks.nav.env_cfgs import with_prior_noise

  cfg = load_env_cfg(ORACLE_FLAT)
  out = with_prior_noise(cfg, "actor")
  actor = out.observations["actor"].terms
  assert (
    actor["base_ang_vel"].noise is None and actor["projected_gravity"].noise is None
  )
  assert (actor["joint_pos"].noise.n_min, actor["joint_pos"].noise.n_max) == (
    -0.01,
    0.01,
  )
  assert (actor["joint_vel"].noise.n_min, actor["joint_vel"].noise.n_max) == (-0.1, 0.1)
  assert out.observations["actor"].enable_corruption
  for c in (cfg, out):  # mjlab's G1 noise kept where the prior's is not asked for
    assert c.observations["critic"].terms["joint_vel"].noise == (
      cfg.observations["critic"].terms["joint_vel"].noise
    )
  assert cfg.observations["actor"].terms["joint_vel"].noise.n_max == 1.5
  with pytest.raises(ValueError, match="not in the env"):
    with_prior_noise(cfg, "student")


def test_a_students_prior_noise_is_on_its_student_group(tmp_path):
  """``distill --prior-noise``: the student task's ``student`` group takes the
  prior's noise (the teacher's keeps mjlab's); an mlp head refuses the flag before
  any world is built."""
  from mjlab.tasks.registry import load_env_cfg

  from focusnav.tasks.nav import STUDENT_ROUGH
  from focusnav.tasks.nav.env_cfgs import with_prior_noise
  from focusnav.workflows.distill import DistillConfig, run_distill

  cfg = load_env_cfg(STUDENT_ROUGH)
  out = with_prior_noise(cfg, "student").observations
  assert out["student"].terms["joint_vel"].noise.n_max == 0.1
  assert out["student"].terms["base_ang_vel"].noise is None
  assert out["teacher"].terms["joint_vel"].noise.n_max == 1.5
  bad = DistillConfig(
    env=cfg, teacher="pilot", head="mlp", prior_noise=True, log_root=str(tmp_path)
  )
  with pytest.raises(ValueError, match="--prior-noise needs a prior head"):
    run_distill(STUDENT_ROUGH, bad)
  assert not any(tmp_path.iterdir())


def test_a_resume_puts_every_env_back_on_its_terrain_level():
  """``restore_terrain_state``: the saved rows and columns (clamped to the grid),
  the origins of those tiles, one reset with the curriculum held (it would score
  the distance from a tile never walked on); with more envs than were saved, each
  takes a saved env's state."""
  from focusnav.learning.runner import restore_terrain_state, terrain_state

  origins = torch.arange(3 * 2 * 3, dtype=torch.float32).reshape(3, 2, 3)
  calls = []

  class Curriculum:
    def compute(self, env_ids=None):
      calls.append("curriculum")

  def make(n):
    terrain = SimpleNamespace(
      terrain_origins=origins,
      terrain_levels=torch.zeros(n, dtype=torch.long),
      terrain_types=torch.zeros(n, dtype=torch.long),
      env_origins=torch.zeros(n, 3),
    )
    base = SimpleNamespace(scene=SimpleNamespace(terrain=terrain))
    base.curriculum_manager = Curriculum()

    def reset():
      base.curriculum_manager.compute()
      calls.append("reset")

    base.reset = reset
    return SimpleNamespace(unwrapped=base), terrain

  saved = {"levels": torch.tensor([2, 1, 5]), "types": torch.tensor([1, 0, 1])}
  env, terrain = make(3)
  restore_terrain_state(env, saved)
  assert terrain.terrain_levels.tolist() == [2, 1, 2]  # row 5 clamped to the last
  assert torch.equal(terrain.env_origins, origins[[2, 1, 2], [1, 0, 1]])
  assert calls == ["reset"]  # the curriculum did not run in that reset
  env.unwrapped.curriculum_manager.compute()
  assert calls == ["reset", "curriculum"]  # and runs again afterwards
  assert torch.equal(terrain_state(env)["levels"], terrain.terrain_levels)

  env, terrain = make(8)
  restore_terrain_state(env, saved, generator=torch.Generator().manual_seed(0))
  pairs = set(
    zip(terrain.terrain_levels.tolist(), terrain.terrain_types.tolist(), strict=True)
  )
  assert pairs <= {(2, 1), (1, 0)}
