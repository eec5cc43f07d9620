"""Gallant's task shaping and the exploration bias's decay, by hand on two-env
batches (``focusnav.tasks.nav.mdp.shaping``, ``...bias_decay``)."""

import math
from types import SimpleNamespace

import pytest
import torch

from focusnav.tasks.nav.mdp.bias_decay import (
  VelocityBiasDecay,
  bias_scale,
  running_mean,
)
from focusnav.tasks.nav.mdp.shaping import (
  no_moving,
  reaching_target_reward,
  stall_penalty,
  velocity_direction_reward,
)


def test_velocity_direction_is_the_cosine_above_the_speed_floor():
  """Env 0 walks at 0.5 m/s, 60 degrees off the goal's direction: cos 60 = 0.5.
  Env 1 walks straight away at 0.1 m/s, under the 0.2 m/s floor: -0.1 / 0.2."""
  v = torch.tensor(
    [[0.5 * math.cos(math.pi / 3), 0.5 * math.sin(math.pi / 3)], [-0.1, 0.0]]
  )
  to_goal = torch.tensor([[3.0, 0.0], [2.0, 0.0]])
  r = velocity_direction_reward(v, to_goal, success_radius=0.3, speed_floor=0.2)
  torch.testing.assert_close(r, torch.tensor([0.5, -0.5]))


def test_velocity_direction_is_its_maximum_inside_the_success_radius():
  """At the goal (0.1 m away, under epsilon = 0.3 m) the direction is undefined: 1,
  whatever the velocity; a robot standing still 2 m away earns 0."""
  v = torch.tensor([[0.0, -0.4], [0.0, 0.0]])
  to_goal = torch.tensor([[0.1, 0.0], [0.0, 2.0]])
  r = velocity_direction_reward(v, to_goal, success_radius=0.3)
  torch.testing.assert_close(r, torch.tensor([1.0, 0.0]))


def test_reaching_target_pays_within_0_2_m_in_the_last_2_s():
  """Budget 10 s. Env 0: 0.15 m away at t = 8.5 s: 1. Env 1: 0.15 m away at
  t = 7.5 s (before the window): 0. Then both at t = 9 s, env 1 at 0.25 m: 1, 0."""
  t_max = torch.tensor([10.0, 10.0])
  d = torch.tensor([0.15, 0.15])
  r = reaching_target_reward(d, torch.tensor([8.5, 7.5]), t_max)
  assert r.tolist() == [1.0, 0.0]
  r = reaching_target_reward(
    torch.tensor([0.15, 0.25]), torch.tensor([9.0, 9.0]), t_max
  )
  assert r.tolist() == [1.0, 0.0]


def test_stall_penalty_outside_0_4_to_0_8_m_per_s_until_the_goal():
  """0.3 m/s far from the goal: 1; 0.6 m/s: 0; 0.9 m/s: 1; 0 m/s at the goal: 0."""
  speed = torch.tensor([0.3, 0.6, 0.9, 0.0])
  d = torch.tensor([2.0, 2.0, 2.0, 0.1])
  assert stall_penalty(speed, d, success_radius=0.3).tolist() == [1.0, 0.0, 1.0, 0.0]


def test_no_moving_ends_after_4_s_within_1_m_of_the_start_unless_arrived():
  """At 4.02 s: env 0 moved 0.5 m (ends), env 1 1.2 m (goes on); at 3.9 s nothing
  ends; an env that reached its goal never ends for it."""
  disp = torch.tensor([0.5, 1.2])
  reached = torch.tensor([False, False])
  assert no_moving(disp, torch.tensor([4.02, 4.02]), reached).tolist() == [True, False]
  assert no_moving(disp, torch.tensor([3.9, 3.9]), reached).tolist() == [False, False]
  assert not no_moving(disp, torch.tensor([5.0, 5.0]), torch.tensor([True, True])).any()


def test_running_mean_does_not_depend_on_batching():
  a = running_mean(running_mean(0.0, 4.0, 3, 10.0), 4.0, 2, 10.0)
  b = running_mean(0.0, 4.0, 5, 10.0)
  assert a == pytest.approx(b) == pytest.approx(4.0 * (1 - 0.9**5))


