"""The pilot's space-time search against hand geometry (pure torch)."""

import math

import pytest
import torch

from focusnav.locomotion.search import (
  SearchCfg,
  reference_at,
  search,
  step_dt,
  swept_cells,
)
from focusnav.planning.feasibility import disk_offsets

M, CELL, HALF = 100, 0.1, 5.0


def _world(b=1, goal=(2.0, 0.0), blocked=None):
  c = (torch.arange(M) + 0.5) * CELL - HALF
  gx, gy = torch.meshgrid(c, c, indexing="ij")
  free = torch.ones(b, M, M, dtype=torch.bool)
  if blocked is not None:
    free &= ~blocked(gx, gy)
  field = ((gx - goal[0]) ** 2 + (gy - goal[1]) ** 2).sqrt()[None].repeat(b, 1, 1)
  field = torch.where(free, field, torch.full_like(field, math.inf))
  return free, field, gx, gy


def _times(cfg):
  dt = step_dt(cfg, CELL)
  k = int(math.ceil(cfg.horizon / dt))
  u = torch.arange(cfg.substeps + 1) / cfg.substeps
  return dt, k, (torch.arange(k)[:, None] + u) * dt  # [K, U]


def test_the_steps_reach_and_the_reference_is_interpolated_in_time():
  offs = disk_offsets(2)
  assert len(offs) == 21 and (offs.float().norm(dim=-1) <= 2.5).all()
  path = torch.tensor([[[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]]])
  ref = reference_at(path, 0.5, torch.tensor([0.25]), torch.tensor([0.0, 0.5, 5.0]))
  assert torch.allclose(ref[0], torch.tensor([[0.5, 0.0], [1.0, 1.0], [1.0, 2.0]]))


def test_open_field_goes_straight_at_the_planned_speed():
  cfg = SearchCfg(speed=0.5)
  free, field, _, _ = _world()
  dt, k, _ = _times(cfg)
  none = torch.zeros(k, 1, M, M, dtype=torch.bool)
  out = search(cfg, free, field, CELL, HALF, torch.tensor([[-2.0, 0.0]]),
               torch.tensor([[2.0, 0.0]]), 0.3, k, none)  # fmt: skip
  assert int(out["arrival"][0]) * dt == pytest.approx(3.7 / 0.5, abs=dt)
  p = out["path"][0]
  assert torch.allclose(p[0], torch.tensor([-2.0, 0.0]))
  assert p[:, 1].abs().max() <= 0.1  # on the line
  assert (p[1:, 0] - p[:-1, 0] >= -1e-6).all()  # never back
  assert (p[1:] - p[:-1]).norm(dim=-1).max() <= 2.5 * CELL + 0.06


def test_a_wall_with_a_gap_is_passed_through_the_gap():
  cfg = SearchCfg(speed=0.5, horizon=16.0)
  free, field, gx, gy = _world(
    blocked=lambda x, y: (x.abs() < 0.3) & ~((y > 1.0) & (y < 1.6))
  )
  dt, k, _ = _times(cfg)
  none = torch.zeros(k, 1, M, M, dtype=torch.bool)
  out = search(cfg, free, field, CELL, HALF, torch.tensor([[-2.0, 0.0]]),
               torch.tensor([[2.0, 0.0]]), 0.3, k, none)  # fmt: skip
  bent = 2 * math.hypot(2.0, 1.0) - 0.3
  assert int(out["arrival"][0]) * dt == pytest.approx(bent / 0.5, rel=0.12)
  p = out["path"][0]
  crossing = p[(p[:, 0].abs() < 0.3)]
  assert len(crossing) and ((crossing[:, 1] > 0.95) & (crossing[:, 1] < 1.65)).all()


def test_a_crossing_obstacle_is_never_touched_and_costs_time():
  """Env 0: nothing moves; env 1: a person crossing the line at x = 0 along +y at
  1 m/s, there when the free run would be. The plan keeps robot_radius + its radius
  from the person at every plan step."""
  cfg = SearchCfg(speed=0.5, horizon=12.0)
  free, field, _, _ = _world(b=2)
  dt, k, t = _times(cfg)
  t_c = 3.7 / 0.5 / 2  # the free run is at x = 0 then
  person = torch.stack([torch.zeros_like(t), -t_c + t], dim=-1)  # [K, U, 2]
  centres = torch.stack([torch.full_like(person, 1e3), person])[:, None]
  radius = torch.tensor([[0.25], [0.25]])
  swept = swept_cells(cfg, centres, radius, M, CELL, HALF)
  out = search(cfg, free, field, CELL, HALF, torch.tensor([[-2.0, 0.0]] * 2),
               torch.tensor([[2.0, 0.0]] * 2), 0.3, k, swept)  # fmt: skip
  a = out["arrival"]
  assert int(a[0]) <= k and int(a[1]) <= k and int(a[1]) > int(a[0])
  p = out["path"][1]
  at = person[:, 0]  # the person at each plan step's start
  gap = (p[1 : k + 1] - at).norm(dim=-1) - 0.25 - cfg.robot_radius
  assert gap.min() > 0.0
  assert bool(out["found"].all())


