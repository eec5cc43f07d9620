"""The sim2sim robot: an exported scene in plain MuJoCo behind ``RobotInterface``.

No mjlab and no Warp: the G1 runs under its position actuators (PD at the physics
period) in ``mujoco``'s C library; the moving obstacles are mocap bodies driven along
their recorded tracks; the LiDAR and the depth camera are cast with
``mujoco.mj_multiRay`` through the pure scan-pattern and pinhole modules
(``focusnav.sensors``), on the same frame schedule as in training. A policy reaches
it only through the ``RobotInterface`` readings and ``write_joint_targets``
(``focusnav.deploy.controller``), as it would reach a G1.

Differences from the training simulator, by design: no sensor noise (the runtime is
the "real" robot, its sensors exact), and each episode's frame schedule starts at its
reset.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field

import mujoco
import numpy as np
import torch

from focusnav.deploy.episode_metrics import EpisodeMeter
from focusnav.deploy.metadata import DeployMetadata, pattern_hash
from focusnav.deploy.robot import (
  DepthImage,
  ImuReading,
  JointState,
  LidarScan,
  Odometry,
)
from focusnav.deploy.safety import SafetyStop, tilt_deg
from focusnav.deploy.scene import SceneEpisode, SceneInfo
from focusnav.geom_groups import OBSTACLE_GROUPS, PILLAR_GROUP, TERRAIN_GROUP
from focusnav.obstacles.trajectories import triangle_wave
from focusnav.sensors.lidar_pattern import Mid360Pattern, Mid360PatternCfg
from focusnav.sensors.mount import frame_due, urdf_rpy_matrix
from focusnav.sensors.pinhole import PinholeCfg, ray_directions

ROBOT_PREFIX = "robot/"
IMU_GYRO = "robot/imu_ang_vel"
"""The G1's gyro (the training ``base_ang_vel`` term reads the same sensor)."""
FAR_GROUP = 5
"""Geom group of the static geoms a cast leaves out (``cull``)."""
PARK_Z = -20.0


def _geomgroup(groups) -> np.ndarray:
  mask = np.zeros(6, dtype=np.uint8)
  mask[list(groups)] = 1
  return mask


@dataclass
class _SensorModel:
  """One ray-cast sensor of the runtime."""

  name: str
  rate_hz: float
  mount_pos: np.ndarray
  """[3] in the mount body's frame [m]."""
  mount_rot: np.ndarray
  """[3, 3] sensor axes in the mount body's frame."""
  min_range: float
  max_range: float
  """Cast cutoff [m]."""
  reach: float
  """Horizontal distance from the sensor beyond which nothing it casts is used [m]."""
  frames: int = 0
  pos: np.ndarray = field(default_factory=lambda: np.zeros(3))
  rot: np.ndarray = field(default_factory=lambda: np.eye(3))
  stamp: float = -math.inf


