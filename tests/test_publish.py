"""Published campaign checkpoints: the newest of each stage goes to the committed
folder (older ones there removed), and a fresh run folder gets them back where the
stages resume from them."""

from __future__ import annotations

import dataclasses

import pytest

from focusnav.workflows import pipeline
from focusnav.workflows.publish import (
  RESTORED_RUN,
  newest_checkpoint,
  publish,
  restore,
  stage_folders,
)


def _touch(path, text="x"):
  path.parent.mkdir(parents=True, exist_ok=True)
  path.write_text(text)
  return path


def test_stage_folders_follow_the_pipeline_layout(tmp_path):
  f = stage_folders(tmp_path / "out", tmp_path / "pub", ("a", "b"), 2, gait=True)
  assert [(x.kind, x.run.relative_to(tmp_path)) for x in f] == [
    ("gait", tmp_path.joinpath("out/gait/seed0").relative_to(tmp_path)),
    ("distill", tmp_path.joinpath("out/distill/a/seed0").relative_to(tmp_path)),
    ("distill", tmp_path.joinpath("out/distill/b/seed0").relative_to(tmp_path)),
    ("gait", tmp_path.joinpath("out/gait/seed1").relative_to(tmp_path)),
    ("distill", tmp_path.joinpath("out/distill/a/seed1").relative_to(tmp_path)),
    ("distill", tmp_path.joinpath("out/distill/b/seed1").relative_to(tmp_path)),
  ]
  assert f[4].published == tmp_path / "pub" / "a" / "seed1"
  one = stage_folders(tmp_path / "out", tmp_path / "pub", ("a",), 1, gait=False)
  assert [x.run for x in one] == [tmp_path / "out" / "distill" / "a"]


def test_publish_then_restore_into_a_fresh_run_folder(tmp_path):
  out, pub = tmp_path / "out", tmp_path / "pub"
  folders = stage_folders(out, pub, ("focusnav",), 1, gait=True)
  gait_dir = out / "gait" / "seed0"
  for it in (25, 50):
    _touch(gait_dir / f"gait_{it}.pt", f"gait{it}")
  _touch(gait_dir / "metrics.jsonl", '{"iteration": 50}\n')
  run_a = out / "distill" / "focusnav" / "exp" / "t0"
  run_b = out / "distill" / "focusnav" / "exp" / "t1"  # a resumed run
  _touch(run_a / "model_99.pt", "m99")
  _touch(run_b / "model_124.pt", "m124")
  _touch(run_b / "params" / "agent.yaml", "agent")
  _touch(pub / "focusnav" / "seed0" / "model_24.pt", "stale")

  copied = publish(folders)
  assert [p.name for p in copied] == ["gait_50.pt", "model_124.pt"]
  assert sorted(p.name for p in (pub / "gait" / "seed0").iterdir()) == [
    "gait_50.pt",
    "metrics.jsonl",
  ]
  student = pub / "focusnav" / "seed0"
  assert (student / "model_124.pt").read_text() == "m124"
  assert not (student / "model_24.pt").exists()  # only the newest stays
  assert (student / "params" / "agent.yaml").read_text() == "agent"
  assert publish(folders) == []  # nothing newer

  fresh = tmp_path / "fresh"
  back = restore(stage_folders(fresh, pub, ("focusnav",), 1, gait=True))
  assert (fresh / "gait" / "seed0" / "gait_50.pt").read_text() == "gait50"
  assert (fresh / "gait" / "seed0" / "metrics.jsonl").is_file()
  restored = fresh / "distill" / "focusnav" / RESTORED_RUN[0] / RESTORED_RUN[1]
  assert back[1] == restored / "model_124.pt"
  # the pipeline's stage finds it as the run to resume (iterations 0..124 done)
  last, it = pipeline._last_checkpoint(fresh / "distill" / "focusnav")
  assert (last, it) == (restored / "model_124.pt", 125)


