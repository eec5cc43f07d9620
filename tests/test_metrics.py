"""Episode metrics on scripted episodes with known answers: the robot is placed by
hand every step on the known scene (flat ground, one 0.4 m box pillar at (2, -1) m)."""

import math

import numpy as np
import pytest
import torch
from conftest import PILLAR_HALF, PILLAR_XY
from scipy.ndimage import binary_dilation
from test_planning import reference_distance

from focusnav.tasks.nav.env_cfgs import GOAL

pytestmark = pytest.mark.slow  # builds a simulated world


def zero_action(env):
  return torch.zeros(env.num_envs, env.action_manager.total_action_dim)


def place(env, xy, tilt: float = 0.0, velocity=(0.0,) * 6):
  """Every env's robot at spawn height over spawn + ``xy`` [m], tilted about its x
  axis by ``tilt`` [rad], moving at ``velocity`` (linear, angular; world frame)."""
  ids = torch.arange(env.num_envs)
  robot = env.scene["robot"]
  pose = robot.data.default_root_state[ids, :7].clone()
  pose[:, :2] = env.scene.env_origins[:, :2] + torch.tensor(xy)
  pose[:, 3:7] = torch.tensor([math.cos(tilt / 2), math.sin(tilt / 2), 0.0, 0.0])
  robot.write_root_link_pose_to_sim(pose, env_ids=ids)
  robot.write_root_link_velocity_to_sim(
    torch.tensor([velocity], dtype=torch.float32).repeat(len(ids), 1), env_ids=ids
  )


def episode(env, start, goal, path, tilt=0.0, finish="timeout", on_step=None):
  """Reset, put start and goal (spawn-relative [m]), walk the robot along ``path``
  (one placement per step, tilted by ``tilt``: a number, or one per step), then end
  by a time-out (or whatever ended it first). Returns env 0's logged episode."""
  tilts = tilt if isinstance(tilt, (list, tuple)) else [tilt] * len(path)
  ids = torch.arange(env.num_envs)
  env.reset()
  env.scene["obstacle_0"].park(ids)
  term = env.command_manager.get_term(GOAL)
  origin = env.scene.env_origins[:, :2]
  term.start_w[:, :2] = origin + torch.tensor(start)
  term.set_goal(ids, origin + torch.tensor(goal))
  n_log = len(term.episode_log)
  for k, xy in enumerate(path):
    place(env, xy, tilts[k])
    if on_step is not None:
      on_step(k)
    _, _, terminated, timed_out, _ = env.step(zero_action(env))
    if terminated[0] or timed_out[0]:
      break
  else:
    term.time_left[:] = 0.0
    if finish == "timeout":
      place(env, path[-1], tilts[-1])
    env.step(zero_action(env))
  return term.episode_log[n_log:][0]


