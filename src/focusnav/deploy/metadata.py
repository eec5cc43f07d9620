"""What a runtime needs to run an exported policy, without this repository's training
configs: the metadata that travels inside the ONNX file.

``DeployMetadata`` holds it as plain data (lists, floats, strings): the joints in
action order with their default positions, action scale and offset, PD gains and
effort limits; the control and physics periods; the policy's observation terms in
order with their sizes, scales and clipping; the goal command's definition; the LiDAR
pattern (its config and a hash of its first frame's directions), the depth camera
(config and intrinsics), both mounts and the BEV grid. ``metadata_from_env`` reads it
from a built env; ``write_metadata`` / ``read_metadata`` put it into an ONNX file's
``metadata_props`` (key ``focusnav``, JSON) and take it back out, refusing a file
without it or of another format version with a message that says so.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

FORMAT_VERSION = 2
"""2: joint limits and the LiDAR frame's voxel budget and crop radius added."""
METADATA_KEY = "focusnav"


@dataclass
class ObservationTerm:
  """One term of a policy input, in the order the policy reads it."""

  group: str
  """Observation group (``student``; the oracle's ``actor`` (``teacher`` in a student
  task) and ``maps``)."""
  name: str
  shape: list[int]
  """Per-env shape of the term."""
  scale: float | list[float] | None = None
  clip: list[float] | None = None
  """[low, high], or None."""
  history: int = 0
  """Frames of the term the policy reads at once (0: the current one only): then
  ``shape`` is ``[history * frame size]``, oldest frame first, and a new episode
  starts with its first frame repeated (mjlab's observation history)."""


@dataclass
class SensorMount:
  body: str
  """Body the sensor is fixed to (the G1's torso)."""
  xyz: list[float]
  """Position in the body frame [m]."""
  rpy: list[float]
  """URDF roll, pitch, yaw in the body frame [rad]."""


@dataclass
class DeployMetadata:
  """Everything a runtime needs besides the network (see the module docstring)."""

  task: str
  policy: str
  """``student`` or ``oracle``."""
  joint_names: list[str]
  """Joints in action order."""
  default_joint_pos: list[float]
  """[rad], action order."""
  action_scale: list[float]
  action_offset: list[float]
  """Joint target = action * scale + offset [rad], action order."""
  kp: list[float]
  """PD stiffness [N m / rad], action order."""
  kd: list[float]
  """PD damping [N m s / rad], action order."""
  effort_limit: list[float]
  """[N m], action order."""
  joint_lower: list[float]
  """[rad], action order: targets are clipped to [joint_lower, joint_upper]."""
  joint_upper: list[float]
  control_dt: float
  """Policy period [s]."""
  physics_dt: float
  """Physics period [s]."""
  observations: list[ObservationTerm]
  command: dict
  """The goal command's config (c_t = relative goal x, y in the yaw frame [m],
  heading error [rad], remaining time [s])."""
  lidar: dict = field(default_factory=dict)
  """The LiDAR's config (pattern, rate, ranges, voxel) and ``pattern_sha256``."""
  depth: dict = field(default_factory=dict)
  """The camera's config (resolution, field of view, range, rate) and ``intrinsics``."""
  mounts: dict[str, SensorMount] = field(default_factory=dict)
  grid: dict = field(default_factory=dict)
  """The BEV grid (``focusnav.grid.BevGridCfg`` fields)."""
  format_version: int = FORMAT_VERSION

  def to_json(self) -> str:
    return json.dumps(dataclasses.asdict(self), sort_keys=True)

  @staticmethod
  def from_json(text: str) -> DeployMetadata:
    """Parse metadata written by ``to_json``; a clear error on anything else."""
    try:
      raw = json.loads(text)
    except json.JSONDecodeError as err:
      raise ValueError(f"deploy metadata is not JSON: {err}") from err
    if not isinstance(raw, dict):
      raise ValueError("deploy metadata must be a JSON object")
    version = raw.get("format_version")
    if version != FORMAT_VERSION:
      raise ValueError(
        f"deploy metadata format {version!r}; this focusnav reads {FORMAT_VERSION}"
      )
    names = {f.name for f in dataclasses.fields(DeployMetadata)}
    missing = sorted(n for n in names if n not in raw and _required(n))
    unknown = sorted(set(raw) - names)
    if missing or unknown:
      raise ValueError(f"deploy metadata: missing {missing}, unknown {unknown}")
    raw["observations"] = [ObservationTerm(**t) for t in raw["observations"]]
    raw["mounts"] = {k: SensorMount(**v) for k, v in raw.get("mounts", {}).items()}
    meta = DeployMetadata(**raw)
    n = len(meta.joint_names)
    per_joint = ("default_joint_pos", "action_scale", "action_offset", "kp", "kd",
                 "joint_lower", "joint_upper")  # fmt: skip
    for name in per_joint:
      if len(getattr(meta, name)) != n:
        raise ValueError(f"deploy metadata: {name} has {len(getattr(meta, name))} "
                         f"entries for {n} joints")  # fmt: skip
    return meta


