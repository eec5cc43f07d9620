"""``focusnav imitation``: how closely students imitate the teacher on a held-out
roll-out.

The teacher drives the roll-out (so every student is scored on the same states) on
the student task built from a seed that training did not use. At every step each
student acts on the same observation, its GRU state carried along the teacher's
trajectory and zeroed on done. The score is

  E||a_student - a_teacher||^2 / E||a_teacher - mean(a_teacher)||^2

(``focusnav.learning.distillation.relative_imitation_error``): 0 is a perfect copy,
1.0 is as good as always predicting the teacher's mean action.

With the pilot as teacher, a student with a prior head is also scored on its latent
command against the pilot's issued one (``commands``: L_cmd, and per axis the means,
RMS error and correlation; ``focusnav.learning.distillation.command_imitation``),
and the same per band of the goal's distance (``commands_by_goal_distance``: where
near the goal a student stops following the docking walk).
``--driver student`` lets the one student drive instead, the teacher scoring the
states it visits (DAgger's view: the error the student meets on its own states,
where a teacher-driven roll-out shows only what it does on the teacher's); and
``--scenario`` takes an evaluation scenario's world instead of the student task.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from focusnav.workflows.common import choose_backend, default_device


@dataclass
class ImitationConfig:
  """Relative imitation error of student checkpoints on a teacher's roll-out."""

  teacher: str = ""
  """Oracle checkpoint (``focusnav train``) or ``pilot``: it drives the roll-out."""
  students: tuple[str, ...] = ()
  """Student checkpoints to score (``focusnav distill`` or any student checkpoint)."""
  num_envs: int = 8
  steps: int = 200
  """Env steps of the roll-out."""
  seed: int = 1000
  """Seed of the held-out world and episodes (training runs use 42 by default)."""
  num_rows: int = 2
  backend: str | None = None
  """Physics backend; default mujoco-c on a CPU, warp on a GPU."""
  device: str | None = None
  driver: str = "teacher"
  """Who drives the roll-out: ``teacher`` (every student scored on the same
  states) or ``student`` (the one student given; the teacher scores its states)."""
  scenario: str | None = None
  """An evaluation scenario (``focusnav view-scenario`` lists them) instead of the
  student task's world."""
  json: str | None = None
  """Write the result to this file."""


