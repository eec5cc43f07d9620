"""The locomotion prior (holosoma's G1 policy) and the pilot: the observation and
phase clock by hand, the refusals, batched inference, a walk on a plane, and the
pilot round a pillar of the known scene."""

import math
import shutil

import numpy as np
import pytest
import torch

from focusnav.locomotion import prior as prior_mod
from focusnav.locomotion.pilot import (
  PilotCfg,
  dock_command,
  field_lookup,
  ground_grade,
  plan_command,
  unicycle_rollout,
)
from focusnav.locomotion.prior import (
  DEFAULT_PRIOR,
  PRIORS,
  LocoPrior,
  PriorFileError,
  PriorMismatchError,
  advance_phase,
  build_observation,
  locate_prior,
)

DT_PHASE = 2 * math.pi * 0.02  # one 50 Hz step of a 1 s gait period


@pytest.fixture(scope="module")
def loco():
  return LocoPrior(3)


def test_observation_is_the_sorted_terms_with_their_scales():
  b = 2
  g = torch.Generator().manual_seed(0)
  last = torch.randn(b, 29, generator=g)
  ang = torch.randn(b, 3, generator=g)
  cmd = torch.tensor([[0.5, -0.1, 0.3], [0.0, 0.0, 0.0]])
  phase = torch.tensor([[0.1, -3.0], [math.pi, math.pi]])
  q = torch.randn(b, 29, generator=g)
  qd = torch.randn(b, 29, generator=g)
  grav = torch.tensor([[0.0, 0.1, -0.99], [0.0, 0.0, -1.0]])
  obs = build_observation(last, ang, cmd, phase, q, qd, grav)
  assert obs.shape == (b, 100)
  # By hand, in the order: actions, base_ang_vel, command_ang_vel, command_lin_vel,
  # cos_phase, dof_pos, dof_vel, projected_gravity, sin_phase.
  want = np.concatenate(
    [
      last.numpy(),
      0.25 * ang.numpy(),
      cmd[:, 2:3].numpy(),
      cmd[:, :2].numpy(),
      np.cos(phase.numpy()),
      q.numpy(),
      0.05 * qd.numpy(),
      grav.numpy(),
      np.sin(phase.numpy()),
    ],
    axis=1,
  )
  np.testing.assert_allclose(obs.numpy(), want, rtol=0, atol=1e-6)
  assert obs[0, 29 + 3] == pytest.approx(0.3)  # w_z right after the angular rate
  assert obs[0, 97] == pytest.approx(-0.99)  # gravity's z, then the two sines


def test_phase_clock_advances_holds_at_pi_while_standing_and_restarts():
  phase = torch.tensor([[0.0, math.pi]])
  standing = torch.tensor([False])
  walk = torch.tensor([[0.5, 0.0, 0.0]])
  stop = torch.zeros(1, 3)
  p1, s1 = advance_phase(phase, standing, walk)
  assert p1[0].tolist() == pytest.approx([DT_PHASE, -math.pi + DT_PHASE], abs=1e-6)
  assert not bool(s1[0])
  p2, s2 = advance_phase(p1, s1, stop)
  assert p2[0].tolist() == pytest.approx([math.pi, math.pi]) and bool(s2[0])
  p3, s3 = advance_phase(p2, s2, stop)
  assert p3[0].tolist() == pytest.approx([math.pi, math.pi])
  p4, s4 = advance_phase(p3, s3, walk)  # moving again: back to (0, pi)
  assert p4[0].tolist() == pytest.approx([0.0, math.pi]) and not bool(s4[0])
  # 50 steps of walking are one gait period: back where it started (wrapped).
  p, s = torch.tensor([[0.0, math.pi]]), torch.tensor([False])
  for _ in range(50):
    p, s = advance_phase(p, s, walk)
  assert torch.remainder(p[0, 0], 2 * math.pi).item() == pytest.approx(0.0, abs=1e-4)


def test_batched_inference_equals_one_env_at_a_time(loco):
  import onnxruntime as ort

  g = torch.Generator().manual_seed(1)
  obs = torch.randn(3, 100, generator=g).numpy()
  batched = loco.session.run(None, {loco.input_name: obs})[0]
  single = ort.InferenceSession(str(loco.path), providers=["CPUExecutionProvider"])
  name = single.get_inputs()[0].name
  rows = [single.run(None, {name: obs[i : i + 1]})[0] for i in range(3)]
  np.testing.assert_allclose(batched, np.concatenate(rows), atol=1e-6)


