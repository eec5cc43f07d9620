"""The pilot's space-time layer against hand computations and scripted crossings."""

import math

import pytest
import torch

from focusnav.locomotion.spacetime import (
  SpaceTimeCfg,
  arc_lengths,
  descend_path,
  obstacle_cost,
  offset_paths,
  plan_reference,
  points_at,
  timings,
)


def euclid_to(goal):
  """A distance field without obstacles: the straight-line distance to ``goal``."""
  return lambda p: (p - goal[:, None]).norm(dim=-1)


def never_blocked(p):
  return torch.zeros(p.shape[:-1], dtype=torch.bool)


def test_descend_path_walks_straight_down_an_open_field_and_stops_at_the_goal():
  goal = torch.tensor([[1.0, 0.0]])
  path = descend_path(euclid_to(goal), torch.zeros(1, 2), goal, 0.2, 8)
  assert path.shape == (1, 9, 2)
  # 0.2 m steps along x (the ring's point at angle 0 is exactly on the line)...
  expect_x = torch.tensor([0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.0, 1.0, 1.0])
  torch.testing.assert_close(path[0, :, 0], expect_x, atol=1e-5, rtol=0)
  torch.testing.assert_close(path[0, :, 1], torch.zeros(9), atol=1e-5, rtol=0)


def test_descend_path_goes_round_a_wall_of_the_field():
  # A wall at x = 0.5 for |y| < 0.45 (inf), the field the true geodesic round it
  # (via the wall's upper end at (0.5, 0.45)).
  goal = torch.tensor([[1.0, 0.0]])
  corner = torch.tensor([0.5, 0.45])

  def field(p):
    direct = (p - goal[:, None]).norm(dim=-1)
    via = (p - corner).norm(dim=-1) + (corner - goal[0]).norm()
    left = p[..., 0] < 0.5
    blocked = ((p[..., 0] - 0.5).abs() < 0.05) & (p[..., 1].abs() < 0.45)
    value = torch.where(left & (p[..., 1] < 0.45), via, direct)
    return torch.where(blocked, torch.full_like(value, math.inf), value)

  path = descend_path(field, torch.zeros(1, 2), goal, 0.1, 40)
  assert torch.isfinite(field(path)).all()
  assert (path[0, -1] - goal[0]).norm() < 1e-5
  # it passed above the wall's end
  crossing = path[0][(path[0, :, 0] - 0.5).abs() < 0.06]
  assert (crossing[:, 1] >= 0.44).all()


def test_offset_paths_ramp_the_shift_in_and_out():
  path = torch.stack([torch.linspace(0, 2.0, 11), torch.zeros(11)], dim=-1)[None]
  out = offset_paths(path, torch.tensor([0.4, -0.4]), 0.8, torch.zeros(1))
  s = torch.linspace(0, 2.0, 11)
  scale = torch.minimum(s / 0.8, (2.0 - s) / 0.8).clamp(0, 1)
  torch.testing.assert_close(out[0, 0, :, 1], 0.4 * scale)
  torch.testing.assert_close(out[0, 1, :, 1], -0.4 * scale)
  torch.testing.assert_close(out[0, 0, :, 0], s)


def test_offset_paths_of_a_path_that_stands_still_shift_across_the_heading():
  path = torch.zeros(1, 5, 2)
  out = offset_paths(path, torch.tensor([0.4]), 0.8, torch.tensor([math.pi / 2]))
  # length 0: the ramp keeps it on the path
  torch.testing.assert_close(out[0, 0], torch.zeros(5, 2))


def test_timings_accelerate_at_the_bound_and_wait_then_go():
  cfg = SpaceTimeCfg(
    horizon=1.0, dt=0.2, speeds=(0.0, 0.5), waits=(0.4,), top_speed=0.6, accel=1.0
  )
  s = timings(cfg, torch.tensor([0.2]))[0]  # [S=3, T=5]
  # stop: v 0.2 -> 0 at 1 m/s^2: 0.02 m in the first 0.2 s, then still
  torch.testing.assert_close(s[0], torch.full((5,), 0.02), atol=1e-6, rtol=0)
  # 0.5 m/s from 0.2: v = 0.4, 0.5, 0.5, ...: s = 0.06, 0.15, 0.25, 0.35, 0.45
  torch.testing.assert_close(
    s[1], torch.tensor([0.06, 0.15, 0.25, 0.35, 0.45]), atol=1e-6, rtol=0
  )
  # wait 0.4 s then 0.6: v = 0, 0, 0.2, 0.4, 0.6
  expect = torch.tensor([0.02, 0.02, 0.04, 0.10, 0.20])
  torch.testing.assert_close(s[2], expect, atol=1e-6, rtol=0)


