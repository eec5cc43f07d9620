"""The student's simulated LiDAR (Livox MID-360) and depth camera (RealSense D435i).

Both are mjlab ``RayCastSensor``s, so they share the scene's BVH and ``sim.sense()``
(one CUDA graph on GPU) with the privileged map rays, and hit terrain, pillars and
moving obstacles at their current pose (eq. 4: each ray is moved into a geom's frame,
intersected, moved back — what ``mujoco_warp.rays`` does). The robot's own geoms are
outside the cast geom groups unless ``self_occlusion`` adds its collision group.

Rates are decoupled from the policy: a sensor casts only on its own frames (10 Hz
LiDAR, 30 Hz depth by default, on the policy clock ``policy_dt``) and holds its last
frame in between; on other steps its rays start far above the world pointing up, which
the BVH rejects at the root. A reset env casts on its next step so it never sees the
world from where it was before. Delivered frames go through one ``DelayLine`` per
sensor (latency and holding).

The configs are plain data: the LiDAR's ``pattern`` is a ``Mid360PatternCfg`` and the
camera's a ``PinholeCfg``; the runtime pattern and ray tables are built at
``initialize``.

Each frame is cast through a per-env perturbed mount along jittered directions; the
delivered data pair the noisy ranges with the nominal directions and the nominal mount
pose at capture time (see ``focusnav.sensors.noise``), ``latency_frames`` old.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
import warp as wp
from mjlab.sensor import ObjRef, RayCastSensor, RayCastSensorCfg

from focusnav.geom_groups import OBSTACLE_GROUPS, ROBOT_COLLISION_GROUP, TERRAIN_GROUP
from focusnav.grid import BevGridCfg
from focusnav.robots.g1 import D435_MOUNT, MID360_MOUNT, TORSO_BODY
from focusnav.sensors.delay_line import DelayLine, FrameField
from focusnav.sensors.lidar_pattern import Mid360Pattern, Mid360PatternCfg
from focusnav.sensors.mount import frame_due, urdf_rpy_matrix
from focusnav.sensors.noise import (
  SensorNoiseCfg,
  jitter_directions,
  noisy_ranges,
  small_rotation,
)
from focusnav.sensors.pinhole import PinholeCfg, intrinsics, ray_directions
from focusnav.sensors.point_cloud import lidar_frame_cloud

_IDLE_Z = 1.0e6
"""Idle rays start this high and point up: outside every bounding box."""


@dataclass
class LidarData:
  hit_pos_w: torch.Tensor
  """[B, N] x 3: returns, world frame [m], from the nominal mount pose at capture."""
  valid: torch.Tensor
  """[B, N] bool: the ray returned within range (after dropout)."""
  distances: torch.Tensor
  """[B, N] measured range [m], -1 without a return."""
  sensor_pos_w: torch.Tensor
  """[B, 3] nominal sensor position at capture, world frame [m]."""
  sensor_rot_w: torch.Tensor
  """[B, 3, 3] nominal sensor orientation at capture (columns: sensor axes in world)."""
  frame: torch.Tensor
  """[B] int64 index of the delivered frame (-1 before the first)."""
  cloud_w: torch.Tensor
  """[B, M, 3] the frame's returns voxel-downsampled (one centroid per voxel), world
  frame [m]."""
  cloud_valid: torch.Tensor
  """[B, M] bool."""


@dataclass
class DepthData:
  depth: torch.Tensor
  """[B, H, W] z-depth [m], 0 where invalid (outside [min_range, max_range])."""
  intrinsics: torch.Tensor
  """[3, 3] K of the optical frame (x right, y down, z forward)."""
  cam_pos_w: torch.Tensor
  """[B, 3] nominal camera position at capture, world frame [m]."""
  cam_rot_w: torch.Tensor
  """[B, 3, 3] nominal camera-link orientation at capture (x forward, y left, z up)."""
  frame: torch.Tensor
  """[B] int64 index of the delivered frame (-1 before the first)."""


@dataclass(kw_only=True)
class _ScanningSensorCfg(RayCastSensorCfg):
  frame: ObjRef = field(
    default_factory=lambda: ObjRef(type="body", name=TORSO_BODY, entity="robot")
  )
  ray_alignment: str = "base"
  mount: tuple[tuple[float, float, float], tuple[float, float, float]]
  """(xyz [m], rpy [rad]) of the sensor in the ``frame`` body."""
  rate_hz: float
  policy_dt: float = 0.02
  """Env step [s] (the clock the rate runs on); the task sets it."""
  noise: SensorNoiseCfg = field(default_factory=SensorNoiseCfg)
  self_occlusion: bool = False
  """Let rays hit the robot's own collision geoms (other than the mount body)."""
  include_geom_groups: tuple[int, ...] | None = (TERRAIN_GROUP, *OBSTACLE_GROUPS)
  exclude_parent_body: bool = True
  seed: int = 0

  def __post_init__(self) -> None:
    if self.rate_hz <= 0 or self.policy_dt <= 0:
      raise ValueError(f"{self.name}: rate_hz and policy_dt must be positive")
    if self.self_occlusion and ROBOT_COLLISION_GROUP not in (
      self.include_geom_groups or ()
    ):
      self.include_geom_groups = (
        *(self.include_geom_groups or ()),
        ROBOT_COLLISION_GROUP,
      )


