"""What ``focusnav evaluate`` can run, behind one small protocol.

A policy is an oracle (PPO) checkpoint, a student checkpoint of any variant (written by
``focusnav distill`` or ``focusnav pretrain``), an exported ONNX student, the
privileged pilot (``pilot``), the locomotion prior with a constant command
(``loco:VX,VY,WZ``), or a scripted policy with a known outcome (``scripted:stand``,
``scripted:teleport``, ``scripted:fall@N``) for checking the harness and its metrics.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal, Protocol

import numpy as np
import torch

from focusnav.io import CheckpointMismatchError, file_sha256
from focusnav.models.recurrent import zero_finished

World = Literal["oracle", "student"]


class EvalPolicy(Protocol):
  """One step of a batched policy and the reset of finished envs."""

  world: World
  """The env it needs: the oracle's (privileged maps) or the student's (sensors)."""

  def bind(self, env) -> None:
    """Attach to ``env`` (an ``RslRlVecEnvWrapper``) before the first step; check that
    the env's observations fit the policy."""

  def act(self, obs) -> torch.Tensor:
    """Observations of every env -> actions [B, A]."""
    ...

  def reset(self, dones: torch.Tensor) -> None:
    """Forget the state (a GRU's) of the envs whose episode ended (``dones`` [B])."""


def _student_group(obs) -> dict[str, torch.Tensor]:
  group = obs["student"]
  return {k: group[k] for k in group.keys()}


def _check_student_fits(env, cfg) -> None:
  """Refuse a student whose S_p size or action count is not the task's."""
  from focusnav.tasks.nav.env_cfgs import PROPRIO_TERMS

  obs = env.get_observations()
  if "student" not in obs.keys():
    raise CheckpointMismatchError(
      "a student policy needs the student task's observations; the env has "
      f"{sorted(obs.keys())}"
    )
  student = _student_group(obs)
  proprio = sum(student[k].shape[-1] for k in PROPRIO_TERMS)
  if proprio != cfg.proprio_dim or env.num_actions != cfg.num_actions:
    raise CheckpointMismatchError(
      f"the task gives S_p of {proprio} and {env.num_actions} actions; the student "
      f"expects {cfg.proprio_dim} and {cfg.num_actions}"
    )


class StudentTorchPolicy:
  """A student checkpoint in torch; the GRU state is kept per env and zeroed on done.

  ``last_output`` holds the step's ``StudentOutput`` (traversability, waypoints,
  attention, gate) for the analysis recorders."""

  world: World = "student"

  def __init__(self, path: str | Path, device: str = "cpu") -> None:
    from focusnav.models.checkpoint import load_student

    self.path = str(path)
    self.policy = load_student(path).to(device).eval()
    self.device = device
    self.hidden: torch.Tensor | None = None
    self.last_output = None
    self.traversability_rows: tuple[int, ...] | None = None
    """Envs whose Î_t the next ``act`` decodes (an evaluation sets the envs its
    recorder records); None: every env. The actions do not read Î_t."""

  def bind(self, env) -> None:
    _check_student_fits(env, self.policy.cfg)
    self.hidden = None

  @torch.no_grad()
  def act(self, obs) -> torch.Tensor:
    from focusnav.models.policy import StudentInput
    from focusnav.tasks.nav.env_cfgs import PROPRIO_TERMS

    inp = StudentInput.from_observation(_student_group(obs), PROPRIO_TERMS)
    out = self.policy(inp, self.hidden, traversability_rows=self.traversability_rows)
    self.hidden = out.hidden
    self.last_output = out
    return out.actions

  def reset(self, dones: torch.Tensor) -> None:
    self.hidden = zero_finished(self.hidden, dones)

  __call__ = act  # as ``focusnav play``'s roll-out calls a policy


