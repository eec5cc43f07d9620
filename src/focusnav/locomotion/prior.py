"""A pretrained G1 locomotion prior: holosoma's velocity-tracking policy in onnxruntime.

The ``holosoma-inference`` wheel (Amazon FAR's holosoma, Apache-2.0) ships two G1
29-DoF velocity-tracking policies as ONNX files. Only those files are used: the
package is never imported, its file is found through the installed distribution's
record and checked against a pinned SHA-256 (``locate_prior``).

The policy's contract (its files, the observation, the phase clock, the action) is
``focusnav.prior_contract``'s, re-exported here; the PD gains kp, kd are in the ONNX
metadata (``read_spec``).

``LocoPrior`` runs it for B envs at once (the graph's batch dimension, fixed at 1 in
the file, is made dynamic when loading: one session call per step for all envs).
Pure: numpy, onnx, onnxruntime and torch; no mjlab, so the plain-MuJoCo runtime
uses it too.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from focusnav.prior_contract import (  # noqa: F401  (the prior's names, here too)
  ACTION_CLIP,
  ACTION_SCALE,
  DEFAULT_POSE,
  DEFAULT_PRIOR,
  DISTRIBUTION,
  GAIT_PERIOD,
  INSTALL,
  OBS_SCALES,
  OBS_TERMS,
  POLICY_DT,
  PRIORS,
  STAND_THRESHOLD,
  VERSION,
  PriorFileError,
  advance_phase,
  build_observation,
  check_sha256,
  locate_prior,
)


class PriorMismatchError(ValueError):
  """A robot whose joints, gains or default pose are not the prior's."""


@dataclass(frozen=True)
class PriorSpec:
  """What the prior expects of the robot (from the ONNX metadata)."""

  joint_names: tuple[str, ...]
  kp: np.ndarray
  """[29] position gains, in ``joint_names`` order."""
  kd: np.ndarray
  """[29] damping gains."""
  default_pose: np.ndarray
  """[29] default joint positions [rad]."""
  command_ranges: dict
  """``lin_vel_x``, ``lin_vel_y``, ``ang_vel_yaw`` -> [low, high] (m/s, rad/s)."""


def read_spec(model) -> PriorSpec:
  """The ``PriorSpec`` of a loaded ONNX model (``onnx.ModelProto``)."""
  meta = {p.key: p.value for p in model.metadata_props}
  missing = {"dof_names", "kp", "kd"} - set(meta)
  if missing:
    raise PriorFileError(f"the prior's metadata lacks {sorted(missing)}")
  names = tuple(json.loads(meta["dof_names"]))
  return PriorSpec(
    joint_names=names,
    kp=np.asarray(json.loads(meta["kp"]), dtype=np.float64),
    kd=np.asarray(json.loads(meta["kd"]), dtype=np.float64),
    default_pose=np.asarray(DEFAULT_POSE, dtype=np.float64),
    command_ranges=json.loads(meta.get("command_ranges", "{}")),
  )


def check_robot(
  spec: PriorSpec,
  joint_names,
  kp,
  kd,
  default_pose,
  rtol: float = 1e-4,
  atol: float = 1e-6,
) -> None:
  """Refuse a robot whose joint order, gains or default pose differ from the prior's,
  naming the first joint that differs and both values."""
  names = tuple(joint_names)
  if names != spec.joint_names:
    if len(names) != len(spec.joint_names):
      raise PriorMismatchError(
        f"the robot has {len(names)} joints, the prior {len(spec.joint_names)}"
      )
    i = next(
      k for k, (a, b) in enumerate(zip(names, spec.joint_names, strict=True)) if a != b
    )
    raise PriorMismatchError(
      f"joint {i} of the robot is {names[i]!r}, of the prior {spec.joint_names[i]!r}"
    )
  for what, mine, theirs in (
    ("kp", kp, spec.kp),
    ("kd", kd, spec.kd),
    ("default pose", default_pose, spec.default_pose),
  ):
    mine = np.asarray(mine, dtype=np.float64).reshape(-1)
    bad = ~np.isclose(mine, theirs, rtol=rtol, atol=atol)
    if bad.any():
      i = int(np.flatnonzero(bad)[0])
      raise PriorMismatchError(
        f"{what} of {names[i]}: the robot has {mine[i]:.6g}, the prior {theirs[i]:.6g}"
      )


