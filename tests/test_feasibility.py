"""The earliest contact-free arrival of a disc robot against hand geometry."""

import json
import math

import pytest
import torch

from focusnav.planning.feasibility import (
  FeasibilityCfg,
  Track,
  earliest_arrival,
  polygon_distance,
  polygon_of,
  track_centres,
)

HALF, CELL = 5.0, 0.1
M = int(2 * HALF / CELL)


def _grid():
  c = (torch.arange(M) + 0.5) * CELL - HALF
  return torch.meshgrid(c, c, indexing="ij")


def _box(hx, hy):
  return [[0.0, 0.0], [hx, 0], [hx, hy], [0, hy], [-hx, hy], [-hx, 0], [-hx, -hy],
          [0, -hy], [hx, -hy]]  # fmt: skip


def test_polygon_distance_and_tracks_by_hand():
  square = polygon_of(_box(1.0, 1.0))
  pts = torch.tensor([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.5, -0.5]])
  d = polygon_distance(pts, square)
  assert torch.allclose(d, torch.tensor([0.0, 1.0, math.sqrt(2.0), 0.0]), atol=1e-6)
  tr = Track((0.0, 0.0), (2.0, 0.0), speed=1.0, phase0=0.5, footprint=_box(0.1, 0.1))
  c = track_centres(tr, torch.tensor([0.0, 1.0, 2.0, 3.0]))
  # phase 0.5 -> 1 (the end) after 1 s, back to the start 2 s later
  assert torch.allclose(c[:, 0], torch.tensor([1.0, 2.0, 1.0, 0.0]), atol=1e-6)


def test_open_field_and_a_wall_with_a_gap_take_the_straight_and_the_bent_line():
  cfg = FeasibilityCfg(speed=0.7)
  free = torch.ones(M, M, dtype=torch.bool)
  t = earliest_arrival(cfg, free, CELL, HALF, (-2.0, 0.0), (2.0, 0.0), 0.3, 20.0)
  assert t == pytest.approx((4.0 - 0.3) / 0.7, rel=0.1)
  gx, gy = _grid()
  wall = (gx.abs() < 0.3) & ~((gy > 1.0) & (gy < 1.6))
  t = earliest_arrival(cfg, ~wall, CELL, HALF, (-2.0, 0.0), (2.0, 0.0), 0.3, 20.0)
  bent = 2 * math.hypot(2.0, 1.0) - 0.3  # through the gap's near corner (0, 1)
  assert t == pytest.approx(bent / 0.7, rel=0.1)
  # a closed wall: no arrival; a short budget: none either
  inf = earliest_arrival(cfg, ~(gx.abs() < 0.3), CELL, HALF, (-2, 0), (2, 0), 0.3, 20.0)
  assert inf == math.inf
  assert earliest_arrival(cfg, free, CELL, HALF, (-2, 0), (2, 0), 0.3, 4.0) == math.inf


def test_a_crossing_obstacle_in_a_corridor_makes_the_robot_wait_for_it():
  """A corridor |y| <= 0.3; a 0.2 m box crosses it at x = 0 along +y at 1 m/s, its
  centre at y = 0 at t_c = 2.9 s, when the free run would be there. A 0.3 m robot
  clears it once the box's centre is 0.4 m past the corridor's bottom edge
  (y = -0.3), at t_c + 0.1, from a point just before it (x = -0.4, y = -0.3)."""
  cfg = FeasibilityCfg(speed=0.7, robot_radius=0.3)
  gx, gy = _grid()
  corridor = gy.abs() <= 0.3
  free_run = earliest_arrival(cfg, corridor, CELL, HALF, (-2, 0), (2, 0), 0.3, 20.0)
  assert free_run == pytest.approx(3.7 / 0.7, rel=0.1)
  t_c = 2.9
  # segment y from -10 to 10 (length 20) at 1 m/s: y = -10 + 20 x phase
  tr = Track((0.0, -10.0), (0.0, 10.0), speed=1.0, phase0=(10.0 - t_c) / 20.0,
             footprint=_box(0.1, 0.1))  # fmt: skip
  t = earliest_arrival(cfg, corridor, CELL, HALF, (-2, 0), (2, 0), 0.3, 20.0, [tr])
  expected = t_c + 0.1 + (math.hypot(2.4, 0.3) - 0.3) / 0.7
  assert t == pytest.approx(expected, abs=0.45)
  assert t > free_run + 0.4
  # parked far away (speed 0 off the corridor): no effect
  away = Track((0.0, -4.0), (0.0, -4.0), 0.0, 0.0, _box(0.1, 0.1))
  t = earliest_arrival(cfg, corridor, CELL, HALF, (-2, 0), (2, 0), 0.3, 20.0, [away])
  assert t == free_run


def test_bad_settings_and_a_start_off_the_grid_are_refused():
  with pytest.raises(ValueError, match="speed"):
    FeasibilityCfg(speed=0.0)
  with pytest.raises(ValueError, match="off the grid"):
    earliest_arrival(
      FeasibilityCfg(), torch.ones(M, M, dtype=torch.bool), CELL, HALF, (6, 0),
      (0, 0), 0.3, 5.0,
    )  # fmt: skip
  with pytest.raises(ValueError, match="3 outline points"):
    polygon_of([[0.0, 0.0], [1.0, 0.0]])


