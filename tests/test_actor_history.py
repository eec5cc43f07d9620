"""An oracle whose actor reads a history of its observations: the config helpers and
the refusal of an env of another history. The readers of such a checkpoint (resume,
play, export, distill's teacher, imitation, evaluate) run on the smoke teacher of
``tests/test_cli.py``, which is trained with a history."""

from types import SimpleNamespace

import pytest
from mjlab.tasks.registry import load_env_cfg

from focusnav.io import CheckpointMismatchError
from focusnav.learning.checkpoint import (
  check_history_fits,
)
from focusnav.tasks.nav import ORACLE_FLAT
from focusnav.tasks.nav.env_cfgs import (
  observation_history,
  scenario_env_cfg,
  with_observation_history,
)

FRAMES = 3


def test_with_observation_history_sets_each_term_and_copies():
  cfg = load_env_cfg(ORACLE_FLAT)
  terms = list(cfg.observations["actor"].terms)
  assert observation_history(cfg, "actor") == {}
  out = with_observation_history(cfg, "actor", {terms[0]: 2, terms[1]: 5})
  assert observation_history(out, "actor") == {terms[0]: 2, terms[1]: 5}
  assert observation_history(cfg, "actor") == {}  # the input is left as it was
  assert observation_history(out, "critic") == {}  # though groups share terms
  assert with_observation_history(cfg, "actor", {}) is cfg
  cfg.observations["actor"].history_length = 4  # a group-level length: every term
  assert observation_history(cfg, "actor") == {t: 4 for t in terms}
  with pytest.raises(ValueError, match="lacks"):
    with_observation_history(cfg, "actor", {"no_such_term": 2})
  with pytest.raises(ValueError, match="not in the env"):
    with_observation_history(cfg, "nope", {terms[0]: 2})
  with pytest.raises(ValueError, match=">= 1 frame"):
    with_observation_history(cfg, "actor", {terms[0]: 0})


def test_the_teacher_group_gets_the_history_and_the_student_does_not():
  cfg = scenario_env_cfg("flat-static", num_envs=1, num_rows=1, student=True)
  terms = list(cfg.observations["teacher"].terms)
  out = with_observation_history(cfg, "teacher", {t: FRAMES for t in terms})
  assert observation_history(out, "teacher") == {t: FRAMES for t in terms}
  assert observation_history(out, "student") == {}  # S_p stays one frame


def _fake_env(history: dict[str, int], names: list[str]):
  cfgs = [
    SimpleNamespace(history_length=history.get(n, 0), flatten_history_dim=True)
    for n in names
  ]
  om = SimpleNamespace(
    active_terms={"actor": names}, _group_obs_term_cfgs={"actor": cfgs}
  )
  return SimpleNamespace(unwrapped=SimpleNamespace(observation_manager=om))


def test_an_env_of_another_history_is_refused_with_the_reason():
  names = ["joint_pos", "actions"]
  check_history_fits({"joint_pos": 3}, _fake_env({"joint_pos": 3}, names), "m.pt")
  with pytest.raises(CheckpointMismatchError, match="history"):
    check_history_fits({"joint_pos": 3}, _fake_env({}, names), "m.pt")
  with pytest.raises(CheckpointMismatchError, match="none"):
    check_history_fits({}, _fake_env({"actions": 2}, names), "m.pt")