def test_act_gives_default_plus_a_quarter_of_the_output_and_resets_per_env(loco):
  loco.reset()
  n = 3
  cmd = torch.tensor([[0.5, 0.0, 0.0]]).repeat(n, 1)
  q = loco.default_pose.repeat(n, 1)
  target = loco.act(cmd, torch.zeros(n, 3), torch.tensor([[0, 0, -1.0]] * n), q, q * 0)
  np.testing.assert_allclose(
    target.numpy(), (loco.default_pose + 0.25 * loco.last_output).numpy(), atol=1e-6
  )
  assert loco.last_output.abs().sum() > 0
  loco.reset(torch.tensor([1]))
  assert loco.last_output[1].abs().sum() == 0 and loco.last_output[0].abs().sum() > 0
  assert loco.phase[1].tolist() == pytest.approx([0.0, math.pi])


def test_refusals_name_the_install_command_the_file_and_the_joint(
  loco, tmp_path, monkeypatch
):
  from importlib import metadata

  # Missing wheel.
  def missing(name):
    raise metadata.PackageNotFoundError(name)

  with monkeypatch.context() as m:
    m.setattr(metadata, "distribution", missing)
    with pytest.raises(PriorFileError, match="pip install --no-deps holosoma"):
      locate_prior()
  # Altered file.
  bad = tmp_path / "altered.onnx"
  shutil.copy(locate_prior(), bad)
  data = bytearray(bad.read_bytes())
  data[-10] ^= 0xFF
  bad.write_bytes(bytes(data))
  with pytest.raises(PriorFileError, match="not the pinned"):
    LocoPrior(1, path=bad, sha256=PRIORS[DEFAULT_PRIOR][1])
  with pytest.raises(ValueError, match="unknown locomotion prior"):
    locate_prior("dance")
  # Another joint order, gain or default pose: named with both values.
  spec = loco.spec
  names = list(spec.joint_names)
  swapped = [names[1], names[0], *names[2:]]
  with pytest.raises(
    PriorMismatchError, match="joint 0 of the robot is 'left_hip_roll"
  ):
    loco.check_robot(swapped, spec.kp, spec.kd, spec.default_pose)
  kp = spec.kp.copy()
  kp[3] = 50.0
  with pytest.raises(
    PriorMismatchError, match="kp of left_knee_joint: the robot has 50"
  ):
    loco.check_robot(names, kp, spec.kd, spec.default_pose)
  pose = spec.default_pose.copy()
  pose[15] = 0.0
  with pytest.raises(PriorMismatchError, match="default pose of left_shoulder_pitch"):
    loco.check_robot(names, spec.kp, spec.kd, pose)
  with pytest.raises(PriorMismatchError, match="28 joints"):
    loco.check_robot(names[:28], spec.kp[:28], spec.kd[:28], spec.default_pose[:28])
  loco.check_robot(names, spec.kp, spec.kd, spec.default_pose)  # the G1 passes
  assert prior_mod.VERSION in prior_mod.INSTALL


# --- the pilot's planner (pure) ---------------------------------------------------


def test_unicycle_rollout_by_hand():
  pos, yaw = torch.zeros(1, 2), torch.zeros(1)
  cmd = torch.tensor([[[1.0, 0.0, 0.0], [0.0, 0.5, 0.0], [1.0, 0.0, math.pi / 2]]])
  traj = unicycle_rollout(pos, yaw, cmd, 0.5, 2)
  assert traj[0, 0, -1].tolist() == pytest.approx([1.0, 0.0])
  assert traj[0, 1, -1].tolist() == pytest.approx([0.0, 0.5])
  # A quarter turn at 1 m/s over 1 s (midpoint headings pi/8, 3 pi/8 per half).
  x = 0.5 * (math.cos(math.pi / 8) + math.cos(3 * math.pi / 8))
  y = 0.5 * (math.sin(math.pi / 8) + math.sin(3 * math.pi / 8))
  assert traj[0, 2, -1].tolist() == pytest.approx([x, y], abs=1e-6)