def _required(name: str) -> bool:
  f = {f.name: f for f in dataclasses.fields(DeployMetadata)}[name]
  return f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING


def _plain(cfg) -> dict:
  """A config dataclass as JSON-safe data."""
  return json.loads(json.dumps(dataclasses.asdict(cfg), default=str))


def _per_joint(value, n: int) -> list[float]:
  import torch

  if isinstance(value, torch.Tensor):
    return [float(v) for v in value.reshape(-1, n)[0]]
  return [float(value)] * n


def metadata_from_env(env, task: str, policy: str = "student") -> DeployMetadata:
  """Read the deploy metadata of ``policy`` from a built FocusNav env.

  Args:
    env: An mjlab ``ManagerBasedRlEnv`` of a FocusNav task.
    task: The task id it was built from.
    policy: ``student`` (cloud, proprioception, c_t) or ``oracle`` (proprioception,
      c_t, the privileged maps).
  """
  import mujoco
  import numpy as np

  from focusnav.sensors.pinhole import intrinsics
  from focusnav.tasks.nav.env_cfgs import DEPTH_SENSOR, GOAL, LIDAR_SENSOR

  if policy not in ("student", "oracle"):
    raise ValueError(f"policy must be 'student' or 'oracle', got {policy!r}")
  term = env.action_manager.get_term("joint_pos")
  names = list(term.target_names)
  n = len(names)
  m = env.sim.mj_model
  kp, kd, effort, lower, upper = [], [], [], [], []
  for name in names:
    jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"robot/{name}")
    limited = bool(m.jnt_limited[jid])
    lower.append(float(m.jnt_range[jid, 0]) if limited else -math.inf)
    upper.append(float(m.jnt_range[jid, 1]) if limited else math.inf)
    acts = np.flatnonzero((m.actuator_trnid[:, 0] == jid) & (m.actuator_trntype == 0))
    if acts.size != 1:
      raise ValueError(f"joint {name}: expected one position actuator, found {acts}")
    a = int(acts[0])
    kp.append(float(m.actuator_gainprm[a, 0]))
    kd.append(float(-m.actuator_biasprm[a, 2]))
    effort.append(float(m.actuator_forcerange[a, 1]))
  robot = env.scene["robot"]
  default = robot.data.default_joint_pos[0, term.target_ids]
  om = env.observation_manager
  # The oracle reads ``actor`` + ``maps``; in a student task its group is ``teacher``.
  actor = "actor" if "actor" in om.active_terms else "teacher"
  groups = ("student",) if policy == "student" else (actor, "maps")
  observations = []
  for group in groups:
    cfgs = om._group_obs_term_cfgs[group]
    for tname, dims, tcfg in zip(
      om.active_terms[group], om.group_obs_term_dim[group], cfgs, strict=True
    ):
      scale = tcfg.scale
      if scale is not None and not isinstance(scale, (int, float)):
        scale = [float(v) for v in scale]
      observations.append(
        ObservationTerm(
          group=group,
          name=tname,
          shape=[int(d) for d in dims],
          scale=scale,
          clip=None if tcfg.clip is None else [float(c) for c in tcfg.clip],
          history=int(tcfg.history_length),
        )
      )
  command = _plain(env.command_manager.get_term(GOAL).cfg)
  meta = DeployMetadata(
    task=task,
    policy=policy,
    joint_names=names,
    default_joint_pos=[float(v) for v in default],
    action_scale=_per_joint(term.scale, n),
    action_offset=_per_joint(term.offset, n),
    kp=kp,
    kd=kd,
    effort_limit=effort,
    joint_lower=lower,
    joint_upper=upper,
    control_dt=float(env.step_dt),
    physics_dt=float(env.physics_dt),
    observations=observations,
    command=command,
    grid=_plain(env.cfg.grid),
  )
  scene_sensors = env.scene.sensors
  if LIDAR_SENSOR in scene_sensors:
    lidar = env.scene[LIDAR_SENSOR]
    meta.lidar = {
      **_plain(lidar.cfg.pattern),
      "rate_hz": lidar.cfg.rate_hz,
      "min_range": lidar.cfg.min_range,
      "max_range": lidar.cfg.max_distance,
      "voxel_size": lidar.cfg.voxel_size,
      "cloud_max_points": lidar.cfg.cloud_max_points,
      "cloud_radius": lidar.cfg.cloud_radius,
      "pattern_sha256": pattern_hash(lidar.pattern.directions(0)),
    }
    meta.mounts["lidar"] = _mount(lidar.cfg)
  if DEPTH_SENSOR in scene_sensors:
    depth = env.scene[DEPTH_SENSOR]
    meta.depth = {
      **_plain(depth.cfg.pattern),
      "rate_hz": depth.cfg.rate_hz,
      "intrinsics": intrinsics(depth.cfg.pattern).tolist(),
    }
    meta.mounts["depth"] = _mount(depth.cfg)
  return meta