class _ScanningSensor(RayCastSensor):
  """Decimated, noisy casting with frame holding; subclasses turn ranges into data."""

  cfg: _ScanningSensorCfg

  shared_origin = True
  """Every ray of an env starts at the sensor's origin: the MuJoCo C backend casts
  such sensors on its workers (``focusnav.sim.mujoco_c.sensing``)."""

  def _nominal_directions(self) -> torch.Tensor:
    """[N, 3] ray directions in the sensor frame for the frame being cast."""
    raise NotImplementedError

  def initialize(self, mj_model, model, data, device: str) -> None:
    super().initialize(mj_model, model, data, device)
    n_env = data.nworld
    xyz, rpy = self.cfg.mount
    self._mount_pos = torch.tensor(xyz, dtype=torch.float32, device=device)
    self._mount_rot = urdf_rpy_matrix(rpy).to(device)
    self._pos_err = torch.zeros(n_env, 3, device=device)
    self._rot_err = torch.eye(3, device=device).repeat(n_env, 1, 1)
    self._gen = torch.Generator(device=device).manual_seed(self.cfg.seed)
    self._sense_calls = 0
    self._frames_cast = 0
    self._pending = torch.ones(n_env, dtype=torch.bool, device=device)
    self._due = torch.zeros(n_env, dtype=torch.bool, device=device)
    self._body_id = self._frame_infos[0][2]
    self._idle_written = False
    self._resample_extrinsics(torch.arange(n_env, device=device))

  def reseed(self, seed: int) -> None:
    """Restart the noise generator and the frame schedule (the scan pattern's phase):
    the frames that follow depend on ``seed`` alone (datasets, shard by shard)."""
    self._gen.manual_seed(seed)
    self._sense_calls = 0
    self._frames_cast = 0
    self._resample_extrinsics(
      torch.arange(self._pending.shape[0], device=self._pending.device)
    )

  # -- schedule ------------------------------------------------------------------

  def _global_frame_due(self) -> bool:
    """Whether the policy step of this ``sense()`` call starts a new sensor frame."""
    return frame_due(self._sense_calls, self.cfg.rate_hz, self.cfg.policy_dt)

  def reset(self, env_ids: torch.Tensor | slice | None = None) -> None:
    super().reset(env_ids)
    if not hasattr(self, "_pending"):
      return
    ids = (
      torch.arange(self._pending.shape[0], device=self._pending.device)
      if env_ids is None or isinstance(env_ids, slice)
      else env_ids
    )
    self._pending[ids] = True
    self._resample_extrinsics(ids)
    self._frames.clear(ids)

  def _resample_extrinsics(self, ids: torch.Tensor) -> None:
    n = self.cfg.noise
    k = len(ids)
    if k == 0:
      return
    dev = self._pos_err.device
    pos = torch.randn(k, 3, generator=self._gen, device=dev) * n.extrinsic_pos_std
    rot = torch.randn(k, 3, generator=self._gen, device=dev)
    self._pos_err[ids] = pos
    self._rot_err[ids] = small_rotation(rot * math.radians(n.extrinsic_rot_std_deg))

  # -- casting -------------------------------------------------------------------

  def _body_pose(self) -> tuple[torch.Tensor, torch.Tensor]:
    pos = self._data.xpos[:, self._body_id]
    mat = self._data.xmat[:, self._body_id].view(-1, 3, 3)
    return pos, mat

  def prepare_rays(self) -> None:
    self._sense_calls += 1
    global_due = self._global_frame_due()
    self._due = self._pending | global_due
    if global_due:
      self._frames_cast += 1
    self._pending[:] = False
    b, n = self._due.shape[0], self._num_rays
    pnt = wp.to_torch(self._ray_pnt).view(b, n, 3)
    vec = wp.to_torch(self._ray_vec).view(b, n, 3)
    if not self._due.any():
      if not self._idle_written:  # no env casts this step: idle rays, once
        pnt.zero_()
        pnt[..., 2] = _IDLE_Z
        vec.zero_()
        vec[..., 2] = 1.0
        self._idle_written = True
      return
    self._idle_written = False
    body_pos, body_rot = self._body_pose()
    # True mount (perturbed) for the cast, nominal mount for what is reported.
    true_rot = body_rot @ self._mount_rot @ self._rot_err  # [B, 3, 3]
    true_pos = (
      body_pos + (body_rot @ (self._mount_pos + self._pos_err).unsqueeze(-1))[..., 0]
    )
    self._nominal_rot = body_rot @ self._mount_rot
    self._nominal_pos = body_pos + body_rot @ self._mount_pos
    self._dirs_s = self._nominal_directions()  # [N, 3]
    dirs = self._dirs_s.expand(b, n, 3)
    if self.cfg.noise.enabled:
      dirs = jitter_directions(dirs, self.cfg.noise.angle_std_deg, self._gen)
    dirs_w = torch.einsum("bij,bnj->bni", true_rot, dirs)
    origins = true_pos.unsqueeze(1).expand(b, n, 3)
    idle = ~self._due[:, None, None]
    up = dirs_w.new_tensor([0.0, 0.0, 1.0])
    pnt.copy_(torch.where(idle, up * _IDLE_Z, origins))
    vec.copy_(torch.where(idle, up, dirs_w))
    self._cached_world_origins = pnt
    self._cached_world_rays = vec
    self._cached_frame_pos = body_pos.unsqueeze(1)
    self._cached_frame_mat = body_rot.unsqueeze(1)

  def measured_ranges(self) -> torch.Tensor:
    """[B, N] noisy ranges of this cast (-1 without a return)."""
    dist = wp.to_torch(self._ray_dist).clone()
    dist = torch.where(
      (dist < self._min_range) | (dist > self.cfg.max_distance),
      torch.full_like(dist, -1.0),
      dist,
    )
    if self.cfg.noise.enabled:
      dist = noisy_ranges(dist, self.cfg.noise, self._gen)
    return dist

  _min_range: float = 0.0

  def _frame_index(self) -> int:
    """Index of the frame being cast."""
    return max(self._frames_cast - 1, 0)

  def _compute_data(self):
    raise NotImplementedError


