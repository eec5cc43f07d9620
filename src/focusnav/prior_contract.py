"""The locomotion prior's contract, as holosoma's G1 locomotion config defines it:
where its ONNX files are, and what it observes and how its clock runs. Pure (numpy,
torch): the prior's runtime (``focusnav.locomotion.prior``) and the students' prior
head (``focusnav.models.prior_head``) both build on it.

- Observation, 100 floats: nine terms concatenated in sorted name order
  (``OBS_TERMS``): the previous raw output (29), the base angular velocity in the
  body frame x 0.25 (3), the yaw-rate command (1), the planar velocity command (2),
  cos of the two feet's phases (2), joint positions minus the default pose (29),
  joint velocities x 0.05 (29), gravity in the body frame (3), sin of the phases (2).
- Phase clock: the feet start at (0, pi) and advance 2 pi / 50 per 50 Hz step (gait
  period 1 s), wrapped to [-pi, pi). While the command is zero (both norms below
  0.01) both phases are held at pi; when it becomes non-zero again they restart at
  (0, pi). The clock advances before the observation is built.
- Action: joint target = default pose + 0.25 x output (one scalar scale for all
  joints), the output clipped to +-100.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from focusnav.io import file_sha256

DISTRIBUTION = "holosoma-inference"
VERSION = "0.1.3"
INSTALL = f"pip install --no-deps {DISTRIBUTION}=={VERSION}"
"""The install command (``make install`` runs it)."""

PRIORS = {
  "fastsac": (
    "holosoma_inference/models/loco/g1_29dof/fastsac_g1_29dof.onnx",
    "8346fd90778439395922a8c7256f24125ae84b8dea949128bac9e23c02bc7717",
  ),
  "ppo": (
    "holosoma_inference/models/loco/g1_29dof/ppo_g1_29dof.onnx",
    "c9d310f479c2da1e86f468de24f64e102a2a275c14eed0fa341473612d942294",
  ),
}
"""Name -> (path inside the wheel, SHA-256) of the G1 29-DoF locomotion policies."""

DEFAULT_PRIOR = "fastsac"

OBS_TERMS = (
  ("actions", 29),
  ("base_ang_vel", 3),
  ("command_ang_vel", 1),
  ("command_lin_vel", 2),
  ("cos_phase", 2),
  ("dof_pos", 29),
  ("dof_vel", 29),
  ("projected_gravity", 3),
  ("sin_phase", 2),
)
"""The observation's terms and sizes, in their (sorted) order: 100 floats."""

OBS_SCALES = {"base_ang_vel": 0.25, "dof_vel": 0.05}
"""Scales of the terms; the others are 1."""

TRAINING_NOISE = {
  "base_ang_vel": 0.0,
  "projected_gravity": 0.0,
  "dof_pos": 0.01,
  "dof_vel": 0.1,
}
"""Half-width of the uniform noise holosoma's G1 29-DoF locomotion observation preset
adds to each proprioceptive term, before the term's scale, in the term's own units
(rad/s, unit vector, rad, rad/s): what the prior learned to walk on. mjlab's G1
velocity task adds 0.2, 0.05, 0.01 and 1.5; under its 1.5 rad/s on the joint
velocities the prior falls or stalls (docs/kickstart.md)."""

DEFAULT_POSE = (
  *(-0.312, 0.0, 0.0, 0.669, -0.363, 0.0),  # left leg
  *(-0.312, 0.0, 0.0, 0.669, -0.363, 0.0),  # right leg
  *(0.0, 0.0, 0.0),  # waist
  *(0.2, 0.2, 0.0, 0.6, 0.0, 0.0, 0.0),  # left arm
  *(0.2, -0.2, 0.0, 0.6, 0.0, 0.0, 0.0),  # right arm
)
"""The default joint pose the policy was trained around (holosoma's G1 29-DoF
config), in the metadata's joint order [rad]."""

ACTION_SCALE = 0.25
ACTION_CLIP = 100.0
POLICY_DT = 0.02
GAIT_PERIOD = 1.0
STAND_THRESHOLD = 0.01
"""Below this command norm (planar and yaw alike) the robot stands."""