class OnnxStudentPolicy:
  """An exported student (``focusnav export``) in onnxruntime; the GRU state is an
  explicit input and output of the graph, zeroed here on done."""

  world: World = "student"

  def __init__(self, path: str | Path) -> None:
    import onnxruntime as ort

    path = Path(path)
    if not path.is_file():
      raise FileNotFoundError(f"ONNX file not found: {path}")
    self.path = str(path)
    self.session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    inputs = {i.name: i for i in self.session.get_inputs()}
    from focusnav.deploy.onnx_export import INPUT_NAMES

    if set(inputs) != set(INPUT_NAMES):
      raise CheckpointMismatchError(
        f"{path} takes inputs {sorted(inputs)}, not a FocusNav student's "
        f"{list(INPUT_NAMES)}"
      )
    self.hidden_size = int(inputs["hidden"].shape[1])
    self.proprio_dim = int(inputs["proprio"].shape[1])
    self.hidden: np.ndarray | None = None

  def bind(self, env) -> None:
    from focusnav.tasks.nav.env_cfgs import PROPRIO_TERMS

    obs = env.get_observations()
    student = _student_group(obs)
    proprio = sum(student[k].shape[-1] for k in PROPRIO_TERMS)
    if proprio != self.proprio_dim:
      raise CheckpointMismatchError(
        f"{self.path} takes S_p of {self.proprio_dim}; the task gives {proprio}"
      )
    self.hidden = np.zeros((env.num_envs, self.hidden_size), dtype=np.float32)
    self.device = env.device

  def act(self, obs) -> torch.Tensor:
    from focusnav.models.policy import StudentInput
    from focusnav.tasks.nav.env_cfgs import PROPRIO_TERMS

    inp = StudentInput.from_observation(_student_group(obs), PROPRIO_TERMS)
    assert self.hidden is not None, "bind(env) first"
    feeds = {
      "points": inp.points.float().cpu().numpy(),
      "mask": inp.mask.bool().cpu().numpy(),
      "source": inp.source.long().cpu().numpy(),
      "proprio": inp.proprio.float().cpu().numpy(),
      "command": inp.command.float().cpu().numpy(),
      "hidden": self.hidden,
    }
    actions, hidden = self.session.run(["actions", "hidden_out"], feeds)
    self.hidden = hidden
    return torch.as_tensor(actions, device=self.device)

  def reset(self, dones: torch.Tensor) -> None:
    if self.hidden is not None:
      keep = (~dones.bool()).cpu().numpy()
      self.hidden = self.hidden * keep[:, None].astype(np.float32)


class OraclePolicy:
  """A ``focusnav train`` checkpoint (GuideOracle, PPO actor) on the oracle's world."""

  world: World = "oracle"

  def __init__(self, path: str | Path, device: str = "cpu") -> None:
    from focusnav.learning.checkpoint import actor_history_of

    path = Path(path)
    if not path.is_file():
      raise FileNotFoundError(f"checkpoint not found: {path}")
    self.path = str(path)
    self.device = device
    self._policy = None
    from focusnav.learning.checkpoint import load_checkpoint
    from focusnav.learning.prior_head_ppo import HEAD_INFO

    data = load_checkpoint(path)
    self.actor_history = actor_history_of(data)
    """{term: frames} of the actor group's observation history the checkpoint was
    trained with ({} for none): the env must keep the same."""
    self.head = (data.get("infos") or {}).get(HEAD_INFO)
    """The prior head's build info (None: rsl_rl's mlp actor)."""

  def bind(self, env) -> None:
    from dataclasses import asdict

    from focusnav.learning.prior_head_ppo import agent_as_saved
    from focusnav.learning.runner import OracleRunner
    from focusnav.tasks.nav.rl_cfg import oracle_ppo_runner_cfg

    agent = agent_as_saved(asdict(oracle_ppo_runner_cfg()), self.head)
    runner = OracleRunner(env, agent, None, self.device)
    runner.load(self.path, map_location=self.device)
    self._policy = runner.get_inference_policy(self.device)

  def act(self, obs) -> torch.Tensor:
    assert self._policy is not None, "bind(env) first"
    with torch.inference_mode():
      return self._policy(obs)

  def reset(self, dones: torch.Tensor) -> None:
    reset = getattr(self._policy, "reset", None)
    if callable(reset):
      reset(dones)


class ScriptedPolicy:
  """Base of the scripted policies, whose outcomes are known: the robot's base is held
  (pose written, velocity zeroed before every step) where the script puts it, the
  joints at the default pose (action 0). The base starts held at its start pose."""

  world: World = "oracle"

  def bind(self, env) -> None:
    self.env = env
    self.base = env.unwrapped
    self.robot = self.base.scene["robot"]
    n = self.base.num_envs
    dev = self.base.device
    self.pose = torch.zeros(n, 7, device=dev)
    """[B, 7] where each env's base is held (pos, quat wxyz; world frame)."""
    self.held = torch.ones(n, dtype=torch.bool, device=dev)
    """[B] whether the base is held."""

  def act(self, obs) -> torch.Tensor:
    del obs
    step = self.base.episode_length_buf
    fresh = step == 0
    if bool(fresh.any()):
      current = torch.cat(
        [self.robot.data.root_link_pos_w, self.robot.data.root_link_quat_w], dim=-1
      )
      self.pose[fresh] = current[fresh]
      self.held[fresh] = True
    self.script(step)
    ids = self.held.nonzero().squeeze(-1)
    if len(ids):
      self.robot.write_root_link_pose_to_sim(self.pose[ids], env_ids=ids)
      self.robot.write_root_link_velocity_to_sim(
        torch.zeros(len(ids), 6, device=self.pose.device), env_ids=ids
      )
    return torch.zeros(self.env.num_envs, self.env.num_actions, device=self.env.device)

  def script(self, step: torch.Tensor) -> None:
    """Change ``pose`` / ``held`` given each env's step in its episode [B]."""

  def reset(self, dones: torch.Tensor) -> None:
    del dones