def run_imitation(cfg: ImitationConfig) -> dict:
  """``{students: {path: error}, per_joint: {path: {joint: error}}, steps,
  num_envs, seed}``.

  Raises:
    ValueError, FileNotFoundError, CheckpointMismatchError: No teacher or students,
      a missing file, a checkpoint that does not fit the student task.
  """
  import torch
  from mjlab.tasks.registry import load_rl_cfg

  from focusnav.evaluation.policies import StudentTorchPolicy
  from focusnav.io import write_json
  from focusnav.learning.distillation import (
    command_imitation,
    command_imitation_by_distance,
    per_joint_imitation_error,
    relative_imitation_error,
  )
  from focusnav.locomotion.teacher import PILOT_TEACHER, PilotTeacher
  from focusnav.progress import CountBar
  from focusnav.tasks.nav import STUDENT_ROUGH
  from focusnav.tasks.nav.env_cfgs import GOAL
  from focusnav.workflows.common import build_env, build_runner, student_task_cfg

  if not cfg.teacher or not cfg.students:
    raise ValueError("--teacher and at least one of --students are required")
  if cfg.driver not in ("teacher", "student"):
    raise ValueError(f"--driver {cfg.driver!r}: use teacher or student")
  if cfg.driver == "student" and len(cfg.students) != 1:
    raise ValueError("--driver student needs exactly one of --students")
  pilot = cfg.teacher == PILOT_TEACHER
  for path in (*(() if pilot else (cfg.teacher,)), *cfg.students):
    if not Path(path).is_file():
      raise FileNotFoundError(f"checkpoint not found: {path}")
  device = cfg.device or default_device()
  backend = choose_backend(cfg.backend, device)
  if cfg.scenario is None:
    env_cfg = student_task_cfg(cfg.num_envs, backend, cfg.num_rows)
  else:
    from focusnav.tasks.nav.env_cfgs import scenario_env_cfg

    env_cfg = scenario_env_cfg(
      cfg.scenario, num_envs=cfg.num_envs, num_rows=cfg.num_rows, student=True
    )
    env_cfg.sim.backend = backend
  if not pilot:  # the teacher group as the oracle's actor was trained to read it
    from focusnav.learning.checkpoint import actor_history_of
    from focusnav.tasks.nav.env_cfgs import with_observation_history

    env_cfg = with_observation_history(
      env_cfg, "teacher", actor_history_of(cfg.teacher)
    )
  env_cfg.seed = cfg.seed
  agent = load_rl_cfg(STUDENT_ROUGH)
  env = build_env(env_cfg, device, agent.clip_actions)
  try:
    if pilot:
      teacher = PilotTeacher(env)
    else:
      runner = build_runner(STUDENT_ROUGH, env, agent, None, device)
      runner.load(cfg.teacher, map_location=device)
      teacher = runner.get_inference_policy(device)
    students = {p: StudentTorchPolicy(p, device) for p in cfg.students}
    for s in students.values():
      s.bind(env)
    taught, acted = [], {p: [] for p in students}
    steered = {p: h for p, s in students.items() if (h := _prior_head(s)) is not None}
    issued, latent = [], {p: [] for p in (steered if pilot else ())}
    goal_distance = []
    with torch.inference_mode():
      obs, _ = env.reset()
      with CountBar(cfg.steps, "steps") as bar:
        for step in range(cfg.steps):
          a_t = teacher(obs)
          taught.append(a_t.clone())
          for p, s in students.items():
            acted[p].append(s.act(obs).clone())
          if latent:
            issued.append(teacher.last_command.clone())
            goal = env.unwrapped.command_manager.get_command(GOAL)[:, :2]
            goal_distance.append(goal.norm(dim=-1).clone())
            for p in latent:
              latent[p].append(steered[p].last_command.clone())
          a_run = a_t if cfg.driver == "teacher" else acted[cfg.students[0]][-1]
          if pilot:
            teacher.executed(a_run)
          obs, _, dones, _ = env.step(a_run)
          if pilot:
            teacher.reset(dones)
          for s in students.values():
            s.reset(dones)
          bar.update_to(step + 1)
    joints = list(env.unwrapped.action_manager.get_term("joint_pos").target_names)
  finally:
    env.close()
  a_t = torch.stack(taught)
  result = {
    "teacher": cfg.teacher,
    "students": {
      p: round(relative_imitation_error(torch.stack(a), a_t), 4)
      for p, a in acted.items()
    },
    "per_joint": {
      p: dict(
        zip(
          joints,
          (round(float(e), 4) for e in per_joint_imitation_error(torch.stack(a), a_t)),
          strict=True,
        )
      )
      for p, a in acted.items()
    },
    "commands": {
      p: command_imitation(torch.stack(u), torch.stack(issued))
      for p, u in latent.items()
    },
    "commands_by_goal_distance": {
      p: command_imitation_by_distance(
        torch.stack(u), torch.stack(issued), torch.stack(goal_distance)
      )
      for p, u in latent.items()
    },
    "driver": cfg.driver,
    "scenario": cfg.scenario,
    "steps": cfg.steps,
    "num_envs": cfg.num_envs,
    "seed": cfg.seed,
  }
  if cfg.json:
    write_json(result, Path(cfg.json))
  return result


def _prior_head(policy):
  """The ``PriorHeadPolicy`` of a torch student (None for another head)."""
  from focusnav.models.prior_head import PriorHeadPolicy

  head = getattr(getattr(policy, "policy", None), "policy", None)
  return head if isinstance(head, PriorHeadPolicy) else None