def test_lagged_rollout_by_hand_and_its_limits():
  """Without lag or rate limit it is the unicycle roll-out of ratio x command;
  from standing, one forward step of a 0.4 s lag by hand; the rate limit ramps the
  issued command; the measured velocity carries on; and the pilot without a
  measured velocity plans as without the option."""
  from focusnav.locomotion.pilot import lagged_rollout

  pos, yaw = torch.zeros(1, 2), torch.tensor([0.3])
  cmd = torch.tensor([[[1.0, 0.0, 0.0], [0.5, 0.25, 0.6], [0.0, 0.0, 1.0]]])
  ratio = torch.tensor([0.7, 0.5, 0.95])
  zero, fast = torch.zeros(3), torch.full((3,), 1e6)
  a = lagged_rollout(pos, yaw, torch.zeros(1, 3), cmd, torch.zeros(1, 3), ratio,
                     zero, fast, 0.2, 8)  # fmt: skip
  b = unicycle_rollout(pos, yaw, cmd * ratio, 0.2, 8)
  assert torch.allclose(a, b, atol=1e-6)
  # From standing at (1, 0, 0): target 0.7, a = exp(-0.5); the first step's mean
  # speed is 0.7 (1 - (0.4 / 0.2)(1 - a)), the second's from v_1 = 0.7 (1 - a).
  lag = torch.tensor([0.4, 0.0, 0.0])
  one = lagged_rollout(torch.zeros(1, 2), torch.zeros(1), torch.zeros(1, 3),
                       cmd[:, :1], torch.zeros(1, 3), ratio, lag, fast, 0.2, 2)  # fmt: skip
  e = math.exp(-0.5)
  m1 = 0.7 * (1 - 2 * (1 - e))
  v1 = 0.7 * (1 - e)
  m2 = 0.7 + (v1 - 0.7) * 2 * (1 - e)
  assert one[0, 0, :, 0].tolist() == pytest.approx([0.2 * m1, 0.2 * (m1 + m2)])
  assert one[0, 0, :, 1].tolist() == pytest.approx([0.0, 0.0], abs=1e-7)
  # The rate limit at 1 m/s^2 from 0.2: issued 0.4, 0.6 at 0.2 s, 0.4 s (no lag).
  ramp = lagged_rollout(torch.zeros(1, 2), torch.zeros(1), torch.zeros(1, 3),
                        cmd[:, :1], torch.tensor([[0.2, 0.0, 0.0]]), torch.ones(3),
                        zero, torch.tensor([1.0, 1.0, 2.0]), 0.2, 2)  # fmt: skip
  assert ramp[0, 0, :, 0].tolist() == pytest.approx([0.08, 0.2])
  # Walking at 0.7 m/s, a zero command with a 0.4 s lag still goes 0.7 x 0.4
  # (1 - exp(-T / 0.4)) forward.
  coast = lagged_rollout(torch.zeros(1, 2), torch.zeros(1),
                         torch.tensor([[0.7, 0.0, 0.0]]), torch.zeros(1, 1, 3),
                         torch.zeros(1, 3), ratio, lag, fast, 0.2, 10)  # fmt: skip
  assert float(coast[0, 0, -1, 0]) == pytest.approx(0.28 * (1 - math.exp(-5)))

  field, half = _open_field((3.0, 0.0))
  kw = dict(
    pos_rel=torch.zeros(1, 2), yaw=torch.zeros(1), goal_rel=torch.tensor([[3.0, 0.0]]),
    field=field, tile_half=half, cell=0.1, obstacles=torch.zeros(1, 0, 16, 2),
    obstacle_radius=torch.zeros(1, 0), time_left=torch.tensor([8.0]),
    prev_cmd=torch.zeros(1, 3), control_dt=0.02,
  )  # fmt: skip
  lagged = PilotCfg(response_lag=(0.4, 0.1, 0.1))
  # Without a velocity (or without the option) the roll-outs are the unicycle's.
  assert torch.equal(plan_command(lagged, **kw), plan_command(PilotCfg(), **kw))
  walk = plan_command(lagged, **kw, velocity=torch.tensor([[0.7, 0.0, 0.0]]))
  assert float(walk[0, 0]) == pytest.approx(0.02)  # forward, at the rate limit
  with pytest.raises(ValueError, match="response_lag"):
    PilotCfg(response_lag=(0.4, -0.1, 0.1))


