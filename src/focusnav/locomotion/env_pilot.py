"""The locomotion prior and the pilot in a navigation env (mjlab side).

``PriorDriver`` binds ``LocoPrior`` to an env: it refuses a robot whose joints, PD
gains or default pose are not the prior's, reads the robot's state from the
simulator (what the IMU and encoders give, without noise) and turns the prior's
joint targets into the env's actions (mjlab's joint-position action: target =
offset + scale x action).

``PilotPolicy`` (``--policy pilot``) plans with ``focusnav.locomotion.pilot`` from
privileged state only (the goal command's geodesic field and goal, the moving
obstacles' trajectories, the robot's pose) and drives the prior; it never reads the
student's observation group. ``LocoCommandPolicy`` (``loco:VX,VY,WZ``) drives the
prior with a constant command, for debugging.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from focusnav.locomotion.pilot import (
  PilotCfg,
  candidate_commands,
  ground_grade,
  ground_steepness,
  plan_command,
  planning_field,
)
from focusnav.locomotion.prior import DEFAULT_PRIOR, LocoPrior, PriorMismatchError
from focusnav.tasks.nav.mdp.observations import base_yaw as yaw_of

PARKED_BELOW = -10.0
"""An obstacle whose bottom is below this is parked [m]."""


def actuator_gains(mj_model, joint_names) -> tuple[np.ndarray, np.ndarray]:
  """(kp, kd) [J] of the position actuators driving ``joint_names`` (matched through
  the actuators' joints, in the given order; names may carry an entity prefix)."""
  import mujoco

  by_joint = {}
  for a in range(mj_model.nu):
    j = int(mj_model.actuator_trnid[a, 0])
    name = mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_JOINT, j) or ""
    by_joint[name.rsplit("/", 1)[-1]] = a
  kp, kd = [], []
  for name in joint_names:
    a = by_joint.get(name.rsplit("/", 1)[-1])
    if a is None:
      raise PriorMismatchError(f"no actuator drives joint {name!r}")
    kp.append(float(mj_model.actuator_gainprm[a, 0]))
    kd.append(float(-mj_model.actuator_biasprm[a, 2]))
  return np.asarray(kp), np.asarray(kd)


def yaw_frame_velocity(data, yaw: torch.Tensor) -> torch.Tensor:
  """[B, 3] the robot's (v_x, v_y, w_z): its planar velocity turned into the frame
  of its heading ``yaw`` [B] [rad], and its world yaw rate (mjlab robot ``data``)."""
  v = data.root_link_lin_vel_w[:, :2]
  c, s = yaw.cos(), yaw.sin()
  return torch.stack(
    [
      c * v[:, 0] + s * v[:, 1],
      -s * v[:, 0] + c * v[:, 1],
      data.root_link_ang_vel_w[:, 2],
    ],
    dim=-1,
  )


class PriorDriver:
  """``LocoPrior`` on an mjlab env (``ManagerBasedRlEnv``)."""

  def __init__(self, base_env, prior: str = DEFAULT_PRIOR) -> None:
    self.env = base_env
    self.robot = base_env.scene["robot"]
    joints = tuple(self.robot.joint_names)
    self.prior = LocoPrior(base_env.num_envs, prior, device=str(base_env.device))
    kp, kd = actuator_gains(base_env.sim.mj_model, joints)
    default = self.robot.data.default_joint_pos[0].cpu().numpy()
    self.prior.check_robot(joints, kp, kd, default)
    self.action = base_env.action_manager.get_term("joint_pos")
    if self.action.action_dim != len(joints):
      raise PriorMismatchError(
        f"the env's joint-position action has {self.action.action_dim} joints, "
        f"the robot {len(joints)}"
      )

  def actions(self, command: torch.Tensor) -> torch.Tensor:
    """[B, A] env actions that make the prior track ``command`` [B, 3]."""
    d = self.robot.data
    # The encoders' reading (mjlab's encoder bias included); the action subtracts
    # the same bias from the target, as a robot's joint controller would.
    target = self.prior.act(
      command,
      d.root_link_ang_vel_b,
      d.projected_gravity_b,
      d.joint_pos_biased,
      d.joint_vel,
    )
    return (
      target.to(self.action.offset.device) - self.action.offset
    ) / self.action.scale

  def executed(self, actions: torch.Tensor) -> None:
    """The env actions [B, A] that were executed this step instead of the prior's
    (DAgger's mix): the prior's next observation holds them as its previous output."""
    target = self.action.offset + self.action.scale * actions.to(
      self.action.offset.device
    )
    self.prior.set_previous_targets(target)

  def reset(self, dones: torch.Tensor) -> None:
    ids = dones.bool().nonzero().squeeze(-1)
    if len(ids):
      self.prior.reset(ids.to(self.prior.device))


