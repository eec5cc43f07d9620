"""Paper equations and pure helpers against hand computations."""

import math

import pytest
import torch

from focusnav.obstacles.moving import triangle_wave
from focusnav.obstacles.trajectories import sample_segments
from focusnav.stability import K1_DEFAULT, roll_pitch_from_gravity, stability_metric
from focusnav.tasks.nav.mdp.commands import goal_in_yaw_frame, heading_error
from focusnav.tasks.nav.mdp.observations import elevation_and_traversability
from focusnav.tasks.nav.mdp.reachability import (
  non_traversable_along_line,
  project_goal_index,
  window_max_1d,
)
from focusnav.tasks.nav.mdp.rewards import orientation_reward, target_position_reward


def test_eq2_target_position_reward_hand_values():
  p = torch.tensor([[3.0, 4.0], [1.0, 0.0], [0.0, 0.0]])
  t = torch.tensor([9.0, 9.5, 5.0])
  t_max = torch.tensor([10.0, 10.0, 10.0])
  t_r = torch.tensor([2.0, 2.0, 2.0])
  r = target_position_reward(p, t, t_max, t_r)
  # 1/(1+25)/2, 1/(1+1)/2, outside the window -> 0
  assert r.tolist() == pytest.approx([1 / 52, 0.25, 0.0])


def test_eq2_window_integrates_to_at_most_one():
  dt = 0.02
  t = torch.arange(0, 10, dt) + dt
  r = target_position_reward(
    torch.zeros(len(t), 2), t, torch.full_like(t, 10.0), torch.full_like(t, 2.5)
  )
  assert float(r.sum() * dt) == pytest.approx(1.0, abs=dt)


def test_eq3_orientation_reward_hand_values():
  e = torch.tensor([0.5, 0.0, -1.0])
  w = torch.tensor([0.5, 1.0, 1.0])
  r = orientation_reward(e, w, delta_yaw=2.0)
  assert r.tolist() == pytest.approx([1.0, math.exp(-2.0), math.exp(-4.0)])


def test_eq3_is_at_its_maximum_inside_the_success_radius():
  e = torch.tensor([3.0, 3.0, 0.5])  # e_yaw flips near the goal
  w = torch.tensor([0.0, 0.0, 0.0])
  dist = torch.tensor([0.1, 0.5, 0.29])
  r = orientation_reward(e, w, 1.0, dist, success_radius=0.3)
  assert r.tolist() == pytest.approx([1.0, math.exp(-3.0), 1.0])


def test_gait_twist_walks_while_the_goal_is_far_and_stands_at_it():
  from focusnav.tasks.nav.mdp.gait_command import gait_twist

  c = torch.tensor(
    [
      [3.0, 4.0, 0.9, 10.0],  # 5 m in 10 s: 0.5 m/s
      [3.0, 4.0, 0.9, 2.0],  # 2.5 m/s asked: clipped to the top speed
      [0.5, 0.0, 0.0, 60.0],  # a generous budget still walks (0.1 m/s)
      [0.2, 0.1, 2.0, 5.0],  # inside the success radius: stand
      [0.2, 0.1, 2.0, 0.0],  # ... even with no time left
    ]
  )
  out = gait_twist(c, success_radius=0.3, max_speed=1.0)
  assert out[:, 0].tolist() == pytest.approx([0.5, 1.0, 0.1, 0.0, 0.0])
  assert out[:, 1:].abs().sum() == 0.0


def test_eq13_stability_metric_hand_values():
  tilt = math.radians(15.0)
  g = torch.tensor(
    [[0.0, 0.0, -1.0], [0.0, -math.sin(tilt), -math.cos(tilt)], [0.0, 0.0, -1.0]]
  )
  w = torch.tensor([[0.0, 0.0, 5.0], [0.0, 0.0, 0.0], [0.6, 0.8, 0.0]])
  s = stability_metric(g, w)
  # upright & only yaw rate -> 1; 15 deg roll -> 0.5; |w_xy| = 1 rad/s -> 0.5
  assert s.tolist() == pytest.approx([1.0, 0.5, 0.5], abs=1e-6)
  s2 = stability_metric(g[1:2], w[2:3], k1=2.0, k2=3.0)
  assert float(s2) == pytest.approx(1.0 / (1.0 + 2.0 * tilt**2 + 3.0 * 1.0))
  assert K1_DEFAULT == pytest.approx(1 / tilt**2)


def test_roll_pitch_from_gravity():
  a = 0.3
  g = torch.tensor(
    [[math.sin(a), 0.0, -math.cos(a)], [0.0, -math.sin(a), -math.cos(a)]]
  )
  rp = roll_pitch_from_gravity(g)
  assert rp.flatten().tolist() == pytest.approx([0.0, a, a, 0.0], abs=1e-6)