def test_field_lookup_is_bilinear_and_inf_where_blocked():
  field = torch.tensor([[[0.0, 1.0], [2.0, 3.0]]])  # 2 x 2 cells of 1 m, half 1 m
  pts = torch.tensor([[[-0.5, -0.5], [0.0, 0.0], [0.5, 0.0]]])
  v = field_lookup(field, pts, 1.0, 1.0)
  assert v[0].tolist() == pytest.approx([0.0, 1.5, 2.5])
  field[0, 1, 1] = math.inf
  v = field_lookup(field, pts, 1.0, 1.0)
  assert v[0, 0] == 0.0 and v[0, 1] == pytest.approx(1.0)  # the finite three
  assert math.isinf(field_lookup(field, torch.tensor([[[3.0, 0.0]]]), 1.0, 1.0)[0, 0])


def _open_field(goal_rel, m=100, cell=0.1):
  from focusnav.planning.geodesic import geodesic_distance

  half = m * cell / 2
  g = torch.tensor(
    [[int((goal_rel[0] + half) / cell), int((goal_rel[1] + half) / cell)]]
  )
  return geodesic_distance(torch.zeros(1, m, m, dtype=torch.bool), g, cell), half


def test_the_planner_walks_at_the_goal_stands_at_it_and_turns_to_one_behind():
  cfg = PilotCfg()
  field, half = _open_field((3.0, 0.0))
  kw = dict(
    cfg=cfg, field=field, tile_half=half, cell=0.1,
    obstacles=torch.zeros(1, 0, 8, 2), obstacle_radius=torch.zeros(1, 0),
    time_left=torch.tensor([6.0]), control_dt=0.02,
  )  # fmt: skip
  goal = torch.tensor([[3.0, 0.0]])
  ahead = torch.tensor([[0.8, 0.0, 0.0]])
  cmd = plan_command(
    pos_rel=torch.zeros(1, 2), yaw=torch.zeros(1), goal_rel=goal, prev_cmd=ahead, **kw
  )
  assert cmd[0, 0] > 0.8 and abs(cmd[0, 2]) < 0.05  # straight on, speeding up
  # At the goal: stand.
  at = plan_command(
    pos_rel=torch.tensor([[2.9, 0.0]]), yaw=torch.zeros(1), goal_rel=goal,
    prev_cmd=ahead, **kw,
  )  # fmt: skip
  assert at.abs().sum() == 0
  # Goal behind: turn (walking back towards it), never faster than the prior's range.
  behind = plan_command(
    pos_rel=torch.zeros(1, 2), yaw=torch.tensor([math.pi]), goal_rel=goal,
    prev_cmd=torch.zeros(1, 3), **kw,
  )  # fmt: skip
  assert behind[0, 0] <= 0.15 + 1e-6 and behind[0, 2].abs() > 0.0
  assert behind.abs().max() <= 1.0


def test_the_docking_walk_by_hand():
  cfg = PilotCfg()  # dock_speed 0.55, tracking (0.7, 0.5, .), backward 0.8
  at = torch.zeros(3, 2)
  goals = torch.tensor([[0.0, -0.5], [-1.0, 0.0], [1.0, 1.0]])
  cmd, vel = dock_command(cfg, at, torch.zeros(3), goals)
  # To the right: 0.55 / 0.5 = 1.1 lateral, scaled to 0.5 (the robot: 0.25 m/s);
  # turning right at the cap of 0.8 rad/s.
  assert cmd[0].tolist() == pytest.approx([0.0, -0.5, -0.8], abs=1e-6)
  assert vel[0].tolist() == pytest.approx([0.0, -0.25], abs=1e-6)
  # Behind: backward at 0.55 / 0.8; the goal's bearing is pi (wrapped to -pi).
  assert cmd[1].tolist() == pytest.approx([-0.6875, 0.0, -0.8], abs=1e-6)
  assert vel[1].tolist() == pytest.approx([-0.55, 0.0], abs=1e-6)
  # Ahead and left: (0.5556, 0.7778) scaled by 0.5 / 0.7778 to keep the direction;
  # the bearing pi/4 is under the cap 1 - 0.5 x 0.357 and 0.8.
  s = 0.5 / (0.55 * math.sqrt(0.5) / 0.5)
  assert cmd[2].tolist() == pytest.approx(
    [0.55 * math.sqrt(0.5) / 0.7 * s, 0.5, math.pi / 4], abs=1e-5
  )
  assert vel[2].tolist() == pytest.approx([0.55 * s * math.sqrt(0.5)] * 2, abs=1e-6)