class SimRobot:
  """An exported scene as a robot (``focusnav.deploy.robot.RobotInterface``).

  Args:
    model: The scene's ``MjModel`` (``focusnav.deploy.scene.load_scene``); the robot
      works on its own copy (episodes write randomised entries and cast groups).
    info: The scene's episodes and settings.
    meta: The policy's deploy metadata (joints, periods, sensors).
    fields: Geodesic fields by episode (``load_scene``), for the traverse rate.
    cull: Leave out of each cast the static geoms that cannot matter to it: for the
      LiDAR those wholly beyond the cloud's crop radius around the sensor
      (horizontally; a ray's horizontal distance from its origin only grows, so such
      a geom can only return or hide points that the crop drops), for the depth
      camera those beyond its cast cutoff. The cloud is unchanged; the raw LiDAR scan
      then holds no returns beyond the crop radius. False casts against the whole
      world.
  """

  def __init__(
    self,
    model: mujoco.MjModel,
    info: SceneInfo,
    meta: DeployMetadata,
    fields: dict[int, np.ndarray] | None = None,
    cull: bool = True,
  ) -> None:
    model = copy.deepcopy(model)
    self.model = model
    self.data = mujoco.MjData(model)
    self.info = info
    self.meta = meta
    self.fields = fields or {}
    self.cull = cull
    m = model
    self.decimation = int(round(meta.control_dt / m.opt.timestep))
    if abs(self.decimation * m.opt.timestep - meta.control_dt) > 1e-9:
      raise ValueError(
        f"control period {meta.control_dt} s is not a multiple of the scene's "
        f"physics step {m.opt.timestep} s"
      )
    if abs(m.opt.timestep - meta.physics_dt) > 1e-9:
      raise ValueError(
        f"the policy was trained at physics step {meta.physics_dt} s, the scene "
        f"steps {m.opt.timestep} s"
      )
    self._joint_q, self._joint_v, self._act, jids = [], [], [], []
    for name in meta.joint_names:
      jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, ROBOT_PREFIX + name)
      if jid < 0:
        raise ValueError(f"the scene has no joint {ROBOT_PREFIX + name}")
      jids.append(jid)
      self._joint_q.append(int(m.jnt_qposadr[jid]))
      self._joint_v.append(int(m.jnt_dofadr[jid]))
      acts = np.flatnonzero((m.actuator_trnid[:, 0] == jid) & (m.actuator_trntype == 0))
      if acts.size != 1:
        raise ValueError(f"joint {name}: expected one actuator, found {acts.size}")
      self._act.append(int(acts[0]))
    self._joint_q = np.array(self._joint_q)
    self._joint_v = np.array(self._joint_v)
    self._act = np.array(self._act)
    kp = m.actuator_gainprm[self._act, 0]
    if not np.allclose(kp, meta.kp, rtol=1e-6):
      raise ValueError("the scene's actuator gains are not the policy's (kp)")
    self.joint_lower = m.jnt_range[jids, 0].copy()
    """[J] joint limits, action order [rad]."""
    self.joint_upper = m.jnt_range[jids, 1].copy()
    base = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, ROBOT_PREFIX + "pelvis")
    free = [j for j in range(m.njnt) if m.jnt_bodyid[j] == base]
    if not free or m.jnt_type[free[0]] != mujoco.mjtJoint.mjJNT_FREE:
      raise ValueError("the scene's robot has no floating base on robot/pelvis")
    self.base_body = base
    self._free_q = int(m.jnt_qposadr[free[0]])
    self._free_v = int(m.jnt_dofadr[free[0]])
    gyro = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, IMU_GYRO)
    if gyro < 0:
      raise ValueError(f"the scene has no sensor {IMU_GYRO}")
    self._gyro = slice(int(m.sensor_adr[gyro]), int(m.sensor_adr[gyro]) + 3)
    self._sensors: dict[str, _SensorModel] = {}
    self._mount_body: dict[str, int] = {}
    self._setup_sensors(meta)
    self._cast_mask = _geomgroup((TERRAIN_GROUP, *OBSTACLE_GROUPS))
    self._terrain_mask = _geomgroup((TERRAIN_GROUP,))
    self._group0 = m.geom_group.copy()
    static = (m.body_weldid[m.geom_bodyid] == 0) & (m.body_mocapid[m.geom_bodyid] < 0)
    self._cullable = np.flatnonzero(
      static
      & np.isin(self._group0, (TERRAIN_GROUP, PILLAR_GROUP))
      & (m.geom_type != mujoco.mjtGeom.mjGEOM_PLANE)
    )
    """Static terrain and pillar geoms (planes are unbounded)."""
    self._model0 = {}
    """Field -> compiled values of the entries an episode randomised."""
    robot_bodies = [
      b
      for b in range(m.nbody)
      if mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b).startswith(ROBOT_PREFIX)
    ]
    self._robot_geom = np.isin(m.geom_bodyid, robot_bodies)
    self._obstacle_geom = np.isin(m.geom_group, OBSTACLE_GROUPS)
    illegal = [
      mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, ROBOT_PREFIX + b)
      for b in info.illegal_bodies
    ]
    self._illegal_geom = np.isin(m.geom_bodyid, illegal)
    self._terrain_geom = m.geom_group == TERRAIN_GROUP
    self.episode: SceneEpisode | None = None
    self._bias = np.zeros(len(meta.joint_names))
    self._tracks: list[tuple] = []
    """Per moving obstacle: (mocap id, start [2], end [2], phase rate [1/s], phase at
    the start, fallback bottom z, footprint [F, 2])."""

  def _setup_sensors(self, meta: DeployMetadata) -> None:
    m = self.model
    for name, cfg in (("lidar", meta.lidar), ("depth", meta.depth)):
      if not cfg:
        continue
      mount = meta.mounts[name]
      body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, ROBOT_PREFIX + mount.body)
      if body < 0:
        raise ValueError(f"the scene has no body {ROBOT_PREFIX + mount.body}")
      self._mount_body[name] = body
      rot = urdf_rpy_matrix(tuple(mount.rpy)).double().numpy()
      if name == "lidar":
        keys = {f for f in Mid360PatternCfg.__dataclass_fields__}
        pattern = Mid360PatternCfg(**{k: v for k, v in cfg.items() if k in keys})
        self.lidar_pattern = Mid360Pattern(pattern)
        want = cfg.get("pattern_sha256")
        if want and pattern_hash(self.lidar_pattern.directions(0)) != want:
          raise ValueError(
            "the LiDAR pattern built from the metadata is not the one the policy "
            "was trained with (pattern_sha256 differs; a recorded pattern file "
            "missing or changed?)"
          )
        lo, hi = cfg["min_range"], cfg["max_range"]
        reach = float(cfg.get("cloud_radius", hi))
      else:
        keys = {f for f in PinholeCfg.__dataclass_fields__}
        self.camera = PinholeCfg(**{k: v for k, v in cfg.items() if k in keys})
        dirs, scale = ray_directions(self.camera)
        self._depth_dirs = dirs.double().numpy()
        self._depth_scale = scale.double().numpy()
        lo, hi = 0.0, 2 * self.camera.max_range
        reach = hi
      self._sensors[name] = _SensorModel(
        name, float(cfg["rate_hz"]), np.array(mount.xyz, float), rot, lo, hi, reach
      )
    self._lidar_scan: LidarScan | None = None
    self._depth_image: DepthImage | None = None
    self._sense_calls = 0

  # -- episodes ------------------------------------------------------------------

  def start_episode(self, episode: SceneEpisode) -> None:
    """Reset to the episode's start state, physics and obstacle tracks; sense."""
    m, d = self.model, self.data
    for name, values in self._model0.items():  # undo the last episode's entries
      idx, v = values
      getattr(m, name).reshape(-1)[idx] = v
    self._model0 = {}
    for name, (idx, values) in episode.model_rows.items():
      arr = getattr(m, name).reshape(-1)
      idx = np.asarray(idx, dtype=np.int64)
      self._model0[name] = (idx, arr[idx].copy())
      arr[idx] = values
    mujoco.mj_resetData(m, d)
    if len(episode.qpos) != m.nq or len(episode.qvel) != m.nv:
      raise ValueError("the episode's start state does not fit the scene's model")
    d.qpos[:] = episode.qpos
    d.qvel[:] = episode.qvel
    self._bias = np.asarray(episode.encoder_bias or np.zeros(len(self._act)), float)
    d.ctrl[self._act] = d.qpos[self._joint_q]
    self._tracks = []
    for ob in episode.obstacles:
      body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, ob.body)
      if body < 0 or m.body_mocapid[body] < 0:
        raise ValueError(f"the scene has no mocap body {ob.body}")
      a, b = np.array(ob.start), np.array(ob.end)
      length = max(float(np.linalg.norm(b - a)), 1e-6)
      rim = np.asarray(ob.footprint, float)
      self._tracks.append((int(m.body_mocapid[body]), a, b, ob.speed / length,
                           ob.phase0, ob.ground_z, rim))  # fmt: skip
    self.episode = episode
    mujoco.mj_kinematics(m, d)  # the static geoms' poses, for the ground rays
    self._place_obstacles(0.0, standing=True)
    mujoco.mj_forward(m, d)
    for s in self._sensors.values():
      s.stamp = -math.inf
    self._sense_calls = 0
    self.sense(force=True)

  def _place_obstacles(self, t: float, standing: bool) -> None:
    d = self.data
    for mocap, a, b, rate, phase0, ground_z, rim in self._tracks:
      frac = float(triangle_wave(torch.tensor(phase0 + rate * t)))
      xy = a + frac * (b - a)
      if standing:
        z = ground_z if ground_z <= PARK_Z else self._ground_under(xy, rim, ground_z)
        d.mocap_pos[mocap, 2] = z
      d.mocap_pos[mocap, :2] = xy
      d.mocap_quat[mocap] = (1.0, 0.0, 0.0, 0.0)

  def _ground_under(self, xy: np.ndarray, rim: np.ndarray, fallback: float) -> float:
    """Highest terrain (group 0; pillars and void do not count) under a footprint."""
    best = -math.inf
    geomid = np.zeros(1, dtype=np.int32)
    down = np.array([0.0, 0.0, -1.0])
    for p in xy + rim:
      top = np.array([p[0], p[1], 50.0])
      dist = mujoco.mj_ray(
        self.model, self.data, top, down, self._terrain_mask, 1, -1, geomid
      )
      if dist >= 0:
        best = max(best, 50.0 - dist)
    return best if math.isfinite(best) else fallback

  # -- stepping ------------------------------------------------------------------

  @property
  def time(self) -> float:
    return float(self.data.time)

  def write_joint_targets(self, targets: np.ndarray) -> None:
    """[J] targets (action order) for the next control period."""
    self.data.ctrl[self._act] = np.asarray(targets, float) - self._bias

  def step(self) -> None:
    """One control period: the physics steps, the obstacles moving, then sensing."""
    m, d = self.model, self.data
    for _ in range(self.decimation):
      mujoco.mj_step(m, d)
      self._place_obstacles(d.time, standing=False)
    # The obstacles stand on the ground under them, found once per control period.
    self._place_obstacles(d.time, standing=True)
    mujoco.mj_forward(m, d)
    self.sense()

  def sense(self, force: bool = False) -> None:
    """Cast the sensors whose frame is due on this control step."""
    self._sense_calls += 1
    dt = self.meta.control_dt
    for s in self._sensors.values():
      if force or frame_due(self._sense_calls, s.rate_hz, dt):
        self._cast(s)

  def _sensor_pose(self, s: _SensorModel) -> tuple[np.ndarray, np.ndarray]:
    body = self._mount_body[s.name]
    pos = self.data.xpos[body]
    rot = self.data.xmat[body].reshape(3, 3)
    return pos + rot @ s.mount_pos, rot @ s.mount_rot

  def _cast(self, s: _SensorModel) -> None:
    pos, rot = self._sensor_pose(s)
    if s.name == "lidar":
      dirs_s = self.lidar_pattern.directions(s.frames).double().numpy()
    else:
      dirs_s = self._depth_dirs
    dist = self.cast(
      pos, dirs_s @ rot.T, s.max_range, self._mount_body[s.name],
      s.reach if self.cull else None,
    )  # fmt: skip
    s.frames += 1
    s.pos, s.rot, s.stamp = pos.copy(), rot.copy(), self.time
    if s.name == "lidar":
      ok = (dist >= s.min_range) & (dist <= s.max_range)
      points = dist[ok, None] * dirs_s[ok]
      self._lidar_scan = LidarScan(points, s.stamp, pos.copy(), rot.copy())
    else:
      cam = self.camera
      depth = np.where(dist >= 0, dist * self._depth_scale, 0.0)
      depth = np.where((depth >= cam.min_range) & (depth <= cam.max_range), depth, 0.0)
      self._depth_image = DepthImage(
        depth.reshape(cam.height, cam.width), s.stamp, pos.copy(), rot.copy()
      )

  def cast(
    self,
    origin: np.ndarray,
    dirs_w: np.ndarray,
    cutoff: float,
    exclude_body: int,
    reach: float | None = None,
  ) -> np.ndarray:
    """[N] ranges of rays from ``origin`` along world ``dirs_w`` [N, 3] against the
    terrain, the static and the moving obstacles (-1: no hit within ``cutoff``);
    static geoms wholly beyond ``reach`` horizontally are left out (see ``cull``)."""
    m = self.model
    if reach is not None:
      far = self.beyond(origin, reach)
      m.geom_group[far] = FAR_GROUP
    try:
      return self._multi_ray(origin, dirs_w, cutoff, exclude_body)
    finally:
      if reach is not None:
        m.geom_group[far] = self._group0[far]

  def beyond(self, origin: np.ndarray, reach: float) -> np.ndarray:
    """Ids of the static terrain and pillar geoms wholly beyond ``reach`` of
    ``origin`` horizontally [m] (what a cast with that reach leaves out)."""
    ids = self._cullable
    gap = np.linalg.norm(self.data.geom_xpos[ids, :2] - origin[:2], axis=-1)
    return ids[gap - self.model.geom_rbound[ids] > reach]

  def _multi_ray(self, origin, dirs_w, cutoff, exclude_body) -> np.ndarray:
    n = dirs_w.shape[0]
    vec = np.ascontiguousarray(dirs_w, dtype=np.float64).reshape(-1)
    dist = np.empty(n, dtype=np.float64)
    geomid = np.empty(n, dtype=np.int32)
    mujoco.mj_multiRay(
      self.model,
      self.data,
      np.asarray(origin, dtype=np.float64),
      vec,
      self._cast_mask,
      1,
      exclude_body,
      geomid,
      dist,
      None,
      n,
      cutoff,
    )
    return dist

  # -- RobotInterface ------------------------------------------------------------

  def now(self) -> float:
    return self.time

  def joint_state(self) -> JointState:
    d = self.data
    return JointState(
      d.qpos[self._joint_q] + self._bias, d.qvel[self._joint_v].copy(), self.time
    )

  def imu(self) -> ImuReading:
    d = self.data
    quat = d.qpos[self._free_q + 3 : self._free_q + 7].copy()
    return ImuReading(d.sensordata[self._gyro].copy(), quat, self.time)

  def lidar(self) -> LidarScan:
    if self._lidar_scan is None:
      raise RuntimeError("no LiDAR frame yet: start an episode first")
    return self._lidar_scan

  def depth(self) -> DepthImage:
    if self._depth_image is None:
      raise RuntimeError("no depth frame yet: start an episode first")
    return self._depth_image

  def odometry(self) -> Odometry:
    d = self.data
    q = self._free_q
    return Odometry(d.qpos[q : q + 3].copy(), d.qpos[q + 3 : q + 7].copy(), self.time)

  # -- what the episode metrics need -----------------------------------------------

  def base_velocity(self) -> tuple[np.ndarray, np.ndarray]:
    """(linear [3] world, angular [3] base frame) velocity of the pelvis."""
    v = self.data.qvel[self._free_v : self._free_v + 6]
    return v[:3].copy(), v[3:].copy()

  def contacts(self) -> tuple[bool, bool]:
    """(robot touches an obstacle, an illegal body touches the terrain)."""
    d = self.data
    if d.ncon == 0:
      return False, False
    g1 = d.contact.geom1[: d.ncon]
    g2 = d.contact.geom2[: d.ncon]
    robot1, robot2 = self._robot_geom[g1], self._robot_geom[g2]
    obstacle = (robot1 & self._obstacle_geom[g2]) | (robot2 & self._obstacle_geom[g1])
    illegal = (self._illegal_geom[g1] & self._terrain_geom[g2]) | (
      self._illegal_geom[g2] & self._terrain_geom[g1]
    )
    return bool(obstacle.any()), bool(illegal.any())