class PriorFileError(RuntimeError):
  """The prior's ONNX file is missing or not the pinned one."""


def locate_prior(name: str = DEFAULT_PRIOR) -> Path:
  """Path of the installed prior ``name`` (``PRIORS``), checked against its SHA-256.

  The file is found through the distribution's metadata (the package itself is not
  imported). Raises ``PriorFileError`` naming the install command when the wheel is
  missing or its file differs from the pinned one.
  """
  from importlib import metadata

  if name not in PRIORS:
    raise ValueError(f"unknown locomotion prior {name!r}; valid: {', '.join(PRIORS)}")
  rel, sha = PRIORS[name]
  try:
    dist = metadata.distribution(DISTRIBUTION)
  except metadata.PackageNotFoundError:
    raise PriorFileError(
      f"the locomotion prior needs {DISTRIBUTION} {VERSION}, which is not installed: "
      f"run `{INSTALL}` (or `make install`)"
    ) from None
  path = Path(str(dist.locate_file(rel)))
  if not path.is_file():
    raise PriorFileError(f"{DISTRIBUTION} {dist.version} has no {rel}: run `{INSTALL}`")
  check_sha256(path, sha)
  return path


def check_sha256(path: str | Path, expected: str) -> None:
  """Refuse a file whose SHA-256 is not ``expected`` (``PriorFileError``)."""
  digest = file_sha256(path)
  if digest != expected:
    raise PriorFileError(
      f"{path} has SHA-256 {digest}, not the pinned {expected}: the file was "
      f"altered or is another version; reinstall with `{INSTALL}`"
    )


def build_observation(
  last_output: torch.Tensor,
  base_ang_vel: torch.Tensor,
  command: torch.Tensor,
  phase: torch.Tensor,
  joint_pos_rel: torch.Tensor,
  joint_vel: torch.Tensor,
  projected_gravity: torch.Tensor,
) -> torch.Tensor:
  """The prior's [B, 100] observation (``OBS_TERMS`` order and ``OBS_SCALES``).

  Args:
    last_output: [B, 29] the prior's previous raw output.
    base_ang_vel: [B, 3] base angular velocity, body frame [rad/s].
    command: [B, 3] (v_x, v_y, w_z) [m/s, rad/s].
    phase: [B, 2] the feet's phases [rad].
    joint_pos_rel: [B, 29] joint positions minus the default pose [rad].
    joint_vel: [B, 29] [rad/s].
    projected_gravity: [B, 3] unit gravity in the body frame.
  """
  terms = {
    "actions": last_output,
    "base_ang_vel": base_ang_vel,
    "command_ang_vel": command[:, 2:3],
    "command_lin_vel": command[:, :2],
    "cos_phase": phase.cos(),
    "dof_pos": joint_pos_rel,
    "dof_vel": joint_vel,
    "projected_gravity": projected_gravity,
    "sin_phase": phase.sin(),
  }
  return torch.cat(
    [terms[name].float() * OBS_SCALES.get(name, 1.0) for name, _ in OBS_TERMS], dim=-1
  )


def advance_phase(
  phase: torch.Tensor, standing: torch.Tensor, command: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
  """One step of the phase clock (module docstring): (phase [B, 2], standing [B])."""
  dt = 2.0 * np.pi * POLICY_DT / GAIT_PERIOD
  nxt = torch.fmod(phase + dt + np.pi, 2.0 * np.pi) - np.pi
  stand = (command[:, :2].norm(dim=-1) < STAND_THRESHOLD) & (
    command[:, 2].abs() < STAND_THRESHOLD
  )
  start = ~stand & standing
  pi = torch.full_like(nxt, np.pi)
  restart = torch.tensor([0.0, np.pi], device=phase.device, dtype=phase.dtype)
  nxt = torch.where(stand[:, None], pi, nxt)
  nxt = torch.where(start[:, None], restart.expand_as(nxt), nxt)
  return nxt, stand