def test_the_planner_docks_sideways_and_walks_back_while_it_turns():
  cfg = PilotCfg()
  kw = dict(
    cfg=cfg, tile_half=5.0, cell=0.1, obstacles=torch.zeros(1, 0, 8, 2),
    obstacle_radius=torch.zeros(1, 0), time_left=torch.tensor([9.0]), control_dt=0.02,
  )  # fmt: skip

  def settle(goal_xy, obstacles=None, radius=None):
    field, _ = _open_field(goal_xy)
    args = dict(kw)
    if obstacles is not None:
      args.update(obstacles=obstacles, obstacle_radius=radius)
    prev = torch.zeros(1, 3)
    for _ in range(60):  # 1.2 s: past the rate limits
      prev = plan_command(
        pos_rel=torch.zeros(1, 2), yaw=torch.zeros(1),
        goal_rel=torch.tensor([goal_xy]), field=field, prev_cmd=prev, **args,
      )  # fmt: skip
    return prev[0]

  # 0.5 m to the right: side-step (the fan's side steps stop at 0.25).
  assert settle((0.0, -0.5)).tolist() == pytest.approx([0.0, -0.5, -0.8], abs=1e-4)
  # 2.3 m behind: back towards it while turning at the full rate.
  back = settle((-2.3, 0.0))
  assert back[0] < -0.25 and back[2].abs() == pytest.approx(1.0)
  # A person standing in the docking walk's way: the fan, not the side step.
  person = torch.tensor([[0.0, -0.9]]).expand(1, 8, 2)[None]  # [1, 1, 8, 2]
  near = settle((0.0, -0.5), person, torch.tensor([[0.25]]))
  assert near[1] > -0.3


def test_ground_grade_by_hand_and_the_uphill_cap():
  """The steepest rise ahead along the heading, by hand: a plane z = 0.4 x
  (22 degrees) read up, across and down; a climb that starts 0.75 m ahead, seen
  from the flat; 0 where a height is missing. The slope under the robot. Beyond
  ``uphill_grade`` the forward command is capped at ``uphill_speed``, and without
  the option it is not."""
  from focusnav.locomotion.pilot import ground_steepness

  m, cell = 60, 0.1
  half = m * cell / 2
  c = (torch.arange(m) + 0.5) * cell - half
  gx, _ = torch.meshgrid(c, c, indexing="ij")
  height = (0.4 * gx)[None].repeat(3, 1, 1)
  pos = torch.zeros(3, 2)
  yaw = torch.tensor([0.0, math.pi / 2, math.pi])  # up, across, down the slope
  g = ground_grade(height, pos, yaw, half, cell, 1.25, 0.5)
  assert g.tolist() == pytest.approx([0.4, 0.0, 0.0], abs=1e-5)
  steep = ground_steepness(height, pos, half, cell)
  assert steep.tolist() == pytest.approx([0.4] * 3, abs=1e-5)
  # Flat, then a 0.4 climb from x = 0.75 m: the stretch (0.75, 1.25] rises 0.2 m.
  ramp = (0.4 * (gx - 0.75).clamp(min=0.0))[None]
  z = ground_grade(ramp, pos[:1], yaw[:1], half, cell, 1.25, 0.5)
  assert float(z[0]) == pytest.approx(0.4, abs=0.02)  # bilinear at the kink
  near = ground_grade(ramp, pos[:1], yaw[:1], half, cell, 0.5, 0.5)
  assert float(near[0]) == 0.0  # a look 0.5 m ahead does not see it yet
  assert float(ground_steepness(ramp, pos[:1], half, cell)[0]) == 0.0
  height[0, 33:, :] = math.nan  # no ground beyond x = 0.3 m
  assert float(ground_grade(height, pos, yaw, half, cell, 1.25, 0.5)[0]) == 0.0

  field, half = _open_field((3.0, 0.0))
  kw = dict(
    pos_rel=torch.zeros(1, 2), yaw=torch.zeros(1), goal_rel=torch.tensor([[3.0, 0.0]]),
    field=field, tile_half=half, cell=0.1, obstacles=torch.zeros(1, 0, 8, 2),
    obstacle_radius=torch.zeros(1, 0), time_left=torch.tensor([6.0]),
    prev_cmd=torch.tensor([[0.9, 0.0, 0.0]]), control_dt=0.02,
  )  # fmt: skip
  steep, flat = torch.tensor([0.4]), torch.tensor([0.1])
  capped = PilotCfg(uphill_speed=0.45)
  # The rate limit brings 0.9 down by at most 0.02 a step: settle over 1 s.
  for cfg, grade, want in ((capped, steep, 0.45), (capped, flat, 1.0),
                           (PilotCfg(), steep, 1.0)):  # fmt: skip
    prev = kw["prev_cmd"]
    for _ in range(50):
      prev = plan_command(cfg, **{**kw, "prev_cmd": prev}, grade=grade)
    assert float(prev[0, 0]) == pytest.approx(want, abs=1e-5)
  # On a slope the docking walk (0.5 m to the right: (0, -0.5, -0.8) on the flat)
  # walks at most 0.45 along each axis and turns at most at slope_yaw.
  field, _ = _open_field((0.0, -0.5))
  prev = torch.zeros(1, 3)
  side = {**kw, "goal_rel": torch.tensor([[0.0, -0.5]]), "field": field}
  for _ in range(60):
    prev = plan_command(capped, **{**side, "prev_cmd": prev}, steep=steep)
  assert prev[0].tolist() == pytest.approx([0.0, -0.45, -0.4], abs=1e-4)
  with pytest.raises(ValueError, match="uphill_speed"):
    PilotCfg(uphill_speed=0.0)