def run_episode(
  robot: SimRobot,
  controller,
  episode: SceneEpisode,
  field: np.ndarray,
  max_steps: int | None = None,
  on_step=None,
) -> dict:
  """One episode of ``controller`` (``focusnav.deploy.controller.Controller``) on
  ``robot``; returns its record (the metrics, how it ended, steps, wall time of the
  loop without ``on_step``).

  Ends as the training task ends it: a fall (base tilt past the limit), an illegal
  contact (pelvis or torso on the terrain), a blown-up or non-finite state, a safety
  stop of the controller, the time budget spent (a time-out), or, as the
  evaluation's, the goal reached.
  """
  from focusnav.deploy.controller import Goal, quat_rotate_inverse

  info = robot.info
  robot.start_episode(episode)
  controller.reset(Goal(np.asarray(episode.goal), episode.t_max))
  meter = EpisodeMeter(
    episode.goal, episode.tile_center, field, episode.geodesic0, info.control_dt,
    info.success_radius, info.tile_half, info.metric_cell, info.clearance,
  )  # fmt: skip
  # As the task's time-out: the episode's last state is the one at T_max.
  budget = max(1, int(math.ceil(episode.t_max / info.control_dt - 1e-6)))
  steps = budget if max_steps is None else min(budget, max_steps)
  reason = "time_out"
  wall = 0.0
  for k in range(1, steps + 1):
    tick = time.perf_counter()
    try:
      controller.step(robot)
    except SafetyStop as stop:
      reason = f"safety: {stop}"
      break
    robot.step()
    wall += time.perf_counter() - tick
    if on_step is not None:
      on_step(robot)
    d = robot.data
    if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
      reason = "nan"
      break
    quat = robot.imu().orientation
    obstacle, illegal = robot.contacts()
    failure = None
    if np.abs(d.qvel).max() > 1.0e3:
      failure = "blow_up"
    elif math.radians(tilt_deg(quat)) > info.fall_angle:
      failure = "fell_over"
    elif illegal:
      failure = "illegal_contact"
    _, ang = robot.base_velocity()
    gravity = quat_rotate_inverse(quat, np.array([0.0, 0.0, -1.0]))
    # Every state counts, a failure's last one too (not as an arrival), as the
    # task's metrics count the terminal state.
    meter.add(robot.odometry().position, gravity, ang, obstacle, failure is None)
    if failure is not None:
      reason = failure
      break
    if meter.reached:  # the evaluation's episodes end at arrival
      reason = "arrived"
      break
    if episode.t_max - k * info.control_dt <= 1e-6:
      break
  else:
    reason = "time_out" if max_steps is None or steps == budget else "max_steps"
  failed = reason not in ("time_out", "max_steps", "arrived")
  return {
    "episode": episode.episode,
    "episode_seed": episode.episode_seed,
    "tile": episode.tile,
    "steps": k,
    "end": reason,
    "wall_s": wall,
    **meter.finish(failed, k),
  }