def test_bias_scale_falls_linearly_to_zero():
  assert [bias_scale(s, 100) for s in (0, 25, 100, 400)] == [1.0, 0.75, 0.0, 0.0]


class _Rewards:
  def __init__(self, n: int):
    self.cfgs = {
      "velocity_direction": SimpleNamespace(weight=2.0),
      "task": SimpleNamespace(weight=10.0),
    }
    self._episode_sums = {"task": torch.zeros(n)}

  def get_term_cfg(self, name):
    return self.cfgs[name]


def _decay(env):
  cfg = SimpleNamespace(
    params={"task_max": 1.0, "threshold": 0.5, "decay_steps": 100, "horizon": 4.0}
  )
  return VelocityBiasDecay(cfg, env)


def test_bias_decays_once_the_task_return_reaches_half_its_maximum_and_resumes():
  """Eq. 2 x weight 10 pays at most 10 an episode: the decay starts once the running
  mean of finished episodes reaches 5, then the bias weight 2.0 falls to 0 over 100
  env steps. A second term loaded from the first's state_dict (a resumed run)
  continues from the same weight."""
  env = SimpleNamespace(common_step_counter=0, reward_manager=_Rewards(2))
  term = _decay(env)
  ids = torch.tensor([0, 1])
  term(env, ids)  # construction reset: not counted
  assert (
    term.episodes == 0 and env.reward_manager.cfgs["velocity_direction"].weight == 2.0
  )
  env.common_step_counter = 50
  env.reward_manager._episode_sums["task"][:] = torch.tensor([2.0, 4.0])
  term(env, ids)  # mean 3 over 2 episodes: 3 * (1 - 0.75^2) < 5
  assert term.mean_task == pytest.approx(3.0 * (1 - 0.75**2)) and term.scale == 1.0
  env.common_step_counter = 60
  env.reward_manager._episode_sums["task"][:] = torch.tensor([9.0, 9.0])
  for _ in range(3):
    term(env, ids)  # running mean crosses 5: started
  assert term.mean_task >= 5.0 and term.decaying
  env.common_step_counter = 85  # 25 steps later
  term(env, ids[:0])
  assert term.scale == pytest.approx(0.75, abs=1e-6)
  assert env.reward_manager.cfgs["velocity_direction"].weight == pytest.approx(
    1.5, abs=1e-5
  )

  resumed_env = SimpleNamespace(common_step_counter=85, reward_manager=_Rewards(2))
  resumed = _decay(resumed_env)
  resumed.load_state_dict(term.state_dict())
  assert resumed_env.reward_manager.cfgs["velocity_direction"].weight == pytest.approx(
    1.5, abs=1e-5
  )
  resumed_env.common_step_counter = 160  # 75 more steps: fully decayed
  resumed(resumed_env, ids[:0])
  assert (
    resumed.scale == 0.0
    and resumed_env.reward_manager.cfgs["velocity_direction"].weight == 0.0
  )
  with pytest.raises(ValueError, match="corrupt"):
    resumed.load_state_dict({"mean_task": float("nan"), "episodes": 1, "progress": 0})


def test_the_shaping_is_wired_into_training_and_not_into_evaluation():
  """The oracle's training task pays Gallant's shaping at its weights, has no
  survival term, ends a stalled episode, and decays the bias; its evaluation twin
  and the student's task (distillation) do not end stalled episodes."""
  from focusnav.tasks.nav.env_cfgs import (
    FALL_WEIGHT,
    GALLANT_WEIGHTS,
    NO_MOVING,
    oracle_env_cfg,
    student_env_cfg,
  )

  train = oracle_env_cfg("flat", num_rows=1)
  for name, weight in GALLANT_WEIGHTS.items():
    assert train.rewards[name].weight == weight
  assert train.rewards["fall"].weight == FALL_WEIGHT
  assert train.rewards["fall"].params["exclude"] == (NO_MOVING,)
  assert "alive" not in train.rewards and "termination" not in train.rewards
  assert NO_MOVING in train.terminations and "velocity_bias" in train.curriculum
  assert NO_MOVING not in oracle_env_cfg("flat", num_rows=1, play=True).terminations
  assert NO_MOVING not in student_env_cfg("flat", num_rows=1).terminations
