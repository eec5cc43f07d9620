"""Kickstarted PPO: the schedule by hand, the warm start's regression, the
kickstarting term inside PPO's update, resume, and the ``train`` wiring."""

import copy

import pytest
import torch
from rsl_rl.models import MLPModel
from rsl_rl.storage import RolloutStorage
from tensordict import TensorDict

from focusnav.learning.kickstart import (
  KICKSTART_KEY,
  KickstartCfg,
  KickstartPPO,
  kickstart_distance,
  kickstart_phase,
  kickstart_weight,
  warm_start_beta,
)

B, T, D, A = 16, 8, 6, 3


class LinearTeacher(torch.nn.Module):
  """A teacher whose action is a fixed function of the observation; counts calls
  and remembers what it was told was executed."""

  def __init__(self) -> None:
    super().__init__()
    g = torch.Generator().manual_seed(7)
    self.w = torch.randn(D, A, generator=g) * 0.5
    self.calls = 0
    self.told: list[torch.Tensor] = []
    self.resets = 0

  def forward(self, obs):
    self.calls += 1
    return torch.tanh(obs["actor"] @ self.w)

  def executed(self, actions):
    self.told.append(actions.clone())

  def reset(self, dones):
    self.resets += 1


def make_alg(cfg: KickstartCfg, seed: int = 0) -> KickstartPPO:
  torch.manual_seed(seed)
  obs = TensorDict(
    {"actor": torch.zeros(B, D), KICKSTART_KEY: torch.zeros(B, A)}, batch_size=[B]
  )
  groups = {"actor": ["actor"], "critic": ["actor"]}
  actor = MLPModel(
    obs,
    groups,
    "actor",
    A,
    hidden_dims=(32, 32),
    distribution_cfg={"class_name": "GaussianDistribution", "init_std": 0.2},
  )
  critic = MLPModel(obs, groups, "critic", 1, hidden_dims=(32, 32))
  storage = RolloutStorage("rl", B, T, obs, [A])
  alg = KickstartPPO(
    actor,
    critic,
    storage,
    num_learning_epochs=2,
    num_mini_batches=2,
    learning_rate=1e-3,
    kickstart=cfg,
  )
  alg.use_teacher(LinearTeacher())
  return alg


def rollout(
  alg: KickstartPPO, gen: torch.Generator, done: bool = False
) -> list[torch.Tensor]:
  """One roll-out of random observations, rewarded obs[:, 0] (every step ends an
  episode if ``done``: the return is then the reward); returns the executed
  actions."""
  executed = []
  with torch.inference_mode():
    for _ in range(T):
      obs = TensorDict({"actor": torch.randn(B, D, generator=gen)}, batch_size=[B])
      executed.append(alg.act(obs))
      reward = obs["actor"][:, 0].clone()  # a return the critic can learn
      alg.process_env_step(obs, reward, torch.full((B,), float(done)), {})
    alg.compute_returns(
      TensorDict({"actor": torch.randn(B, D, generator=gen)}, batch_size=[B])
    )
  return executed


def distance_on(alg: KickstartPPO, batch: TensorDict) -> float:
  with torch.no_grad():
    return float(kickstart_distance(alg.actor(batch), alg.teacher(batch)))


def test_schedule_by_hand():
  cfg = KickstartCfg(
    warm_start_iterations=3,
    critic_iterations=2,
    weight=0.5,
    decay_iterations=4,
    warm_start_beta=(1.0, 0.0),
  )
  phases = [kickstart_phase(i, cfg) for i in range(7)]
  assert phases == ["warm_start"] * 3 + ["critic"] * 2 + ["ppo"] * 2
  assert [warm_start_beta(i, cfg) for i in range(4)] == [1.0, 0.5, 0.0, 0.0]
  held = KickstartCfg(
    warm_start_iterations=5, warm_start_beta=(0.8, 0.2), warm_start_beta_iterations=3
  )
  betas = [warm_start_beta(i, held) for i in range(6)]
  assert betas == pytest.approx([0.8, 0.5, 0.2, 0.2, 0.2, 0.0])  # held, then PPO
  weights = [kickstart_weight(i, cfg) for i in range(12)]
  # 0 before PPO; 0.5 (1 - k/4) for the k-th PPO update; exactly 0 from k = 4 on.
  assert weights == [0.0] * 5 + [0.5, 0.375, 0.25, 0.125] + [0.0] * 3
  assert kickstart_weight(10**6, cfg) == 0.0


def test_bad_schedules_are_refused():
  with pytest.raises(ValueError, match="warm_start_iterations"):
    KickstartCfg(warm_start_iterations=-1)
  with pytest.raises(ValueError, match="warm_start_beta"):
    KickstartCfg(warm_start_beta=(1.5, 0.0))
  with pytest.raises(ValueError, match="replay_iterations"):
    KickstartCfg(replay_iterations=0)