def test_restore_never_replaces_newer_local_work(tmp_path):
  out, pub = tmp_path / "out", tmp_path / "pub"
  folders = stage_folders(out, pub, ("pgca",), 1, gait=False)
  _touch(pub / "pgca" / "seed0" / "model_49.pt", "old")
  _touch(out / "distill" / "pgca" / "exp" / "t" / "model_74.pt", "new")
  assert restore(folders) == []
  assert newest_checkpoint(folders[0], "run").name == "model_74.pt"


def test_publish_only_needs_a_publish_folder(tmp_path):
  cfg = pipeline.PipelineConfig(
    preset="smoke", out=str(tmp_path), publish_only=True, device="cpu"
  )
  with pytest.raises(ValueError, match="no publish folder"):
    pipeline.run_pipeline(cfg)


def test_the_students_cpu_preset_publishes_to_its_committed_folder(
  tmp_path, monkeypatch
):
  p = pipeline.PRESETS["students-cpu"]
  assert p.publish == "results/students_cpu"
  cfg = pipeline.PipelineConfig(
    preset="students-cpu",
    out=str(tmp_path / "out"),
    methods=("focusnav",),
    publish_only=True,
    device="cpu",
  )
  # no gait warm start in this preset: its stages are the students'
  _touch(
    tmp_path / "out" / "distill" / "focusnav" / "seed0" / "exp" / "t" / "model_3.pt"
  )
  pub = tmp_path / "pub"
  monkeypatch.setitem(
    pipeline.PRESETS, "students-cpu", dataclasses.replace(p, publish=str(pub))
  )
  pipeline.run_pipeline(cfg)
  assert (pub / "focusnav" / "seed0" / "model_3.pt").is_file()
  assert not (pub / "gait").exists()


def test_an_evaluation_is_published_and_restored_by_its_record_count(tmp_path):
  from focusnav.workflows.publish import publish_evaluation, restore_evaluation

  run, pub = tmp_path / "run" / "evaluate", tmp_path / "pub"
  _touch(run / "episodes.jsonl", '{"episode": 0}\n{"episode": 1}\n')
  _touch(run / "evaluate.json", "{}")
  _touch(run / "figures" / "fig6a.png", "png")
  assert publish_evaluation(run, pub)
  assert (pub / "figures" / "fig6a.png").read_text() == "png"
  assert not publish_evaluation(run, pub)  # nothing new
  assert not restore_evaluation(run, pub)  # the run folder is as new
  fresh = tmp_path / "fresh" / "evaluate"
  assert restore_evaluation(fresh, pub)
  assert (fresh / "episodes.jsonl").read_text().count("\n") == 2
  assert (fresh / "evaluate.json").is_file()
  _touch(fresh / "episodes.jsonl", '{"episode": 0}\n{"episode": 1}\n{"episode": 2}\n')
  assert not restore_evaluation(fresh, pub)  # never replaces more records
  assert publish_evaluation(fresh, pub)
  assert (pub / "episodes.jsonl").read_text().count("\n") == 3


def _student(path, it_text, version=None, teacher="pilot"):
  """A minimal distillation checkpoint of a student of ``teacher`` (``version``:
  the pilot version it recorded; None: written before versions were)."""
  import torch

  data = {"teacher_kind": teacher, "text": it_text}
  if version is not None:
    data["pilot_version"] = version
  path.parent.mkdir(parents=True, exist_ok=True)
  torch.save(data, path)
  return path