@pytest.mark.parametrize("spacetime", [False, True])
def test_the_planner_lets_a_crossing_obstacle_pass(spacetime):
  from focusnav.locomotion.pilot import unicycle_rollout

  cfg = PilotCfg() if spacetime else PilotCfg(spacetime=None)
  field, half = _open_field((3.0, 0.0))
  t = torch.arange(1, 9) * cfg.rollout_dt
  # A person crossing 1 m ahead, right to left at 1 m/s, now 0.6 m to the right.
  person = torch.stack([torch.full_like(t, 1.0), -0.6 + 1.0 * t], dim=-1)
  cmd = plan_command(
    cfg, torch.zeros(1, 2), torch.zeros(1), torch.tensor([[3.0, 0.0]]), field, half,
    0.1, person[None, None], torch.tensor([[0.25]]), torch.tensor([6.0]),
    torch.tensor([[0.6, 0.0, 0.0]]), 0.02,
  )  # fmt: skip
  free = plan_command(
    cfg, torch.zeros(1, 2), torch.zeros(1), torch.tensor([[3.0, 0.0]]), field, half,
    0.1, torch.zeros(1, 0, 8, 2), torch.zeros(1, 0), torch.tensor([6.0]),
    torch.tensor([[0.6, 0.0, 0.0]]), 0.02,
  )  # fmt: skip
  if not spacetime:
    assert cmd[0, 0] < free[0, 0]  # the fan slows (or turns away) for the person
  # Held, the command keeps the robot clear of the person (the space-time layer may
  # pass behind it at speed instead of slowing).
  track = torch.tensor(cfg.tracking)
  path = unicycle_rollout(
    torch.zeros(1, 2), torch.zeros(1), (cmd * track)[:, None], 0.2, 8
  )
  gap = (path[0, 0] - person).norm(dim=-1) - 0.25 - cfg.robot_radius
  assert gap.min() > 0.0


# --- in the simulator ---------------------------------------------------------------


@pytest.mark.slow
def test_the_prior_walks_on_a_plane_and_tracks_its_commands():
  """``command_response`` (``focusnav bench pilot``): forward at 0.5 m/s and a turn
  on the spot at 1 rad/s, tracked as the planner's model assumes (``PilotCfg.tracking``
  within 0.15), with no fall; the yaw-frame speed agrees with the distance covered."""
  from focusnav.bench.pilot import command_response
  from focusnav.locomotion.pilot import PilotCfg

  rows = command_response(((0.5, 0.0, 0.0), (0.0, 0.0, 1.0)), 2, 2.0, warm=1.0)
  walk, turn = rows
  assert walk["falls"] == 0 and turn["falls"] == 0
  track = PilotCfg().tracking
  assert abs(walk["ratio"][0] - track[0]) < 0.15, walk
  assert walk["planar_speed"] == pytest.approx(walk["achieved"][0], rel=0.1)
  assert abs(walk["achieved"][2]) < 0.15
  assert abs(turn["ratio"][2] - track[2]) < 0.15, turn
  assert turn["planar_speed"] < 0.1
  assert walk["lag_s"] is not None and 0.0 < walk["lag_s"] < 1.0