def prior_action_scale(base_env, prior: str = DEFAULT_PRIOR) -> tuple[float, ...]:
  """The env's joint-position action scale [29] for a student's prior head
  (``focusnav.models.prior_head``), after ``PriorDriver``'s checks: the robot's
  joints, PD gains and default pose are the prior's, so that the head's targets
  (default pose + 0.25 x output) are the env's (offset + scale x action).

  Raises:
    PriorMismatchError: The robot or its action is not the prior's.
  """
  driver = PriorDriver(base_env, prior)
  n = driver.action.action_dim

  def per_joint(value) -> torch.Tensor:  # mjlab keeps a float or [B, A]
    v = torch.as_tensor(value, dtype=torch.float32).cpu()
    return v.expand(n) if v.ndim == 0 else v.reshape(-1, n)[0]

  if not torch.allclose(
    per_joint(driver.action.offset), driver.prior.default_pose.cpu(), atol=1e-6
  ):
    raise PriorMismatchError("the env's action offset is not the prior's default pose")
  scale = per_joint(driver.action.scale)
  return tuple(float(v) for v in scale.cpu())


class LocoCommandPolicy:
  """The prior with a constant (v_x, v_y, w_z) for every env (``loco:VX,VY,WZ``)."""

  world = "oracle"

  def __init__(self, command: tuple[float, float, float]) -> None:
    self.command = tuple(float(c) for c in command)
    self.driver: PriorDriver | None = None

  @classmethod
  def parse(cls, spec: str) -> LocoCommandPolicy:
    """``loco:VX,VY,WZ`` -> a policy; a clear error otherwise."""
    body = spec.partition(":")[2]
    try:
      values = tuple(float(v) for v in body.split(","))
    except ValueError:
      values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
      raise ValueError(f"{spec!r}: expected loco:VX,VY,WZ (three numbers)")
    if any(abs(v) > 1.0 for v in values):
      raise ValueError(f"{spec!r}: the prior's command range is [-1, 1] each")
    return cls(values)

  def bind(self, env) -> None:
    base = env.unwrapped
    self.driver = PriorDriver(base)
    self._cmd = torch.tensor([self.command], device=base.device).expand(
      base.num_envs, 3
    )

  def act(self, obs) -> torch.Tensor:
    del obs
    assert self.driver is not None, "bind(env) first"
    return self.driver.actions(self._cmd)

  def reset(self, dones: torch.Tensor) -> None:
    if self.driver is not None:
      self.driver.reset(dones)

  __call__ = act


class AwayPolicy:
  """The prior walking straight away from the goal (a behaviour of ``focusnav
  reward-audit``): it turns until it faces away from the goal (w_z = 1.5 x the
  heading error, bounded to 1 rad/s), then walks at ``speed``."""

  world = "oracle"

  def __init__(self, speed: float = 0.5) -> None:
    self.speed = speed
    self.driver: PriorDriver | None = None

  def bind(self, env) -> None:
    from focusnav.tasks.nav.env_cfgs import GOAL

    base = env.unwrapped
    self.driver = PriorDriver(base)
    self.goal = base.command_manager.get_term(GOAL)

  def command(self) -> torch.Tensor:
    """[B, 3] this step's (v_x, v_y, w_z)."""
    data = self.driver.robot.data
    to_goal = self.goal.goal_w[:, :2] - data.root_link_pos_w[:, :2]
    away = torch.atan2(to_goal[:, 1], to_goal[:, 0]) + math.pi
    err = torch.remainder(away - yaw_of(data.root_link_quat_w) + math.pi, 2 * math.pi)
    err = err - math.pi
    w = (1.5 * err).clamp(-1.0, 1.0)
    v = torch.where(err.abs() < 0.5, self.speed, 0.1)
    return torch.stack([v, torch.zeros_like(v), w], dim=-1)

  def act(self, obs) -> torch.Tensor:
    del obs
    assert self.driver is not None, "bind(env) first"
    return self.driver.actions(self.command())

  def reset(self, dones: torch.Tensor) -> None:
    if self.driver is not None:
      self.driver.reset(dones)

  __call__ = act