def test_students_of_another_pilot_are_neither_restored_nor_kept(tmp_path):
  import torch

  from focusnav.locomotion.teacher import PILOT_VERSION, pilot_version_of
  from focusnav.workflows.publish import stale

  assert PILOT_VERSION >= 2
  out, pub = tmp_path / "out", tmp_path / "pub"
  folders = stage_folders(out, pub, ("focusnav", "gallant"), 1, gait=False)
  # focusnav's published student learned from pilot 1 (no key), gallant's from an
  # oracle (never stale); both are ahead of the run folder's.
  old = _student(pub / "focusnav" / "seed0" / "model_99.pt", "old")
  oracle = _student(pub / "gallant" / "seed0" / "model_99.pt", "oracle", None, "oracle")
  assert pilot_version_of(torch.load(old, weights_only=False)) == 1
  assert stale(old) and not stale(oracle) and not stale(None)
  restored = restore(folders)
  assert [p.parent.parent.parent.name for p in restored] == ["gallant"]
  assert newest_checkpoint(folders[0], "run") is None  # focusnav starts afresh
  # This pilot's first checkpoint (9 < 99 iterations) replaces the stale one.
  run = out / "distill" / "focusnav" / "exp" / "t"
  _student(run / "model_9.pt", "new", PILOT_VERSION)
  copied = publish(folders)
  assert [p.name for p in copied] == ["model_9.pt"]
  assert sorted(p.name for p in (pub / "focusnav" / "seed0").glob("*.pt")) == [
    "model_9.pt"
  ]
  assert publish(folders) == []  # now a current one: the iteration rule again
  # A run folder's own stale checkpoint is never published over anything.
  _student(run / "model_199.pt", "older pilot, more iterations", PILOT_VERSION - 1)
  assert publish(folders) == []


def test_an_evaluation_of_another_pilot_is_replaced_not_restored(tmp_path):
  from focusnav.locomotion.teacher import PILOT_VERSION
  from focusnav.workflows.publish import (
    publish_evaluation,
    restore_evaluation,
    stale_records,
  )

  run, pub = tmp_path / "run" / "evaluate", tmp_path / "pub"
  # The published table: more records, of pilot 1 (no key), and Fig. 11 inside.
  _touch(pub / "episodes.jsonl", '{"episode": 0}\n{"episode": 1}\n{"episode": 2}\n')
  _touch(pub / "figures" / "old.png", "png")
  _touch(pub / "fig11" / "episodes.jsonl", '{"episode": 0}\n')
  assert stale_records(pub, PILOT_VERSION) and not stale_records(pub, None)
  assert not restore_evaluation(run, pub, PILOT_VERSION)
  assert restore_evaluation(run, pub, None)  # an oracle campaign: by count
  import shutil

  shutil.rmtree(run)
  line = f'{{"episode": 0, "pilot_version": {PILOT_VERSION}}}\n'
  _touch(run / "episodes.jsonl", line)
  assert not stale_records(run, PILOT_VERSION)
  assert publish_evaluation(run, pub, PILOT_VERSION)  # fewer records, but current
  assert (pub / "episodes.jsonl").read_text() == line
  assert not (pub / "figures").exists()  # the stale table's files are gone
  assert (pub / "fig11" / "episodes.jsonl").is_file()  # its own stage's, kept
  assert not publish_evaluation(run, pub, PILOT_VERSION)  # by count again


def test_students_of_another_recipe_are_neither_restored_nor_kept(tmp_path):
  """A campaign whose recipe holds steer_dock 1.0: a published student of the
  proportional law (steer_dock 0, or a checkpoint older than the field) is not
  restored, and the run's first one of the recipe replaces it."""
  import torch

  from focusnav.locomotion.teacher import PILOT_VERSION
  from focusnav.workflows.publish import stale

  recipe = {"steer_dock": 1.0}
  out, pub = tmp_path / "out", tmp_path / "pub"
  folders = stage_folders(out, pub, ("focusnav", "pgca"), 1, gait=False, recipe=recipe)
  assert folders[0].recipe == (("steer_dock", 1.0),)
  old = _student(pub / "focusnav" / "seed0" / "model_99.pt", "old", PILOT_VERSION)
  data = torch.load(old, weights_only=False)
  torch.save({**data, "model_cfg": {"steer_dock": 0.0}}, old)
  older = _student(pub / "pgca" / "seed0" / "model_99.pt", "no field", PILOT_VERSION)
  assert stale(old, folders[0].recipe) and stale(older, folders[1].recipe)
  assert not stale(old)  # no recipe asked: the pilot alone decides
  assert restore(folders) == []
  run = out / "distill" / "focusnav" / "exp" / "t"
  new = _student(run / "model_9.pt", "new", PILOT_VERSION)
  torch.save({**torch.load(new, weights_only=False), "model_cfg": recipe}, new)
  assert not stale(new, folders[0].recipe)
  assert [p.name for p in publish(folders)] == ["model_9.pt"]
  assert publish(folders) == []