def test_points_at_interpolates_by_arc_length_and_clamps_at_the_end():
  path = torch.tensor([[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]])[:, None]  # [1,1,3,2]
  assert arc_lengths(path)[0, 0].tolist() == [0.0, 1.0, 2.0]
  s = torch.tensor([[[0.25, 1.5, 5.0]]])  # [B=1, S=1, T=3]
  pts = points_at(path, s)[0, 0, 0]
  torch.testing.assert_close(pts, torch.tensor([[0.25, 0.0], [1.0, 0.5], [1.0, 1.0]]))


def test_obstacle_cost_by_hand():
  cfg = SpaceTimeCfg(
    horizon=0.4,
    dt=0.2,
    robot_radius=0.3,
    margin=0.1,
    margin_growth=0.0,
    contact_weight=10.0,
    margin_weight=100.0,
  )
  pts = torch.zeros(1, 1, 2, 2)  # robot standing at the origin
  # obstacle r 0.2: centre at 0.55 (gap 0.05 -> intrusion 0.05), then 0.45 (contact)
  obs = torch.tensor([[[[0.55, 0.0], [0.45, 0.0]]]])
  cost, contact = obstacle_cost(cfg, pts, obs, torch.tensor([[0.2]]))
  # margin: 100 x (0.05^2 e^-0.2 + 0.15^2 e^-0.4); first contact at t = 0.4: 10 e^-0.4
  margin = 100 * (0.05**2 * math.exp(-0.2) + 0.15**2 * math.exp(-0.4))
  assert cost.item() == pytest.approx(margin + 10 * math.exp(-0.4), abs=1e-5)
  assert bool(contact.item())


def _reference(obstacles, radius=0.25):
  goal = torch.tensor([[4.0, 0.0]])
  return plan_reference(
    SpaceTimeCfg(),
    euclid_to(goal),
    never_blocked,
    torch.zeros(1, 2),
    torch.zeros(1),
    goal,
    torch.tensor([0.65]),
    obstacles,
    torch.full((1, obstacles.shape[1]), radius),
    torch.zeros(1, dtype=torch.bool),
  )


def test_reference_without_obstacles_walks_the_path_at_the_top_speed():
  out = _reference(torch.zeros(1, 0, 20, 2))
  assert bool(out["nominal_clear"].item())
  assert out["offset"].item() == 0.0 and out["wait"].item() == 0.0
  torch.testing.assert_close(
    out["reference"][0, -1], torch.tensor([2.6, 0.0]), atol=1e-4, rtol=0
  )


def test_reference_lets_a_crossing_obstacle_pass_instead_of_meeting_it():
  # A person crossing x = 1.5 at 1 m/s, on the line exactly when the robot walking
  # on at 0.65 m/s would be there (t = 1.5 / 0.65 = 2.3 s).
  t = torch.arange(1, 21) * 0.2
  track = torch.stack([torch.full_like(t, 1.5), (t - 2.3) * 1.0], dim=-1)
  out = _reference(track[None, None])
  assert not bool(out["nominal_clear"].item())
  assert not bool(out["contact"].item())
  gap = (out["reference"][0] - track).norm(dim=-1) - 0.25 - 0.35
  assert gap.min() > 0.0


def test_reference_steps_aside_for_a_head_on_obstacle():
  # A box coming down the path at 0.8 m/s from 3.5 m: waiting does not help.
  t = torch.arange(1, 21) * 0.2
  track = torch.stack([3.5 - 0.8 * t, torch.zeros_like(t)], dim=-1)
  out = _reference(track[None, None])
  assert out["offset"].item() != 0.0
  assert not bool(out["contact"].item())


def test_the_pilot_refuses_a_space_time_step_other_than_its_roll_out_step():
  from focusnav.locomotion.pilot import PilotCfg

  with pytest.raises(ValueError, match="must equal rollout_dt"):
    PilotCfg(spacetime=SpaceTimeCfg(dt=0.1))
  assert PilotCfg(spacetime=None).spacetime is None