@pytest.mark.slow
def test_the_pilot_goes_round_the_pillar_to_a_goal_behind_it():
  from conftest import PILLAR_XY, known_scene_cfg

  from focusnav.locomotion.env_pilot import PilotPolicy
  from focusnav.tasks.nav.env_cfgs import GOAL
  from focusnav.workflows.common import build_env

  cfg = known_scene_cfg(num_envs=1, num_obstacles=0, step=False)
  cfg.sim.backend = "mujoco-c"
  env = build_env(cfg, "cpu")
  try:
    base = env.unwrapped
    term = base.command_manager.get_term(GOAL)
    ids = torch.arange(1)
    origin = base.scene.env_origins[:, :2]
    # The goal 3.35 m away; the straight line runs through the pillar's centre.
    goal = origin + torch.tensor([PILLAR_XY[0] * 1.5, PILLAR_XY[1] * 1.5])
    term.set_goal(ids, goal)
    term.t_max[:] = 15.0
    term.time_left[:] = 15.0
    n_log = len(term.episode_log)
    policy = PilotPolicy()
    policy.bind(env)
    obs = env.get_observations()
    for _ in range(750):
      obs, _, dones, _ = env.step(policy.act(obs))
      if dones.any():
        break
    ep = term.episode_log[n_log:][0]
    assert ep["success"] == 1.0 and ep["failed"] == 0.0
    assert ep["collisions"] == 0.0 and ep["success_collision_free"] == 1.0
  finally:
    env.close()


def test_the_pilots_reset_takes_dones_on_another_device():
  """``focusnav gait`` hands CPU dones to a pilot whose state is on the env's device
  (CUDA; the ``meta`` device stands in for it here)."""
  from focusnav.locomotion.env_pilot import PilotPolicy

  class Driver:
    def reset(self, dones):
      self.dones = dones

  policy = PilotPolicy()
  policy.driver = Driver()
  policy.prev = torch.ones(4, 3, device="meta")
  policy._dirty = torch.zeros(4, dtype=torch.bool, device="meta")
  policy.reset(torch.tensor([True, False, False, True]))
  assert policy.prev.device.type == "meta" and policy._dirty.device.type == "meta"
  # The same on one device, where the values can be read.
  policy.prev = torch.ones(4, 3)
  policy._dirty = torch.zeros(4, dtype=torch.bool)
  policy.reset(torch.tensor([True, False, False, True]))
  assert policy.prev[:, 0].tolist() == [0.0, 1.0, 1.0, 0.0]
  assert policy._dirty.tolist() == [True, False, False, True]


def test_student_states_reset_with_dones_on_another_device():
  from focusnav.models.policy import GruPolicy

  gru = GruPolicy(5, 8, 3)
  gru.state = torch.ones(4, 8, device="meta")
  gru.reset(torch.tensor([True, False, False, False]))
  assert gru.state.device.type == "meta"


PILOT_SCENES = {
  # A goal behind the robot.
  "behind": dict(goal=(-2.5, 0.0), obstacle=None, t_max=None),
  # A goal 0.7 m to its right: docked sideways, within v2's budget.
  "beside": dict(goal=(0.0, -0.7), obstacle=None, t_max=None),
  # A person crossing 1.5 m ahead, right to left at 0.8 m/s, reaching the robot's
  # line when the robot would.
  "crossing": dict(goal=(3.0, 0.5), obstacle=((1.5, -2.5), (1.5, 3.5), 0.8, 0.22),
                   t_max=15.0),
  # A person walking at the robot down its line to the goal at 0.6 m/s.
  "head_on": dict(goal=(3.5, 0.3), obstacle=((4.5, 0.3), (-2.5, 0.3), 0.6, 0.0),
                  t_max=15.0),
}  # fmt: skip
"""Scripted scenes of the pilot on the known scene without the step, spawn-relative
[m]: the goal, obstacle_0's segment (a, b, speed, phase; None: parked) and T_max [s]
(None: protocol v2's budget)."""