class StandStill(ScriptedPolicy):
  """Held at its start: never reaches the goal (traverse 0, success 0)."""


class TeleportToGoal(ScriptedPolicy):
  """Held at its start, then from step ``at_step`` of each episode held over its goal
  (x, y moved; height and orientation kept, so a flat world is assumed): success and
  a traverse rate of 1."""

  def __init__(self, at_step: int = 1) -> None:
    self.at_step = at_step

  def script(self, step: torch.Tensor) -> None:
    from focusnav.tasks.nav.env_cfgs import GOAL

    now = step == self.at_step
    if bool(now.any()):
      goal = self.base.command_manager.get_term(GOAL).goal_w
      self.pose[now, :2] = goal[now, :2]


class FallAtStep(ScriptedPolicy):
  """Held at its start, and at step ``at_step`` of each episode laid on its side
  (rolled 90 degrees) and let go, which ends the episode as a fall."""

  def __init__(self, at_step: int) -> None:
    self.at_step = at_step

  def script(self, step: torch.Tensor) -> None:
    now = step == self.at_step
    if bool(now.any()):
      half = 0.5**0.5
      self.pose[now, 3:7] = torch.tensor(
        [half, half, 0.0, 0.0], device=self.pose.device
      )
      self.robot.write_root_link_pose_to_sim(
        self.pose[now], env_ids=now.nonzero().squeeze(-1)
      )
      self.held[now] = False


SCRIPTED = ("stand", "teleport", "fall@N")
"""Scripted policy names after ``scripted:``."""

PILOT = "pilot"
"""The privileged pilot (``focusnav.locomotion``): a local planner driving the
pretrained locomotion prior; ``loco:VX,VY,WZ`` drives the prior with a constant
command."""
PILOT_FAN = "pilot:fan"
"""The pilot without its space-time layer: the command fan alone scores the moving
obstacles (the planner before 2026-12-24, for comparison)."""
PILOT_SEARCH = "pilot:search"
"""The pilot whose fan tracks the space-time search's plan (``PilotCfg.search``)
where the path is not clear of the moving obstacles."""
PILOT_UPHILL = "pilot:uphill"
"""The pilot with its forward speed capped at 0.45 where the ground ahead climbs
(``PilotCfg.uphill_speed``): a candidate for the pilot's next version."""
PILOT_LAG = "pilot:lag"
"""The pilot whose fan rolls its commands out as the robot follows them: from its
measured velocity, behind the rate limits, with the prior's lags
(``PilotCfg.response_lag``): a candidate for the pilot's next version."""
PILOT_SEARCH_LEAD = "pilot:search+lead"
"""The space-time search planned from where the robot's velocity takes it in one
plan step (``SearchCfg.lead_steps``): a candidate for the pilot's next version."""
PILOT_BACK = "pilot:back"
"""The pilot whose command fan also backs off (``BACK_SPEEDS``): a candidate for the
pilot's next version."""
PILOTS = (
  PILOT, PILOT_FAN, PILOT_SEARCH, PILOT_UPHILL, PILOT_LAG, PILOT_SEARCH_LEAD, PILOT_BACK
)  # fmt: skip
"""The named pilots; options combine with ``+`` (``pilot:search+lag``)."""

PILOT_OPTIONS = ("fan", "search", "uphill", "lag", "lead", "back")
"""What may follow ``pilot:``, joined by ``+`` (``fan`` and ``search`` exclude each
other: the fan alone has no plan to track; ``lead`` needs ``search``)."""

BACK_SPEEDS = (-0.3,)
"""``pilot:back``'s backward speeds [m/s], added to the fan's forward ones (the prior
walks 0.75 of a -0.3 command backward, without a fall in 4 envs over 4 s)."""

RESPONSE_LAG = (0.4, 0.1, 0.1)
"""``pilot:lag``'s time constants [s] (v_x, v_y, w_z): the prior's 63 % rise times
from standing (``focusnav bench pilot``), sideways and in yaw rounded up to a
few control steps."""


def pilot_options(spec: str) -> tuple[str, ...] | None:
  """The options of a built-in pilot's ``--policy`` path (``()`` for ``pilot``),
  None where the path names no pilot.

  Raises:
    ValueError: ``pilot:`` followed by unknown or conflicting options.
  """
  if spec == PILOT:
    return ()
  if not spec.startswith("pilot:"):
    return None
  opts = tuple(spec.split(":", 1)[1].split("+"))
  bad = [o for o in opts if o not in PILOT_OPTIONS]
  if (
    bad
    or len(set(opts)) != len(opts)
    or {"fan", "search"} <= set(opts)
    or ("lead" in opts and "search" not in opts)
  ):
    raise ValueError(
      f"{spec!r}: expected pilot or pilot:OPT[+OPT...] with OPT among "
      f"{', '.join(PILOT_OPTIONS)} (each once; fan and search exclude each other, "
      "lead needs search)"
    )
  return opts