def test_goal_in_yaw_frame_and_heading_error():
  yaw = math.pi / 2
  quat = torch.tensor([[math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]])
  p = goal_in_yaw_frame(
    torch.tensor([[1.0, 3.0, 0.0]]), torch.tensor([[1.0, 1.0, 0.7]]), quat
  )
  assert p.flatten().tolist() == pytest.approx(
    [2.0, 0.0], abs=1e-6
  )  # goal straight ahead
  assert heading_error(
    torch.tensor([[1.0, 1.0], [-1.0, 0.0]])
  ).tolist() == pytest.approx([math.pi / 4, math.pi])


def test_window_max_and_reachability_projection():
  x = torch.tensor([[0.0, 5.0, 0.0, 0.0, 0.0]])
  assert window_max_1d(x, 1).tolist() == [[5.0, 5.0, 5.0, 0.0, 0.0]]
  # A pillar at samples 6..7 of a flat line; the goal sits at sample 7.
  ground = torch.zeros(1, 10)
  obstacle = torch.zeros(1, 10, dtype=torch.bool)
  obstacle[0, 6:8] = True
  bad = non_traversable_along_line(ground, obstacle, 0.5, 3, clearance_radius=1)
  assert bad[0].tolist() == [False] * 5 + [True] * 4 + [False]
  assert project_goal_index(bad, torch.tensor([7])).tolist() == [4]
  assert project_goal_index(bad, torch.tensor([9])).tolist() == [9]


def test_gap_is_non_traversable_along_line():
  ground = torch.zeros(1, 12)
  ground[0, 5:8] = -1.0  # a 3-sample trench, 1 m deep
  ground[0, 11] = float("nan")  # nothing under the last sample
  bad = non_traversable_along_line(
    ground, torch.zeros(1, 12, dtype=torch.bool), 0.5, 3, clearance_radius=0
  )
  assert bad[0].tolist() == [False] * 5 + [True] * 3 + [False] * 3 + [True]


def test_maps_from_ray_grid():
  top = torch.zeros(1, 8, 8)
  top[0, 5:, :] = 0.15  # a step at rows 5..7
  top[0, 0, 0] = float("nan")  # void
  top[0, 2, 3] = 1.8  # an obstacle top
  obstacle = torch.zeros(1, 8, 8, dtype=torch.bool)
  obstacle[0, 2, 3] = True
  top[0, 7, 6:] = -0.9  # a 2-cell trench, 1.05 m below the step
  ie, it = elevation_and_traversability(top, obstacle, torch.full((1, 1, 1), 0.8))
  assert float(ie[0, 1, 1]) == pytest.approx(-0.8)
  assert float(ie[0, 6, 5]) == pytest.approx(0.15 - 0.8)
  assert float(ie[0, 2, 3]) == pytest.approx(1.0)
  assert float(ie[0, 0, 0]) == -2.0  # void reads as the low clip
  assert float(it[0, 2, 3]) == 0.0 and float(it[0, 0, 0]) == 0.0
  assert it[0, 7, 6:].tolist() == [0.0, 0.0]  # the trench is a gap
  # The obstacle's top does not turn its neighbours into "gaps"; the step is walkable.
  assert float(it.sum()) == 64 - 4


def test_triangle_wave():
  s = torch.tensor([0.0, 0.25, 1.0, 1.5, 2.0, 2.75])
  assert triangle_wave(s).tolist() == pytest.approx([0.0, 0.25, 1.0, 0.5, 0.0, 0.75])


def test_obstacle_segments_stay_in_tile_and_cross_line():
  torch.manual_seed(0)
  k = 500
  robot = torch.zeros(k, 2)
  goal = torch.tensor([[4.0, 0.0]]).expand(k, 2)
  center = torch.tensor([[1.0, 0.5]]).expand(k, 2)
  a, b = sample_segments(robot, goal, center, 5.0, radius=0.3, cross_prob=1.0)
  for p in (a, b):
    assert ((p - center).abs() <= 5.0 - 0.3 + 1e-6).all()
  # With cross_prob = 1 the endpoints lie on opposite sides of (or on) the robot-goal line
  # for most segments (clipping to the tile may cut a few short).
  crosses = (a[:, 1] * b[:, 1] <= 0).float().mean()
  assert crosses > 0.9


def test_the_time_budget_of_protocol_v2_by_hand():
  """T_max = L_geo / v + |bearing| / omega + slack, rounded up to the step."""
  from focusnav.protocol import required_speed, time_budget

  t = time_budget(
    torch.tensor([2.0, 3.0, 1.0]),
    torch.tensor([0.0, -math.pi / 2, 3 * math.pi]),  # the last wraps to pi
    torch.tensor([0.5, 0.4, 0.6]),
    step_dt=0.02,
  )
  # 2 / 0.5 + 0 + 1 = 5; 3 / 0.4 + pi / 2 + 1 = 10.0708 -> 10.08; 1 / 0.6 + pi + 1.
  want = [5.0, 10.08, math.ceil((1 / 0.6 + math.pi + 1) / 0.02) * 0.02]
  assert t.tolist() == pytest.approx(want, abs=1e-5)
  assert (required_speed(torch.tensor([2.0, 3.0, 1.0]), t) <= 0.6).all()