def _mount(cfg) -> SensorMount:
  xyz, rpy = cfg.mount
  return SensorMount(body=cfg.frame.name, xyz=list(xyz), rpy=list(rpy))


def pattern_hash(directions) -> str:
  """SHA-256 of a frame's ray directions [N, 3] as float32 bytes (rounded to 1e-6),
  so a runtime can check it casts the pattern the policy was trained with."""
  import numpy as np

  arr = np.round(np.asarray(directions, dtype=np.float64), 6).astype(np.float32)
  return hashlib.sha256(arr.tobytes()).hexdigest()


def write_metadata(onnx_path: str | Path, meta: DeployMetadata) -> None:
  """Put ``meta`` into the ONNX file's ``metadata_props`` (replaced atomically)."""
  import onnx

  path = Path(onnx_path)
  model = onnx.load(str(path))
  props = [p for p in model.metadata_props if p.key != METADATA_KEY]
  del model.metadata_props[:]
  model.metadata_props.extend(props)
  entry = model.metadata_props.add()
  entry.key, entry.value = METADATA_KEY, meta.to_json()
  tmp = path.with_suffix(path.suffix + ".tmp")
  onnx.save(model, str(tmp))
  tmp.replace(path)


def read_metadata(onnx_path: str | Path) -> DeployMetadata:
  """The deploy metadata of an ONNX file written by ``focusnav export``."""
  import onnx

  path = Path(onnx_path)
  if not path.is_file():
    raise FileNotFoundError(f"no ONNX file at {path}")
  model = onnx.load(str(path), load_external_data=False)
  for p in model.metadata_props:
    if p.key == METADATA_KEY:
      return DeployMetadata.from_json(p.value)
  raise ValueError(
    f"{path} has no focusnav deploy metadata; export it again with focusnav export"
  )
