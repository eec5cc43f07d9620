"""Runner checkpoints: which files a run wrote and what a runner checkpoint holds."""

from __future__ import annotations

import os
from pathlib import Path

from focusnav.io import CheckpointMismatchError, read_checkpoint_file


def load_checkpoint(path: str | os.PathLike, raw: bytes | None = None) -> dict:
  """Load a runner checkpoint (from ``raw``, its bytes, when given), with a clear
  error for a missing or foreign file."""
  data = read_checkpoint_file(path, raw)
  if not isinstance(data, dict) or "actor_state_dict" not in data:
    raise CheckpointMismatchError(f"{path} is not a FocusNav/rsl_rl runner checkpoint")
  return data


def newest_checkpoint_under(root: str | os.PathLike) -> Path | None:
  """The newest ``model_<iteration>.pt`` of the run folders ``root/*/*`` (rsl_rl's
  experiment/time layout; a later folder wins a tie), None if there is none."""
  best: tuple[Path | None, int] = (None, -1)
  for run in sorted(p for p in Path(root).glob("*/*") if p.is_dir()):
    ckpts = checkpoints_in(run)
    if ckpts:
      it = int(ckpts[-1].stem.split("_")[1])
      if it >= best[1]:
        best = (ckpts[-1], it)
  return best[0]


def checkpoints_in(run_dir: str | os.PathLike) -> list[Path]:
  """``model_<iteration>.pt`` files of a run, oldest iteration first."""
  return sorted(
    Path(run_dir).glob("model_*.pt"), key=lambda p: int(p.stem.split("_")[1])
  )


ACTOR_HISTORY = "actor_history"
"""Key in a ``focusnav train`` checkpoint's ``infos``: the actor group's history
length per observation term (``{term: frames}``, only terms with a history)."""


def actor_history_of_env(env, group: str = "actor") -> dict[str, int]:
  """The history length of every term of ``group`` that keeps one, as the env's
  observation manager resolved it (a group-level ``history_length`` applies to all
  its terms); ``{}`` for a group without history or an env without the group."""
  manager = env.unwrapped.observation_manager
  names = manager.active_terms.get(group, [])
  cfgs = manager._group_obs_term_cfgs.get(group, [])
  out = {}
  for name, term in zip(names, cfgs, strict=True):
    if term.history_length > 0:
      if not term.flatten_history_dim:
        raise ValueError(
          f"observation term {group}/{name}: only a flattened history is supported"
        )
      out[name] = int(term.history_length)
  return out


def actor_history_of(path_or_data: str | os.PathLike | dict) -> dict[str, int]:
  """The actor's observation history a ``focusnav train`` checkpoint was trained
  with (``{term: frames}``; ``{}`` for a checkpoint without one, or from before it
  was recorded)."""
  data = (
    path_or_data if isinstance(path_or_data, dict) else load_checkpoint(path_or_data)
  )
  infos = data.get("infos") or {}
  return history_dict(infos.get(ACTOR_HISTORY))


def history_dict(saved) -> dict[str, int]:
  """A saved observation history (``{term: frames}``, or None) as plain types."""
  return {str(k): int(v) for k, v in (saved or {}).items()}


def actor_group(env) -> str:
  """The group an oracle's actor reads in ``env``: ``actor`` in the oracle's world,
  ``teacher`` in a student task's."""
  terms = env.unwrapped.observation_manager.active_terms
  return "actor" if "actor" in terms else "teacher"


def check_history_fits(
  saved: dict[str, int], env, path: str | os.PathLike, group: str | None = None
) -> None:
  """Refuse an env whose ``group`` keeps another observation history than the one a
  checkpoint's actor was trained on (``saved``, from ``actor_history_of``).

  Raises:
    CheckpointMismatchError: The histories differ; the message says how to match.
  """
  group = group or actor_group(env)
  have = actor_history_of_env(env, group)
  if have != saved:
    raise CheckpointMismatchError(
      f"{path} was trained with the actor's observation history {saved or 'none'}, "
      f"the env's {group!r} group keeps {have or 'none'}; build the env with "
      "focusnav.tasks.nav.env_cfgs.with_observation_history (evaluate, distill and "
      "export do) or train with the same --env.observations.actor.history-length"
    )