@dataclass(kw_only=True)
class LidarSensorCfg(_ScanningSensorCfg):
  """Livox MID-360 on the G1 torso (upside down), 10 Hz, 0.1-40 m."""

  name: str = "lidar"
  mount: tuple[tuple[float, float, float], tuple[float, float, float]] = MID360_MOUNT
  rate_hz: float = 10.0
  min_range: float = 0.1
  max_distance: float = 40.0
  pattern: Mid360PatternCfg = field(default_factory=Mid360PatternCfg)
  """The scan pattern (procedural or a recorded file)."""
  voxel_size: float = 0.1
  """Voxel side of the per-frame downsampling of the returns [m]."""
  cloud_max_points: int = 4096
  """Downsampled points kept per frame (nearest the sensor first)."""
  grid: BevGridCfg = field(default_factory=BevGridCfg)
  """The grid the cloud is cropped to (in a task, the env's ``grid``): only returns
  within its reach of the sensor (plus 1 m for the sensor's offset from the base as
  the torso moves) are downsampled."""

  @property
  def cloud_radius(self) -> float:
    """Horizontal distance from the sensor within which returns are kept [m]."""
    return self.grid.reach + 1.0

  def build(self) -> LidarSensor:
    return LidarSensor(self)


class LidarSensor(_ScanningSensor):
  cfg: LidarSensorCfg

  def initialize(self, mj_model, model, data, device: str) -> None:
    super().initialize(mj_model, model, data, device)
    self._min_range = self.cfg.min_range
    self._scan = Mid360Pattern(self.cfg.pattern)
    n, m = self._num_rays, self.cfg.cloud_max_points
    eye = torch.eye(3)
    self._frames = DelayLine(
      self.cfg.noise.latency_frames,
      data.nworld,
      {
        "hits": FrameField((n, 3)),
        "valid": FrameField((n,), torch.bool, False),
        "dist": FrameField((n,), fill=-1.0),
        "pos": FrameField((3,)),
        "rot": FrameField((3, 3), fill=eye),
        "frame": FrameField((), torch.long, -1),
        "cloud": FrameField((m, 3)),
        "cloud_ok": FrameField((m,), torch.bool, False),
      },
      device,
    )
    self._dir_cache: tuple[int, torch.Tensor] | None = None

  @property
  def pattern(self) -> Mid360Pattern:
    return self._scan

  def _nominal_directions(self) -> torch.Tensor:
    frame = self._frame_index()
    if self._dir_cache is None or self._dir_cache[0] != frame:
      self._dir_cache = (frame, self._scan.directions(frame).to(self._pos_err.device))
    return self._dir_cache[1]

  def postprocess_rays(self) -> None:
    due = self._due
    if due.any():
      dist = self.measured_ranges()
      valid = dist >= 0
      rel = dist.clamp(min=0).unsqueeze(-1) * self._dirs_s  # [B, N, 3] sensor frame
      hits = self._nominal_pos.unsqueeze(1) + torch.einsum(
        "bij,bnj->bni", self._nominal_rot, rel
      )
      cloud, cloud_ok = lidar_frame_cloud(
        hits[due],
        valid[due],
        self._nominal_pos[due],
        self.cfg.cloud_radius,
        self.cfg.voxel_size,
        self.cfg.cloud_max_points,
      )
      self._frames.push(
        due,
        hits=hits[due],
        valid=valid[due],
        dist=dist[due],
        pos=self._nominal_pos[due],
        rot=self._nominal_rot[due],
        frame=torch.full_like(dist[due, 0], self._frame_index(), dtype=torch.long),
        cloud=cloud,
        cloud_ok=cloud_ok,
      )
    self._invalidate_cache()

  def _compute_data(self) -> LidarData:
    f = self._frames.read()
    return LidarData(
      hit_pos_w=f["hits"],
      valid=f["valid"],
      distances=f["dist"],
      sensor_pos_w=f["pos"],
      sensor_rot_w=f["rot"],
      frame=f["frame"],
      cloud_w=f["cloud"],
      cloud_valid=f["cloud_ok"],
    )