def test_distance_by_hand():
  mean = torch.tensor([[0.0, 1.0], [2.0, 0.0]])
  teacher = torch.tensor([[1.0, 1.0], [0.0, 0.0]])
  assert float(kickstart_distance(mean, teacher)) == pytest.approx((1 + 0 + 4 + 0) / 4)


def test_warm_start_lowers_the_distance_to_the_teacher_on_a_fixed_batch():
  alg = make_alg(KickstartCfg(warm_start_iterations=8, critic_iterations=0))
  gen = torch.Generator().manual_seed(1)
  fixed = TensorDict({"actor": torch.randn(256, D, generator=gen)}, batch_size=[256])
  before = distance_on(alg, fixed)
  for _ in range(8):
    rollout(alg, gen)
    losses = alg.update()
    assert "warm_start_bc" in losses and "value" in losses
    assert losses["kickstart_weight"] == 0.0
  after = distance_on(alg, fixed)
  assert after < 0.3 * before, (before, after)


def test_warm_start_mixes_by_beta_and_tells_the_teacher():
  alg = make_alg(KickstartCfg(warm_start_iterations=2, warm_start_beta=(1.0, 0.0)))
  gen = torch.Generator().manual_seed(2)
  executed = rollout(alg, gen)  # beta = 1: every env executes the teacher's action
  teacher = alg.teacher
  stored = alg.storage.observations[KICKSTART_KEY]
  for t in range(T):
    assert torch.equal(executed[t], stored[t])
    assert torch.equal(teacher.told[t], executed[t])
  alg.update()
  executed = rollout(alg, gen)  # beta = 0: the actor's mean, not a sample
  means = alg.storage.distribution_params[0]
  for t in range(T):
    assert torch.equal(executed[t], means[t])
  assert teacher.resets == 2 * T


def test_kickstart_term_pulls_ppo_towards_the_teacher_then_the_teacher_stops():
  cfg = KickstartCfg(
    warm_start_iterations=0, critic_iterations=0, weight=50.0, decay_iterations=6
  )
  alg = make_alg(cfg)
  plain = make_alg(
    KickstartCfg(warm_start_iterations=0, critic_iterations=0, weight=0.0)
  )
  gen = torch.Generator().manual_seed(3)
  fixed = TensorDict({"actor": torch.randn(256, D, generator=gen)}, batch_size=[256])
  before = distance_on(alg, fixed)
  assert distance_on(plain, fixed) == before  # the same initial actor
  for _ in range(5):
    state = gen.get_state()
    rollout(alg, gen)
    losses = alg.update()
    assert losses["kickstart"] > 0.0 and "surrogate" in losses
    gen.set_state(state)
    rollout(plain, gen)
    assert "kickstart" not in plain.update()
  kicked, ppo_only = distance_on(alg, fixed), distance_on(plain, fixed)
  assert kicked < 0.8 * before and kicked < 0.8 * ppo_only, (before, kicked, ppo_only)
  rollout(alg, gen)
  assert alg.update()["kickstart_weight"] == pytest.approx(50.0 / 6)
  calls = alg.teacher.calls
  rollout(alg, gen)  # weight 0 from here: plain PPO, the teacher is not run
  losses = alg.update()
  assert losses["kickstart_weight"] == 0.0 and "kickstart" not in losses
  assert alg.teacher.calls == calls
  assert not alg.storage.observations[KICKSTART_KEY].any()


def test_ppo_starts_at_its_own_learning_rate():
  cfg = KickstartCfg(
    warm_start_iterations=1, critic_iterations=1, ppo_learning_rate=2e-5
  )
  alg = make_alg(cfg)
  alg.schedule = "fixed"  # no adaptive change: the rate PPO was given stays
  gen = torch.Generator().manual_seed(6)
  rates = []
  for _ in range(3):
    rollout(alg, gen)
    alg.update()
    rates.append(alg.optimizer.param_groups[0]["lr"])
  assert rates == [1e-3, 1e-3, 2e-5]  # warm start and critic leave PPO's rate alone


def test_critic_warm_up_fits_the_critic_and_leaves_the_actor_alone():
  alg = make_alg(KickstartCfg(warm_start_iterations=0, critic_iterations=20))
  gen = torch.Generator().manual_seed(4)
  fixed = TensorDict({"actor": torch.randn(256, D, generator=gen)}, batch_size=[256])

  def value_error() -> float:
    with torch.no_grad():
      return float((alg.critic(fixed).squeeze(-1) - fixed["actor"][:, 0]).pow(2).mean())

  actor = copy.deepcopy(alg.actor.state_dict())
  before = value_error()
  for _ in range(20):
    rollout(alg, gen, done=True)  # return = reward = obs[:, 0]
    losses = alg.update()
    assert set(losses) == {"value", "kickstart_weight", "warm_start_beta"}
  for k, v in alg.actor.state_dict().items():
    assert torch.equal(v, actor[k]), k
  assert value_error() < 0.5 * before, (before, value_error())