class PilotPolicy:
  """The privileged pilot: local planner + locomotion prior (``--policy pilot``).

  ``last_command`` holds the step's (v_x, v_y, w_z) [B, 3] for plots and logs.
  """

  world = "oracle"

  def __init__(self, cfg: PilotCfg | None = None, prior: str = DEFAULT_PRIOR) -> None:
    self.cfg = cfg or PilotCfg()
    self.prior_name = prior
    self.driver: PriorDriver | None = None
    self.last_command: torch.Tensor | None = None
    self.memory: dict[str, torch.Tensor] = {}
    """The space-time layer's last choice (``plan_command``'s ``memory``)."""

  def bind(self, env) -> None:
    from focusnav.tasks.nav.env_cfgs import GOAL

    base = env.unwrapped
    self.base = base
    self.driver = PriorDriver(base, self.prior_name)
    self.goal = base.command_manager.get_term(GOAL)
    self.obstacles = [base.scene[n] for n in self.goal.cfg.obstacle_names]
    dev = base.device
    self.radius = torch.tensor(
      [[o.cfg.radius for o in self.obstacles]], device=dev
    ).expand(base.num_envs, len(self.obstacles))
    self.candidates = candidate_commands(self.cfg, dev)
    self.prev = torch.zeros(base.num_envs, 3, device=dev)
    self.memory = {}
    longest = max(self.cfg.horizon, self.cfg.obstacle_horizon)
    if self.cfg.spacetime is not None:
      longest = max(longest, self.cfg.spacetime.horizon)
    steps = int(round(longest / self.cfg.rollout_dt))
    self.times = (
      torch.arange(1, steps + 1, device=dev, dtype=torch.float32) * self.cfg.rollout_dt
    )
    n = base.num_envs
    self._dirty = torch.ones(n, dtype=torch.bool, device=dev)
    """[B] envs whose episode changed since their fields were built."""
    self._field: torch.Tensor | None = None
    """[B, M, M] the planning field (``planning_field``)."""
    self._blocked: torch.Tensor | None = None
    """[B, M, M] the goal command's blocked cells (never entered)."""
    self._height: torch.Tensor | None = None
    """[B, M, M] the tile's ground height on the field's grid [m] (NaN: none),
    where ``cfg.uphill_speed`` is set."""
    self._plan: torch.Tensor | None = None
    """[B, K + 1, 2] the space-time search's plan (``cfg.search``), tile frame."""
    self._plan_age = torch.full((n,), math.inf, device=dev)
    """[B] seconds since each env's plan was made (inf: none)."""

  def obstacle_tracks(self, times: torch.Tensor | None = None) -> torch.Tensor:
    """[B, O, T, 2] the moving obstacles' centres ``times`` [T] seconds from now
    (default: the roll-out times), relative to each env's tile centre (exact: their
    segments, speeds and phases); parked ones far away."""
    centre = self.goal.tile_center_w
    times = self.times if times is None else times
    b, t = self.base.num_envs, len(times)
    if not self.obstacles:
      return torch.zeros(b, 0, t, 2, device=self.base.device)
    out = []
    for o in self.obstacles:
      xy = o.xy_at_phase(o.phase_after(times))  # [B, T, 2]
      parked = (o.ground_z < PARKED_BELOW)[:, None, None]
      xy = torch.where(parked, torch.full_like(xy, 1e3), xy - centre[:, None])
      out.append(xy)
    return torch.stack(out, dim=1)

  def _rebuild(self, ids: torch.Tensor) -> None:
    """The planning fields of envs ``ids`` (``planning_field`` on the goal
    command's geodesic field of their episode)."""
    g = self.goal
    field = g.geodesic_field(ids)
    goal_cell = g._tile_cell(ids, g.goal_w[ids, :2])
    plan = planning_field(field, goal_cell, self.cfg.extra_clearance, g.cfg.metric_cell)
    if self._field is None:
      self._field = torch.empty(
        self.base.num_envs, *field.shape[1:], device=field.device
      )
      self._blocked = torch.ones_like(self._field, dtype=torch.bool)
    self._field[ids] = plan
    self._blocked[ids] = ~torch.isfinite(field)
    if self.cfg.uphill_speed is not None:
      # The tile's ground height on the field's grid (``ground_grade``).
      offsets, _ = g._tile_cells()
      xy = g.tile_center_w[ids][:, None, None, :] + offsets  # [K, M, M, 2] world
      height = g._static_surface(xy)[0]
      if self._height is None:
        self._height = torch.full_like(self._field, math.nan)
      self._height[ids] = height
    self._dirty[ids] = False

  def _search_reference(self, pos: torch.Tensor) -> torch.Tensor:
    """[B, T, 2] the search's plan at the roll-out times, tile frame; plans again
    for the envs whose plan is old, strayed from or missing (``SearchCfg``)."""
    from focusnav.locomotion.search import (
      clear_cells,
      free_cells,
      lead_in,
      reference_at,
      search,
      step_dt,
      swept_cells,
    )

    sc, g = self.cfg.search, self.goal
    cell, half = g.cfg.metric_cell, g.cfg.tile_half
    dt = step_dt(sc, cell)
    k = int(math.ceil(sc.horizon / dt))
    if self._plan is not None:
      now = torch.zeros(1, device=pos.device)
      here = reference_at(self._plan, dt, self._plan_age, now)[:, 0]
      strayed = (here - pos).norm(dim=-1) > sc.replan_gap
    else:
      strayed = torch.ones_like(self._dirty)
    due = (self._plan_age >= sc.replan_every - 1e-6) | strayed
    ids = due.nonzero().squeeze(-1)
    if ids.numel():
      lead = sc.lead_steps
      u = torch.arange(sc.substeps + 1, device=pos.device) / sc.substeps
      t = ((torch.arange(k, device=pos.device)[:, None] + u + lead) * dt).reshape(-1)
      centres = self.obstacle_tracks(t)[ids]  # [I, O, K U, 2]
      centres = centres.reshape(*centres.shape[:2], k, sc.substeps + 1, 2)
      m = self._field.shape[-1]
      swept = swept_cells(sc, centres, self.radius[ids], m, cell, half, dt)
      goal = g.goal_w[ids, :2] - g.tile_center_w[ids]
      start = pos[ids]
      blocked = self._blocked[ids]
      wide = clear_cells(sc, blocked, cell)  # the same for either start
      if lead:
        # Where the robot's velocity takes it first; from there if that is free.
        v = self.driver.robot.data.root_link_lin_vel_w[ids, :2]
        ahead = lead_in(start, v, dt, lead)
        free = free_cells(sc, blocked, start, goal, cell, half, wide)
        cell_of = ((ahead[:, -1] + half) / cell).floor().long().clamp(0, m - 1)
        rows = torch.arange(len(ids), device=pos.device)
        ok = free[rows, cell_of[:, 0], cell_of[:, 1]]
        ahead = torch.where(ok[:, None, None], ahead, start[:, None].expand_as(ahead))
        start = ahead[:, -1]
      free = free_cells(sc, blocked, start, goal, cell, half, wide)
      out = search(sc, free, self._field[ids], cell, half, start, goal,
                   self.cfg.arrive_radius, k, swept)  # fmt: skip
      path = out["path"]
      if lead:
        path = torch.cat([ahead[:, :-1], path], dim=1)[:, : k + 1]
      if self._plan is None:
        self._plan = torch.zeros(self.base.num_envs, k + 1, 2, device=pos.device)
      self._plan[ids] = path
      self._plan_age[ids] = 0.0
    return reference_at(self._plan, dt, self._plan_age, self.times)

  def plan(self) -> torch.Tensor:
    """[B, 3] this step's command."""
    g = self.goal
    data = self.driver.robot.data
    centre = g.tile_center_w
    if bool(self._dirty.any()):
      self._rebuild(self._dirty.nonzero().squeeze(-1))
    field = self._field
    pos = data.root_link_pos_w[:, :2] - centre
    yaw = yaw_of(data.root_link_quat_w)
    grade = steep = None
    if self._height is not None:
      half, cell = g.cfg.tile_half, g.cfg.metric_cell
      grade = ground_grade(
        self._height, pos, yaw, half, cell, self.cfg.grade_reach, self.cfg.grade_window
      )
      steep = ground_steepness(self._height, pos, half, cell)
    velocity = None
    if self.cfg.response_lag is not None:
      velocity = yaw_frame_velocity(data, yaw)  # ``lagged_rollout``'s start
    reference = None
    if self.cfg.search is not None and self.obstacles:
      reference = self._search_reference(pos)
      self._plan_age += self.base.step_dt
    cmd = plan_command(
      self.cfg,
      pos,
      yaw,
      g.goal_w[:, :2] - centre,
      field,
      g.cfg.tile_half,
      g.cfg.metric_cell,
      self.obstacle_tracks(),
      self.radius,
      g.time_remaining,
      self.prev,
      self.base.step_dt,
      self.candidates,
      self._blocked,
      self.memory,
      reference,
      None if reference is None else torch.ones_like(self._dirty),
      grade,
      steep,
      velocity,
    )
    self.prev = cmd
    self.last_command = cmd
    return cmd

  @torch.no_grad()
  def act(self, obs) -> torch.Tensor:
    del obs  # privileged state only, read from the simulator and the goal command
    assert self.driver is not None, "bind(env) first"
    return self.driver.actions(self.plan())

  def reset(self, dones: torch.Tensor) -> None:
    """Forget the envs of ``dones`` [B] (on any device: ``focusnav gait`` hands CPU
    dones to a policy whose state lives on the env's device)."""
    if self.driver is not None:
      self.driver.reset(dones)
      done = dones.bool().to(self.prev.device)
      self.prev = torch.where(done[:, None], torch.zeros_like(self.prev), self.prev)
      if "offset" in self.memory:
        off = self.memory["offset"]
        self.memory["offset"] = torch.where(done, torch.zeros_like(off), off)
      self._dirty |= done.to(self._dirty.device)  # new goals, new fields
      age = getattr(self, "_plan_age", None)
      if age is not None:
        age[done.to(age.device)] = math.inf  # plan again

  __call__ = act