class LocoPrior:
  """Batched inference of the locomotion prior for B envs.

  Args:
    num_envs: B.
    name: Which prior (``PRIORS``); ``path`` overrides the file (then
      ``sha256`` checks it, or nothing when None).
    device: Where the tensors live (inference runs on the CPU).
  """

  def __init__(
    self,
    num_envs: int,
    name: str = DEFAULT_PRIOR,
    path: str | Path | None = None,
    sha256: str | None = None,
    device: str = "cpu",
  ) -> None:
    import onnx
    import onnxruntime as ort

    if path is None:
      path = locate_prior(name)
    elif sha256 is not None:
      check_sha256(path, sha256)
    self.path = Path(path)
    model = onnx.load(str(self.path))
    self.spec = read_spec(model)
    for value in (model.graph.input[0], model.graph.output[0]):
      value.type.tensor_type.shape.dim[0].dim_param = "batch"
    del model.graph.value_info[:]
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    self.session = ort.InferenceSession(
      model.SerializeToString(), opts, providers=["CPUExecutionProvider"]
    )
    self.input_name = self.session.get_inputs()[0].name
    self.num_envs = num_envs
    self.device = device
    n = len(self.spec.joint_names)
    self.default_pose = torch.as_tensor(
      self.spec.default_pose, dtype=torch.float32, device=device
    )
    self.last_output = torch.zeros(num_envs, n, device=device)
    """[B, 29] previous raw output."""
    self.phase = torch.zeros(num_envs, 2, device=device)
    """[B, 2] the feet's phases [rad]."""
    self.standing = torch.zeros(num_envs, dtype=torch.bool, device=device)
    self.reset()

  @property
  def command_low(self) -> torch.Tensor:
    """[3] lower ends of (v_x, v_y, w_z) the prior was trained on."""
    r = self.spec.command_ranges
    return torch.tensor(
      [r["lin_vel_x"][0], r["lin_vel_y"][0], r["ang_vel_yaw"][0]], device=self.device
    )

  @property
  def command_high(self) -> torch.Tensor:
    """[3] upper ends of (v_x, v_y, w_z)."""
    r = self.spec.command_ranges
    return torch.tensor(
      [r["lin_vel_x"][1], r["lin_vel_y"][1], r["ang_vel_yaw"][1]], device=self.device
    )

  def check_robot(self, joint_names, kp, kd, default_pose) -> None:
    """``check_robot`` against this prior's spec."""
    check_robot(self.spec, joint_names, kp, kd, default_pose)

  def reset(self, env_ids: torch.Tensor | None = None) -> None:
    """Phase (0, pi) and a zero last output for envs ``env_ids`` [K] (all if None)."""
    ids = slice(None) if env_ids is None else env_ids
    self.last_output[ids] = 0.0
    self.phase[ids, 0] = 0.0
    self.phase[ids, 1] = np.pi
    self.standing[ids] = False

  def set_previous_targets(self, target: torch.Tensor) -> None:
    """Make joint targets [B, 29] [rad] that were executed instead of the prior's
    its previous output: the inverse of ``act``'s default + 0.25 x output."""
    raw = (target.to(self.device) - self.default_pose) / ACTION_SCALE
    self.last_output = raw.clamp(-ACTION_CLIP, ACTION_CLIP)

  def observation(self, command, base_ang_vel, projected_gravity, joint_pos, joint_vel):
    """Advance the phase clock and build the [B, 100] observation (see ``act``)."""
    command = command.to(self.device).float()
    self.phase, self.standing = advance_phase(self.phase, self.standing, command)
    return build_observation(
      self.last_output,
      base_ang_vel.to(self.device),
      command,
      self.phase,
      joint_pos.to(self.device) - self.default_pose,
      joint_vel.to(self.device),
      projected_gravity.to(self.device),
    )

  @torch.no_grad()
  def act(
    self,
    command: torch.Tensor,
    base_ang_vel: torch.Tensor,
    projected_gravity: torch.Tensor,
    joint_pos: torch.Tensor,
    joint_vel: torch.Tensor,
  ) -> torch.Tensor:
    """One 50 Hz step for every env: [B, 29] joint position targets [rad].

    Args:
      command: [B, 3] (v_x, v_y, w_z) [m/s, rad/s] in the yaw frame.
      base_ang_vel: [B, 3] body frame [rad/s].
      projected_gravity: [B, 3] unit gravity in the body frame.
      joint_pos: [B, 29] absolute joint positions, the prior's joint order [rad].
      joint_vel: [B, 29] [rad/s].
    """
    obs = self.observation(
      command, base_ang_vel, projected_gravity, joint_pos, joint_vel
    )
    out = self.session.run(None, {self.input_name: obs.cpu().numpy()})[0]
    raw = torch.as_tensor(out, device=self.device).clamp(-ACTION_CLIP, ACTION_CLIP)
    self.last_output = raw
    return self.default_pose + ACTION_SCALE * raw


def load_prior_network(name: str = DEFAULT_PRIOR):
  """The installed prior ``name`` as a torch ``focusnav.models.prior_net.
  PriorNetwork`` (located and SHA-256 checked by ``locate_prior``), to start an
  action head from and fine-tune."""
  from focusnav.models.prior_net import PriorNetwork

  return PriorNetwork.from_onnx(locate_prior(name), name)