def reference_geodesic(goal, points, clearance=0.3, cell=0.1, half=5.0):
  """Geodesic distance on the known scene's tile built by hand: the pillar's cells,
  dilated by the robot's clearance (scipy), Dijkstra (scipy); at a point: the nearest
  free cell's distance plus the straight line to it."""
  m = round(2 * half / cell)
  c = (np.arange(m) + 0.5) * cell - half
  gx, gy = np.meshgrid(c, c, indexing="ij")
  pillar = (np.abs(gx - PILLAR_XY[0]) <= PILLAR_HALF) & (
    np.abs(gy - PILLAR_XY[1]) <= PILLAR_HALF
  )
  r = clearance / cell
  d = np.arange(-math.ceil(r), math.ceil(r) + 1)
  disc = d[:, None] ** 2 + d[None, :] ** 2 <= r**2 + 1e-9
  blocked = binary_dilation(pillar, structure=disc)
  gi, gj = (int((v + half) // cell) for v in goal)
  blocked[gi, gj] = False
  field = reference_distance(blocked, (gi, gj), cell)
  out = []
  for x, y in points:
    near = (gx - x) ** 2 + (gy - y) ** 2 <= 0.45**2
    out.append(float(np.min(field[near] + np.hypot(gx - x, gy - y)[near])))
  return out


def test_a_robot_placed_at_the_goal_succeeds(known_env):
  ep = episode(known_env, (0.0, 0.0), (1.0, 0.5), [(1.0, 0.45), (1.0, 0.45)])
  assert ep["success"] == 1.0 and ep["success_collision_free"] == 1.0
  assert ep["traverse_rate"] == 1.0 and ep["failed"] == 0.0


def test_standing_still_makes_no_progress(known_env):
  ep = episode(known_env, (0.0, 0.0), (1.5, 0.0), [(0.0, 0.0)] * 3)
  assert ep["success"] == 0.0
  assert ep["traverse_rate"] == pytest.approx(0.0, abs=0.03)


def test_halfway_along_a_detour_around_the_pillar_scores_the_geodesic_progress(
  known_env,
):
  start, goal, beside = (1.3, -1.0), (2.7, -1.0), (2.0, -0.35)
  ep = episode(known_env, start, goal, [beside, beside])
  g_start, g_beside = reference_geodesic(goal, [start, beside])
  want = (g_start - g_beside) / g_start
  assert ep["geodesic0_m"] == pytest.approx(g_start, abs=0.02)
  assert ep["traverse_rate"] == pytest.approx(want, abs=0.03)
  assert want == pytest.approx(0.5, abs=0.1)
  # The straight-line progress would say much less: the robot went round, not closer.
  straight = 1 - math.dist(beside, goal) / math.dist(start, goal)
  assert straight < want - 0.1


def test_a_fall_before_arrival_is_no_success(known_env):
  # Upright short of the goal, then lying on the ground: a fall ends it.
  path, tilts = [(0.1, 0.0), (0.1, 0.0)], [0.0, math.pi / 2]
  ep = episode(known_env, (0.0, 0.0), (1.5, 0.0), path, tilt=tilts)
  assert ep["success"] == 0.0 and ep["failed"] == 1.0


def test_a_fall_after_arrival_is_a_success(known_env):
  # Upright within the success radius, then lying on the ground: the metrics were
  # final at arrival, and the episode ended there (a time-out, not a failure).
  path, tilts = [(0.1, 0.0), (0.1, 0.0), (0.1, 0.0)], [0.0, math.pi / 2, math.pi / 2]
  ep = episode(known_env, (0.0, 0.0), (0.3, 0.0), path, tilt=tilts)
  assert ep["success"] == 1.0 and ep["failed"] == 0.0
  assert ep["duration_s"] == pytest.approx(known_env.step_dt, rel=1e-5)


def test_stability_and_duration_stop_at_arrival(known_env):
  # Three steps at 15 degrees (S_m = 0.5), the fourth upright at the goal (S_m = 1),
  # then tilted again: S_m covers the four steps up to arrival only.
  tilt15 = math.radians(15)
  path = [(0.0, 0.0)] * 3 + [(0.0, 0.8)] * 3  # flat ground (the step is at x >= 1)
  tilts = [tilt15] * 3 + [0.0] + [tilt15] * 2
  ep = episode(known_env, (0.0, 0.0), (0.0, 0.8), path, tilt=tilts)
  assert ep["success"] == 1.0
  assert ep["stability"] == pytest.approx((3 * 0.5 + 1.0) / 4, abs=0.04)
  assert ep["duration_s"] == pytest.approx(4 * known_env.step_dt, rel=1e-5)


def test_stability_is_the_mean_of_s_m(known_env):
  # Held at 15 degrees of tilt, S_m = 0.5 (k1 of eq. 13) on every step.
  ep = episode(
    known_env, (0.0, 0.0), (2.0, 0.0), [(0.0, 0.0)] * 4, tilt=math.radians(15)
  )
  assert ep["stability"] == pytest.approx(0.5, abs=0.05)
  ep = episode(known_env, (0.0, 0.0), (2.0, 0.0), [(0.0, 0.0)] * 4)
  assert ep["stability"] == pytest.approx(1.0, abs=0.05)


def test_collision_events_per_second_on_a_scripted_contact(known_env):
  env = known_env
  obstacle = env.scene["obstacle_0"]
  ids = torch.arange(env.num_envs)
  origin = env.scene.env_origins[:, :2]

  def contact_on_step_one(k):
    if k == 1:  # the obstacle stands on the robot for one step, then leaves
      at = origin + torch.tensor([0.0, 0.0])
      obstacle.set_trajectory(ids, at, at, torch.zeros(2), torch.zeros(2))
    elif k == 2:
      obstacle.park(ids)

  path = [(0.0, 0.0)] * 4
  ep = episode(env, (0.0, 0.0), (2.0, 0.0), path, on_step=contact_on_step_one)
  assert ep["success_collision_free"] == 0.0
  assert ep["collision_frequency"] == pytest.approx(100.0 / ep["duration_s"], rel=1e-4)
  assert ep["collisions"] == 1.0


def _hold_until_done(env, xy_per_step, tilt=0.0):
  """Place every env's robot at ``xy_per_step(k)`` before step k (1-based) until env 0's
  episode ends; returns (steps, env 0's task reward rate per step)."""
  task = env.reward_manager.active_terms.index("task")
  rates = []
  for k in range(1, 10_000):
    place(env, xy_per_step(k), tilt)
    _, _, terminated, timed_out, _ = env.step(zero_action(env))
    rates.append(float(env.reward_manager._step_reward[0, task]))
    if terminated[0] or timed_out[0]:
      return k, rates
  raise AssertionError("the episode never ended")


def test_the_time_budget_of_protocol_v2_on_hand_made_episodes(known_env):
  """T_max = L_geo / v + |bearing_0| / (1 rad/s) + 1 s, rounded up to the step."""
  env = known_env
  dt = env.step_dt
  term = env.command_manager.get_term(GOAL)
  ids = torch.arange(env.num_envs)

  def budget(start, goal):
    env.reset()
    env.scene["obstacle_0"].park(ids)
    origin = env.scene.env_origins[:, :2]
    term.start_w[:, :2] = origin + torch.tensor(start)
    term.start_yaw[:] = 0.0  # the known scene spawns facing +x
    term.set_goal(ids, origin + torch.tensor(goal))
    return float(term.t_max[0]), float(term.budget_speed[0]), float(term.geodesic0[0])

  def by_hand(length, bearing, v):
    return math.ceil((length / v + abs(bearing) + 1.0) / dt - 1e-6) * dt

  # Straight ahead.
  t, v, geo = budget((0.0, 0.0), (1.5, 0.0))
  assert 0.4 <= v <= 0.6
  assert geo == pytest.approx(1.5, abs=0.1)
  assert t == pytest.approx(by_hand(geo, 0.0, v), abs=1e-4)
  # Around the pillar: the geodesic (the reference Dijkstra's), not the line.
  start, goal = (1.3, -1.0), (2.7, -1.0)
  t, v, geo = budget(start, goal)
  assert geo == pytest.approx(reference_geodesic(goal, [start])[0], abs=0.02)
  assert geo > math.dist(start, goal) + 0.3
  assert t == pytest.approx(by_hand(geo, 0.0, v), abs=1e-4)
  # Behind the robot: pi seconds of turning on top.
  t, v, geo = budget((0.0, 0.0), (-1.5, 0.0))
  assert t == pytest.approx(by_hand(geo, math.pi, v), abs=1e-4)
  # No episode asks more than 0.6 m/s along its path, and T_max is whole steps.
  assert 1.5 / t < 0.6
  assert t / dt == pytest.approx(round(t / dt), abs=1e-3)


def test_the_time_out_ends_on_the_state_at_t_max_and_eq2_pays_its_window_once(
  known_env,
):
  """An episode of T_max = 50 steps lasts 50 steps; its last state (the one at
  T_max) is rewarded and observed; eq. 2 pays T_r / dt steps, not one more."""
  env = known_env
  dt = env.step_dt
  term = env.command_manager.get_term(GOAL)
  ids = torch.arange(env.num_envs)
  params = env.reward_manager.get_term_cfg("task").params
  saved = dict(params)
  params.update(window_fraction=0.0, min_window=0.29)  # T_r = 0.29 s
  try:
    env.reset()
    env.scene["obstacle_0"].park(ids)
    origin = env.scene.env_origins[:, :2]
    term.start_w[:, :2] = origin
    term.set_goal(ids, origin + torch.tensor([1.0, 0.0]))
    term.t_max[:] = 50 * dt
    term.time_left[:] = 50 * dt
    n_log = len(term.episode_log)
    # Held 1 m short of the goal, and at the goal on the 50th (last) step only.
    steps, rates = _hold_until_done(env, lambda k: (1.0, 0.0) if k == 50 else (0, 0))
    ep = term.episode_log[n_log:][0]
  finally:
    params.clear()
    params.update(saved)
  assert steps == 50
  assert ep["duration_s"] == pytest.approx(50 * dt, rel=1e-5)
  assert ep["success"] == 1.0  # the arrival at T_max counts, and it is the last state
  weight = env.reward_manager.get_term_cfg("task").weight
  window = [r for r in rates if r > 0]
  # t > T_max - T_r: states 36..50 (0.72 s .. 1.00 s), 15 steps of it.
  assert len(window) == 15
  integral = sum(rates[:-1]) / weight * dt
  assert integral == pytest.approx(14 * dt * 0.5 / 0.29, rel=1e-3)  # 1 / (1 + 1 m^2)
  assert rates[-1] / weight == pytest.approx(1.0 / 0.29, rel=1e-3)  # at the goal


def test_an_episode_that_ends_on_its_first_step_is_recorded_as_a_failure(known_env):
  env = known_env
  term = env.command_manager.get_term(GOAL)
  env.reset()
  env.scene["obstacle_0"].park(torch.arange(env.num_envs))
  n_log = len(term.episode_log)
  steps, _ = _hold_until_done(env, lambda k: (0.0, 0.0), tilt=math.pi / 2)
  assert steps == 1
  eps = term.episode_log[n_log:]
  assert [e["env"] for e in eps] == [0, 1]
  for ep in eps:
    assert ep["failed"] == 1.0 and ep["success"] == 0.0
    assert ep["duration_s"] == pytest.approx(env.step_dt, rel=1e-5)
    assert ep["traverse_rate"] == pytest.approx(0.0, abs=0.03)


def _motion_episode(env, velocity, mover_at=None, steps=20):
  """Env 0's record of an episode held at the spawn for ``steps`` steps at
  ``velocity``, with the moving obstacle standing at spawn + ``mover_at`` [m] (None:
  parked)."""
  term = env.command_manager.get_term(GOAL)
  ids = torch.arange(env.num_envs)
  env.reset()
  obstacle = env.scene["obstacle_0"]
  origin = env.scene.env_origins[:, :2]
  if mover_at is None:
    obstacle.park(ids)
  else:
    at = origin + torch.tensor(mover_at)
    obstacle.set_trajectory(ids, at, at, torch.zeros(2), torch.zeros(2))
  term.set_goal(ids, origin + torch.tensor([3.0, 0.0]))
  n_log = len(term.episode_log)
  for _ in range(steps):
    place(env, (0.0, 0.0), velocity=velocity)
    env.step(zero_action(env))
  term.time_left[:] = 0.0
  place(env, (0.0, 0.0), velocity=velocity)
  env.step(zero_action(env))
  return term.episode_log[n_log:][0]


def test_motion_diagnostics_on_scripted_episodes(known_env):
  """Standing with nothing near stalls, turning on the spot turns, standing by a
  mover waits, and a walk is counted as distance, never as standing."""
  env = known_env
  dt = env.step_dt
  radius = env.scene["obstacle_0"].cfg.radius
  stand = _motion_episode(env, (0.0,) * 6)
  assert stand["stalled_s"] == pytest.approx(stand["duration_s"], abs=dt)
  assert stand["turning_s"] == 0.0 and stand["waiting_s"] == 0.0
  assert stand["path_m"] < 0.02
  assert stand["end_xy"] == pytest.approx(
    env.scene.env_origins[0, :2].tolist(), abs=0.02
  )
  turn = _motion_episode(env, (0.0, 0.0, 0.0, 0.0, 0.0, 1.0))
  assert turn["turning_s"] == pytest.approx(turn["duration_s"], abs=2 * dt)
  assert turn["stalled_s"] <= 2 * dt
  wait = _motion_episode(env, (0.0,) * 6, mover_at=(0.0, radius + 0.6))
  assert wait["waiting_s"] == pytest.approx(wait["duration_s"], abs=dt)
  assert wait["stalled_s"] <= dt
  far = _motion_episode(env, (0.0,) * 6, mover_at=(0.0, radius + 2.0))
  assert far["waiting_s"] == 0.0
  walk = _motion_episode(env, (0.5, 0.0, 0.0, 0.0, 0.0, 0.0))
  assert walk["stalled_s"] + walk["turning_s"] + walk["waiting_s"] <= 2 * dt
  # Placed back every step, the robot walks at 0.5 m/s without going anywhere.
  assert walk["path_m"] == pytest.approx(0.5 * walk["duration_s"], rel=0.15)