def test_the_fan_follows_the_searchs_plan_round_a_person_in_the_way():
  """A person stands 1 m ahead on the line to the goal (the path is not clear): with
  a plan that goes round it on the left, the command goes left; without one, the
  layer plans as before."""
  from focusnav.locomotion.pilot import PilotCfg, plan_command
  from focusnav.planning.geodesic import geodesic_distance

  cfg = PilotCfg()
  goal = torch.tensor([[3.0, 0.0]])
  cell = torch.tensor([[int((3.0 + HALF) / CELL), int(HALF / CELL)]])
  field = geodesic_distance(torch.zeros(1, M, M, dtype=torch.bool), cell, CELL)
  t = torch.arange(1, 21) * cfg.rollout_dt
  person = torch.tensor([1.0, 0.0]).expand(20, 2)[None, None]
  plan = torch.stack([0.5 * t, (0.6 * t).clamp(max=0.8)], dim=-1)[None]  # left
  args = (cfg, torch.zeros(1, 2), torch.zeros(1), goal, field, HALF, CELL, person,
          torch.tensor([[0.25]]), torch.tensor([8.0]), torch.tensor([[0.3, 0.0, 0.0]]),
          0.02)  # fmt: skip
  yes = torch.tensor([True])
  left = plan_command(*args, reference=plan, use_reference=yes)
  right = plan_command(
    *args, reference=plan * torch.tensor([1.0, -1.0]), use_reference=yes
  )
  # One step of the rate-limited command: it turns or steps towards the plan's side.
  assert left[0, 2] > 0 > right[0, 2] or left[0, 1] > 0 > right[0, 1]
  off = plan_command(*args, reference=plan, use_reference=torch.tensor([False]))
  assert torch.allclose(off, plan_command(*args))


def test_the_search_keeps_the_extra_clearance_but_near_the_robot_and_the_goal():
  from focusnav.locomotion.search import free_cells

  cfg = SearchCfg(extra_clearance=0.2, escape=0.3)
  m, cell, half = 20, 0.1, 1.0  # cell (i, j) centred at (-0.95 + 0.1 i, ...)
  blocked = torch.zeros(1, m, m, dtype=torch.bool)
  blocked[0, 10, 10] = True  # a pillar cell at (0.05, 0.05)
  far = torch.tensor([[-0.85, -0.85]])
  free = free_cells(cfg, blocked, far, far, cell, half)[0]
  # Unblocked cells within 2 cells (centre to centre) of the pillar are refused.
  for (i, j), want in {
    (10, 10): False,
    (12, 10): False,
    (11, 11): False,
    (12, 11): True,  # sqrt(5) = 2.24 cells: outside the disc of 2
    (13, 10): True,
    (10, 7): True,
  }.items():
    assert bool(free[i, j]) == want, (i, j)
  assert int((~free).sum()) == 13  # the disc of radius 2 cells: 13 cells
  # Beside the robot (within 0.3 m), the margin cells may be used, the pillar not.
  robot = torch.tensor([[0.05, 0.25]])  # cell (10, 12), two cells from the pillar
  near = free_cells(cfg, blocked, robot, far, cell, half)[0]
  assert near[10, 12] and near[11, 11] and not near[10, 10]
  assert int((~near).sum()) < 13


def test_the_lead_in_follows_the_robots_velocity_by_hand():
  from focusnav.locomotion.search import lead_in

  pos = torch.tensor([[1.0, -2.0], [0.0, 0.0]])
  vel = torch.tensor([[0.5, 0.0], [0.0, -0.3]])
  out = lead_in(pos, vel, 0.31, 2)
  assert out.shape == (2, 3, 2)
  want = [[1.0, -2.0, 1.155, -2.0, 1.31, -2.0], [0.0, 0.0, 0.0, -0.093, 0.0, -0.186]]
  assert out.flatten(1).tolist()[0] == pytest.approx(want[0])
  assert out.flatten(1).tolist()[1] == pytest.approx(want[1])
  with pytest.raises(ValueError, match="lead_steps"):
    SearchCfg(lead_steps=-1)