@pytest.fixture(scope="module")
def pilot_scenes():
  """Each of ``PILOT_SCENES`` in an env of its own (one world, C backend), the robot
  at the spawn facing +x, driven by the pilot until every env's episode ended:
  {scene: (its record, the issued commands [N, 3])}."""
  from conftest import known_scene_cfg

  from focusnav.locomotion.env_pilot import PilotPolicy
  from focusnav.tasks.nav.env_cfgs import GOAL
  from focusnav.workflows.common import build_env

  names = list(PILOT_SCENES)
  n = len(names)
  cfg = known_scene_cfg(num_envs=n, num_obstacles=1, step=False)
  cfg.sim.backend = "mujoco-c"
  env = build_env(cfg, "cpu")
  try:
    base = env.unwrapped
    term = base.command_manager.get_term(GOAL)
    origin = base.scene.env_origins[:, :2]
    mover = base.scene["obstacle_0"]
    term.start_yaw[:] = 0.0
    for e, name in enumerate(names):
      scene = PILOT_SCENES[name]
      one = torch.tensor([e])
      if scene["obstacle"] is None:
        mover.park(one)
      else:
        a, b, speed, phase = scene["obstacle"]
        mover.set_trajectory(
          one, origin[one] + torch.tensor(a), origin[one] + torch.tensor(b),
          torch.tensor([speed]), torch.zeros(1), torch.tensor([phase]),
        )  # fmt: skip
      term.set_goal(one, origin[one] + torch.tensor(scene["goal"]))
      if scene["t_max"] is not None:
        term.t_max[e] = scene["t_max"]
        term.time_left[e] = scene["t_max"]
    term.episode_log.clear()
    policy = PilotPolicy()
    policy.bind(env)
    obs = env.get_observations()
    commands, first = [], {}
    for _ in range(900):
      obs, _, dones, _ = env.step(policy.act(obs))
      commands.append(policy.last_command.clone())
      for record in term.episode_log:
        first.setdefault(record["env"], (record, len(commands)))
      term.episode_log.clear()
      if len(first) == n:
        break
    issued = torch.stack(commands)  # [N, B, 3]
    return {
      name: (first[e][0], issued[: first[e][1], e]) for e, name in enumerate(names)
    }
  finally:
    env.close()


@pytest.mark.slow
@pytest.mark.xdist_group("pilot_scenes")  # one worker builds the scenes once
def test_the_pilot_turns_while_it_walks_to_a_goal_behind(pilot_scenes):
  ep, cmd = pilot_scenes["behind"]
  assert ep["success"] == 1.0 and ep["collisions"] == 0.0
  # Within v2's budget (2.5 m / v + pi s + 1 s), and it walked while turning:
  # backward, towards the goal behind it.
  assert ep["duration_s"] <= ep["t_max_s"]
  turning = cmd[:, 2].abs() > 0.5
  assert bool((cmd[turning, 0] < -0.2).any())


@pytest.mark.slow
@pytest.mark.xdist_group("pilot_scenes")  # one worker builds the scenes once
def test_the_pilot_docks_sideways_onto_a_goal_beside_it(pilot_scenes):
  ep, cmd = pilot_scenes["beside"]
  assert ep["success"] == 1.0 and ep["collisions"] == 0.0
  assert ep["duration_s"] <= ep["t_max_s"]
  # Sideways beyond the fan's side steps (0.25), to the right.
  assert float(cmd[:, 1].min()) < -0.3


@pytest.mark.slow
@pytest.mark.xdist_group("pilot_scenes")  # one worker builds the scenes once
def test_the_pilot_waits_for_a_crossing_obstacle_then_passes(pilot_scenes):
  ep, _ = pilot_scenes["crossing"]
  assert ep["success"] == 1.0 and ep["failed"] == 0.0
  assert ep["collisions"] == 0.0


@pytest.mark.slow
@pytest.mark.xdist_group("pilot_scenes")  # one worker builds the scenes once
def test_the_pilot_side_steps_a_head_on_obstacle(pilot_scenes):
  ep, _ = pilot_scenes["head_on"]
  assert ep["success"] == 1.0 and ep["failed"] == 0.0
  assert ep["collisions"] == 0.0
