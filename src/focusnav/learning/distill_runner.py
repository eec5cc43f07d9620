"""The runner of ``focusnav distill``: mjlab's runner around ``StudentDistillation``.

mjlab 1.6 has no distillation runner; this is rsl_rl's ``DistillationRunner`` check
(no learning before a teacher is loaded) on mjlab's runner, with atomic checkpoints,
and a teacher load that names what does not fit.
"""

from __future__ import annotations

from pathlib import Path

import torch
from mjlab.rl import MjlabOnPolicyRunner

from focusnav.io import (
  CheckpointMismatchError,
  atomic_path,
  check_state_dict_fits,
  read_checkpoint_file,
)
from focusnav.learning.checkpoint import (
  actor_history_of,
  actor_history_of_env,
  check_history_fits,
  history_dict,
)

TEACHER_HISTORY = "teacher_history"
"""Key of a distillation checkpoint: the oracle teacher's observation history
(``{term: frames}`` of the ``teacher`` group; ``{}`` for none or the pilot)."""


class DistillRunner(MjlabOnPolicyRunner):
  """Runner whose algorithm is ``focusnav.learning.distillation.StudentDistillation``."""

  def learn(self, num_learning_iterations: int, init_at_random_ep_len: bool = False):
    if not self.alg.teacher_loaded:
      raise ValueError("no teacher loaded: pass --teacher with an oracle checkpoint")
    return super().learn(num_learning_iterations, init_at_random_ep_len)

  def save(self, path: str, infos=None) -> None:
    """rsl_rl's checkpoint plus the student as ``save_student`` writes it, so that
    ``focusnav export``, ``play`` and the evaluation read the file as it is (beta
    and the mixing generator come with the algorithm's state, so a resumed run
    continues its schedule). Written atomically."""
    from focusnav.models.checkpoint import FORMAT, cfg_to_dict

    policy = self.alg.student.policy
    with atomic_path(path) as tmp:
      super().save(str(tmp), infos)
      data = torch.load(tmp, map_location="cpu", weights_only=False)
      data.update(
        format=FORMAT,
        method=policy.cfg.method,
        model_cfg=cfg_to_dict(policy.cfg),
        model_state_dict=policy.state_dict(),
        teacher_kind=self.teacher_kind,
        **(
          {"pilot_version": int(self.alg.teacher.version)}
          if hasattr(self.alg.teacher, "version")
          else {}
        ),
        **{TEACHER_HISTORY: actor_history_of_env(self.env, "teacher")},
      )
      if policy.cfg.head == "prior":
        from focusnav.models.prior_head import NOTICE

        data["notice"] = NOTICE
      torch.save(data, tmp)

  @property
  def teacher_kind(self) -> str:
    """``pilot`` or ``oracle``: which teacher this run distils from (a teacher
    that says its ``kind``, as the pilot's does; else an oracle's actor)."""
    return str(getattr(self.alg.teacher, "kind", "oracle"))

  def load_teacher(self, path: str | Path) -> None:
    """The actor of a ``focusnav train`` checkpoint as the frozen teacher."""
    from focusnav.learning.checkpoint import load_checkpoint

    path = Path(path)
    data = load_checkpoint(path, path.read_bytes())
    if "actor_state_dict" not in data:
      raise CheckpointMismatchError(f"{path} is not an oracle (PPO) checkpoint")
    check_history_fits(actor_history_of(data), self.env, path, group="teacher")
    check_state_dict_fits(
      self.alg.teacher.state_dict(), data["actor_state_dict"], "teacher"
    )
    self.alg.teacher.load_state_dict(data["actor_state_dict"])
    self.alg.teacher_loaded = True

  def load(self, path: str, load_cfg=None, strict: bool = True, map_location=None):
    """Resume a distillation run (student, teacher, optimiser, iteration, beta, the
    env's step counter), from the iteration after the checkpoint's. Not mjlab's
    ``load``: it takes the student's ``model_state_dict`` entry for a legacy PPO
    checkpoint and rewrites it."""
    path = Path(path)
    data = read_checkpoint_file(path)
    if not isinstance(data, dict) or "student_state_dict" not in data:
      raise CheckpointMismatchError(f"{path} is not a distillation checkpoint")
    check_state_dict_fits(
      self.alg.student.state_dict(), data["student_state_dict"], "student"
    )
    if self.alg.load(data, load_cfg, strict):
      # model_<it> is written after iteration it's update: it holds it + 1 updates,
      # and the run goes on with iteration it + 1 (rsl_rl's loader would run number
      # it again, so that each resume's names fell one update behind).
      self.current_learning_iteration = data["iter"] + 1
    infos = data.get("infos")
    if infos and "env_state" in infos:
      self.env.unwrapped.common_step_counter = infos["env_state"]["common_step_counter"]
    return infos


def teacher_history(path: str | Path) -> dict[str, int]:
  """The teacher's observation history a distillation checkpoint was run with
  (``{}`` for none, the pilot, or a checkpoint from before the key existed)."""
  data = read_checkpoint_file(path)
  return history_dict(data.get(TEACHER_HISTORY) if isinstance(data, dict) else None)


def teacher_kind(path: str | Path) -> str:
  """Which teacher a distillation checkpoint was distilled from (``pilot`` or
  ``oracle``; ``oracle`` for checkpoints written before the key existed)."""
  data = read_checkpoint_file(path)
  return str(data.get("teacher_kind", "oracle")) if isinstance(data, dict) else "oracle"


def resumed_env_seed(seed: int, resume: str | None) -> int:
  """The env seed of a distillation run: ``seed``, plus the iteration a resumed
  run goes on from (the checkpoint's ``iter`` + 1), so that a resumed run meets
  fresh episodes instead of replaying its first ones (as ``focusnav gait`` does)."""
  if not resume:
    return seed
  data = read_checkpoint_file(Path(resume))
  if not isinstance(data, dict) or "iter" not in data:
    raise CheckpointMismatchError(f"{resume} is not a distillation checkpoint")
  return seed + int(data["iter"]) + 1