def is_pilot(spec: str) -> bool:
  """Whether a ``--policy`` path names a built-in pilot (a malformed ``pilot:``
  spec counts, so that loading it says what is wrong)."""
  return spec == PILOT or spec.startswith("pilot:")


def pilot_cfg(spec: str):
  """The ``PilotCfg`` a built-in pilot's ``--policy`` path names
  (``pilot_options``)."""
  from focusnav.locomotion.pilot import PilotCfg
  from focusnav.locomotion.search import SearchCfg

  opts = pilot_options(spec)
  if opts is None:
    raise ValueError(f"{spec!r} names no pilot")
  kw: dict = {}
  if "fan" in opts:
    kw["spacetime"] = None
  if "search" in opts:
    kw["search"] = SearchCfg(lead_steps=1 if "lead" in opts else 0)
  if "uphill" in opts:
    kw["uphill_speed"] = 0.45
  if "lag" in opts:
    kw["response_lag"] = RESPONSE_LAG
  if "back" in opts:
    kw["speeds"] = (*BACK_SPEEDS, *PilotCfg().speeds)
  return PilotCfg(**kw)


def is_builtin(spec: str) -> bool:
  """Whether a ``--policy`` path names a built-in policy rather than a file."""
  return is_pilot(spec) or spec.startswith(("loco:", "scripted:"))


def pilot_version(spec: str) -> int | None:
  """Which pilot (``focusnav.locomotion.teacher.PILOT_VERSION``) a ``--policy`` path
  is, or learned from: this pilot's version for the pilots, the recorded one for a
  student checkpoint distilled from the pilot (1 before it was recorded); None for
  the rest (oracles and their students, ``.onnx`` files, ``loco:`` and
  ``scripted:``)."""
  from focusnav.locomotion.teacher import PILOT_VERSION, pilot_version_of

  if is_pilot(spec):
    return PILOT_VERSION
  path = Path(spec)
  if is_builtin(spec) or path.suffix == ".onnx" or not path.is_file():
    return None
  from focusnav.io import read_checkpoint_file

  return pilot_version_of(read_checkpoint_file(path))


def checkpoint_digest(spec: str) -> str | None:
  """The first 16 hex digits of the SHA-256 of a ``--policy`` file (a checkpoint or
  an ``.onnx``): what its evaluation records were made with, so that records of a
  file since replaced at the same path are told apart. None for the pilots and the
  built-in policies, and for a path that is not a file."""
  path = Path(spec)
  if is_builtin(spec) or not path.is_file():
    return None
  return file_sha256(path)[:16]


def load_policy(spec: str, device: str = "cpu") -> EvalPolicy:
  """The policy a ``--policy`` path names: ``scripted:NAME``, an ``.onnx`` file, a
  student checkpoint or an oracle checkpoint (told apart by their contents).

  Raises:
    FileNotFoundError: No such file.
    CheckpointMismatchError: A file that is none of these.
    ValueError: An unknown scripted policy.
  """
  if is_pilot(spec):
    from focusnav.locomotion.env_pilot import PilotPolicy

    return PilotPolicy(pilot_cfg(spec))
  if spec.startswith("loco:"):
    from focusnav.locomotion.env_pilot import LocoCommandPolicy

    return LocoCommandPolicy.parse(spec)
  if spec.startswith("scripted:"):
    name = spec.split(":", 1)[1]
    if name == "stand":
      return StandStill()
    if name == "teleport":
      return TeleportToGoal()
    if name.startswith("fall@") and name[5:].isdigit():
      return FallAtStep(int(name[5:]))
    raise ValueError(f"unknown scripted policy {spec!r}; valid: {', '.join(SCRIPTED)}")
  path = Path(spec)
  if not path.is_file():
    raise FileNotFoundError(f"policy file not found: {path}")
  if path.suffix == ".onnx":
    return OnnxStudentPolicy(path)
  from focusnav.io import read_checkpoint_file
  from focusnav.models.checkpoint import FORMAT

  data = read_checkpoint_file(path)
  if isinstance(data, dict) and data.get("format") == FORMAT:
    return StudentTorchPolicy(path, device)
  if isinstance(data, dict) and "actor_state_dict" in data:
    return OraclePolicy(path, device)
  raise CheckpointMismatchError(
    f"{path} is neither a student checkpoint, an oracle checkpoint nor an ONNX file"
  )