def _scene(obstacles):
  import numpy as np

  from focusnav.deploy.scene import ObstacleTrack, SceneEpisode, SceneInfo

  tracks = [ObstacleTrack(**o) for o in obstacles]
  ep = SceneEpisode(episode=3, episode_seed=3, tile=[0, 0], tile_center=[10.0, 20.0, 0.0],
                    qpos=[8.0, 20.0, 0.8], qvel=[], goal=[12.0, 20.0, 0.0], t_max=9.0,
                    distance0=4.0, geodesic0=4.0, obstacles=tracks)  # fmt: skip
  info = SceneInfo(task="t", scenario="flat-dynamic", seed=0, control_dt=0.02,
                   success_radius=0.3, fall_angle=1.0, metric_cell=CELL, tile_half=HALF,
                   clearance=0.3, illegal_bodies=[], episodes=[ep])  # fmt: skip
  return info, ep, np.ones((M, M))


def test_a_scene_episode_becomes_a_disc_problem_in_the_tiles_frame():
  from focusnav.workflows.feasibility import bounds_of, episode_problem

  rim = [[0.0, 0.0]] + [[0.095 * x, 0.095 * y] for x, y in _box(1.0, 1.0)[1:]]
  moving = dict(body="a", start=[10.0, 15.0], end=[10.0, 25.0], speed=1.0, phase0=0.0,
                ground_z=0.0, footprint=rim)  # fmt: skip
  parked = {**moving, "body": "b", "ground_z": -20.0}
  info, ep, field = _scene([moving, parked])
  p = episode_problem(info, ep, field)
  assert p["start"] == (-2.0, 0.0) and p["goal"] == (2.0, 0.0) and p["t_max"] == 9.0
  assert len(p["tracks"]) == 1  # the parked one is left out
  tr = p["tracks"][0]
  assert tr.start == (0.0, -5.0) and tr.end == (0.0, 5.0)
  # the outline points sit 5 % inside the rim: the problem takes the rim
  assert max(abs(v) for pt in tr.footprint for v in pt) == pytest.approx(0.1)
  b = bounds_of(p, speeds=(0.7,), radii=(0.3,))
  assert b["static_v0.7"] == pytest.approx(3.7 / 0.7, rel=0.1)
  assert b["v0.7_r0.3"] >= b["static_v0.7"]
  ep.distance0 = 3.0
  with pytest.raises(ValueError, match="from the goal"):
    episode_problem(info, ep, field)


def test_the_summary_counts_scripted_outcomes_against_the_bounds():
  from focusnav.workflows.feasibility import summarise

  rows = [  # two finishable at v0.5, one not; all three at v0.7
    {"seed": 0, "episode": 0, "t_max": 8.0, "v0.5": 5.0, "v0.7": 4.0},
    {"seed": 0, "episode": 1, "t_max": 8.0, "v0.5": 7.9, "v0.7": 6.0},
    {"seed": 0, "episode": 2, "t_max": 8.0, "v0.5": math.inf, "v0.7": 7.0},
  ]
  rec = lambda e, s, f=0.0: {"t_max_s": 8.0, "success": s, "failed": f}  # noqa: E731
  outcomes = {("p_0", 0, 0): rec(0, 1.0), ("p_0", 0, 1): rec(1, 0.0),
              ("p_0", 0, 2): rec(2, 0.0, 1.0)}  # fmt: skip
  s = summarise(rows, ["v0.5", "v0.7"], outcomes)
  assert s["feasible"] == {"v0.5": pytest.approx(2 / 3), "v0.7": 1.0}
  p = s["policies"]["p_0"]
  assert p["success"] == pytest.approx(1 / 3)
  assert p["v0.5"] == {"success_where_feasible": 0.5, "time_outs": 1,
                       "time_outs_feasible": 1}  # fmt: skip
  assert p["v0.7"]["success_where_feasible"] == pytest.approx(1 / 3)
  outcomes[("p_0", 0, 0)]["t_max_s"] = 5.0
  with pytest.raises(ValueError, match="budgets differ"):
    summarise(rows, ["v0.5"], outcomes)


def test_records_are_read_and_bad_ones_refused_before_any_export(tmp_path):
  from focusnav.workflows.feasibility import (
    FeasibilityConfig,
    read_outcomes,
    run_feasibility,
  )

  rec = {"scenario": "flat-dynamic", "method": "pilot", "checkpoint": 0, "seed": 0,
         "episode": 4, "t_max_s": 8.0, "success": 1.0}  # fmt: skip
  good = tmp_path / "a.jsonl"
  good.write_text(json.dumps(rec) + "\n" + json.dumps({**rec, "scenario": "x"}) + "\n")
  assert list(read_outcomes(good, "flat-dynamic")) == [("pilot_0", 0, 4)]
  bad = tmp_path / "b.jsonl"
  bad.write_text("{not json\n")
  with pytest.raises(ValueError, match="b.jsonl:1: not JSON"):
    read_outcomes(bad, "flat-dynamic")
  with pytest.raises(FileNotFoundError, match="no file"):
    read_outcomes(tmp_path / "none.jsonl", "flat-dynamic")
  out = str(tmp_path / "out")
  with pytest.raises(ValueError, match="repeats the policies"):
    run_feasibility(FeasibilityConfig(records=(str(good), str(good)), out=out))
  with pytest.raises(ValueError, match="unknown scenario"):
    run_feasibility(FeasibilityConfig(scenario="moon", out=out))