@dataclass(kw_only=True)
class DepthCameraSensorCfg(_ScanningSensorCfg):
  """RealSense D435i depth stream on the G1 torso (pitched down), 30 Hz."""

  name: str = "depth"
  mount: tuple[tuple[float, float, float], tuple[float, float, float]] = D435_MOUNT
  rate_hz: float = 30.0
  pattern: PinholeCfg = field(default_factory=PinholeCfg)
  """The camera: resolution, field of view and valid depth range."""

  def __post_init__(self) -> None:
    super().__post_init__()
    # Cast a little beyond the valid range so that too-far returns read invalid.
    self.max_distance = max(self.max_distance, 2 * self.pattern.max_range)

  def build(self) -> DepthCameraSensor:
    return DepthCameraSensor(self)


class DepthCameraSensor(_ScanningSensor):
  cfg: DepthCameraSensorCfg

  def initialize(self, mj_model, model, data, device: str) -> None:
    super().initialize(mj_model, model, data, device)
    cam = self.cfg.pattern
    dirs, scale = ray_directions(cam)
    self._dirs = dirs.to(device)
    self._scale = scale.to(device)
    self._k = intrinsics(cam).to(device)
    self._frames = DelayLine(
      self.cfg.noise.latency_frames,
      data.nworld,
      {
        "depth": FrameField((cam.height, cam.width)),
        "pos": FrameField((3,)),
        "rot": FrameField((3, 3), fill=torch.eye(3)),
        "frame": FrameField((), torch.long, -1),
      },
      device,
    )

  def _nominal_directions(self) -> torch.Tensor:
    return self._dirs

  def postprocess_rays(self) -> None:
    due = self._due
    if due.any():
      cam = self.cfg.pattern
      dist = self.measured_ranges()
      depth = torch.where(dist >= 0, dist * self._scale, torch.zeros_like(dist))
      depth = torch.where(
        (depth >= cam.min_range) & (depth <= cam.max_range),
        depth,
        torch.zeros_like(depth),
      ).view(-1, cam.height, cam.width)
      self._frames.push(
        due,
        depth=depth[due],
        pos=self._nominal_pos[due],
        rot=self._nominal_rot[due],
        frame=torch.full_like(dist[due, 0], self._frame_index(), dtype=torch.long),
      )
    self._invalidate_cache()

  def _compute_data(self) -> DepthData:
    f = self._frames.read()
    return DepthData(
      depth=f["depth"],
      intrinsics=self._k,
      cam_pos_w=f["pos"],
      cam_rot_w=f["rot"],
      frame=f["frame"],
    )


def depth_points_w(data: DepthData) -> tuple[torch.Tensor, torch.Tensor]:
  """Back-project a depth frame (eq. 5) into the world: [B, H*W, 3] and valid [B, H*W]."""
  from focusnav.sensors.pinhole import depth_to_world

  return depth_to_world(data.depth, data.intrinsics, data.cam_pos_w, data.cam_rot_w)
