"""``focusnav imitation``: how closely students imitate the teacher on a held-out
roll-out.

The teacher drives the roll-out (so every student is scored on the same states) on
the student task built from a seed that training did not use. At every step each
student acts on the same observation, its GRU state carried along the teacher's
trajectory and zeroed on done. The score is

  E||a_student - a_teacher||^2 / E||a_teacher - mean(a_teacher)||^2

(``focusnav.learning.distillation.relative_imitation_error``): 0 is a perfect copy,
1.0 is as good as always predicting the teacher's mean action.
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
    per_joint_imitation_error,
    relative_imitation_error,
  )
  from focusnav.locomotion.teacher import PILOT_TEACHER, PilotTeacher
  from focusnav.progress import CountBar
  from focusnav.tasks.nav import STUDENT_ROUGH
  from focusnav.workflows.common import build_env, build_runner, student_task_cfg

  if not cfg.teacher or not cfg.students:
    raise ValueError("--teacher and at least one of --students are required")
  pilot = cfg.teacher == PILOT_TEACHER
  for path in (*(() if pilot else (cfg.teacher,)), *cfg.students):
    if not Path(path).is_file():
      raise FileNotFoundError(f"checkpoint not found: {path}")
  device = cfg.device or default_device()
  backend = choose_backend(cfg.backend, device)
  env_cfg = student_task_cfg(cfg.num_envs, backend, cfg.num_rows)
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
    with torch.inference_mode():
      obs, _ = env.reset()
      with CountBar(cfg.steps, "steps") as bar:
        for step in range(cfg.steps):
          a_t = teacher(obs)
          taught.append(a_t.clone())
          for p, s in students.items():
            acted[p].append(s.act(obs).clone())
          if pilot:
            teacher.executed(a_t)
          obs, _, dones, _ = env.step(a_t)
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
    "steps": cfg.steps,
    "num_envs": cfg.num_envs,
    "seed": cfg.seed,
  }
  if cfg.json:
    write_json(result, Path(cfg.json))
  return result