def test_a_resumed_run_continues_the_schedule_and_the_draws():
  cfg = KickstartCfg(
    warm_start_iterations=4,
    critic_iterations=1,
    weight=1.0,
    decay_iterations=4,
    warm_start_beta=(0.9, 0.1),
  )
  straight = make_alg(cfg)
  gen = torch.Generator().manual_seed(5)
  for _ in range(2):
    rollout(straight, gen)
    straight.update()
  saved = copy.deepcopy(straight.save())
  gen_state = gen.get_state()
  resumed = make_alg(cfg, seed=99)  # other initial weights, loaded over
  resumed.load(saved, None, True)
  assert resumed.iteration == straight.iteration == 2
  assert resumed.beta == straight.beta == pytest.approx(0.9 - 0.8 * 2 / 3)
  gen_resumed = torch.Generator().manual_seed(0)
  gen_resumed.set_state(gen_state)
  for i in range(4):  # the rest of the warm start, the critic, and PPO
    a = rollout(straight, gen)
    b = rollout(resumed, gen_resumed)
    if i == 0:  # the same actor on the same states, the same mixing draws
      for x, y in zip(a, b, strict=True):
        assert torch.equal(x, y)
    if straight.phase == "warm_start":  # then the same envs pick the pilot
      picked_a = (torch.stack(a) == straight.storage.observations[KICKSTART_KEY]).all(
        -1
      )
      picked_b = (torch.stack(b) == resumed.storage.observations[KICKSTART_KEY]).all(-1)
      assert torch.equal(picked_a, picked_b) and 0 < int(picked_a.sum()) < T * B
    la, lb = straight.update(), resumed.update()
    assert la["kickstart_weight"] == lb["kickstart_weight"]
    assert la["warm_start_beta"] == lb["warm_start_beta"]
  assert straight.iteration == resumed.iteration == 6
  assert straight.weight == resumed.weight == pytest.approx(0.75)


@pytest.mark.slow
def test_train_with_the_pilot_runs_every_phase_and_resumes_without_the_flag(tmp_path):
  from mjlab.tasks.registry import load_env_cfg, load_rl_cfg

  from focusnav.learning.checkpoint import checkpoints_in
  from focusnav.tasks.nav import ORACLE_FLAT
  from focusnav.workflows.train import (
    TrainConfig,
    agent_dict,
    run_train,
    saved_kickstart,
  )

  env = load_env_cfg(ORACLE_FLAT)
  env.scene.num_envs = 2
  env.scene.terrain.terrain_generator.num_rows = 1
  env.scene.terrain.max_init_terrain_level = 0
  env.sim.backend = "mujoco-c"
  kick = KickstartCfg(warm_start_iterations=1, critic_iterations=1, decay_iterations=5)
  cfg = TrainConfig(
    env=env,
    agent=load_rl_cfg(ORACLE_FLAT),
    log_root=str(tmp_path),
    smoke=True,
    kickstart="pilot",
    kick=kick,
  )
  run_dir = run_train(ORACLE_FLAT, cfg)
  last = checkpoints_in(run_dir)[-1]
  data = torch.load(last, weights_only=False)
  assert data["kickstart"]["iteration"] == 3  # warm start, critic, one PPO update
  std = data["actor_state_dict"]["distribution.std_param"]
  assert torch.allclose(std, torch.full_like(std, kick.init_std), atol=0.05)
  saved = saved_kickstart(last)
  assert saved is not None and saved.decay_iterations == 5
  resumed = TrainConfig(
    env=env,
    agent=load_rl_cfg(ORACLE_FLAT),
    log_root=str(tmp_path),
    smoke=True,
    resume=str(last),
  )
  resumed.agent.max_iterations = 1
  resumed.reset_learning_rate = True  # not the checkpoint's rate: this one, kept
  resumed.agent.algorithm.learning_rate = 3.5e-5
  resumed.agent.algorithm.schedule = "fixed"
  new_dir = run_train(ORACLE_FLAT, resumed)
  again = torch.load(checkpoints_in(new_dir)[-1], weights_only=False)
  assert again["kickstart"]["iteration"] == 4
  assert again["optimizer_state_dict"]["param_groups"][0]["lr"] == 3.5e-5
  with pytest.raises(ValueError, match="unknown --kickstart 'oracle'"):
    agent_dict(TrainConfig(env=env, agent=load_rl_cfg(ORACLE_FLAT), kickstart="oracle"))
