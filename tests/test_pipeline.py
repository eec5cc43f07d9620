"""``focusnav pipeline``: stages in order, each output handed to the next, finished
stages skipped on a rerun, an interrupted one continued (the stages themselves are
tested with their workflows; ``--preset smoke`` runs them all, see docs/results.md)."""

import dataclasses
import json

import pytest

from focusnav.workflows import pipeline
from focusnav.workflows.pipeline import PipelineConfig, run_pipeline


@pytest.fixture
def fake_stages(monkeypatch, tmp_path):
  calls = []
  fail = {"at": None}

  def record(name, result):
    calls.append(name)
    if fail["at"] == name:
      raise KeyboardInterrupt  # the session stops here
    return result

  monkeypatch.setattr(
    pipeline,
    "_teacher",
    lambda p, out, cfg, b, d: record("teacher", {"checkpoint": "T.pt"}),
  )
  monkeypatch.setattr(
    pipeline, "_dataset", lambda p, out, cfg, b, d: record("dataset", {"folder": "D"})
  )
  monkeypatch.setattr(
    pipeline,
    "_pretrain",
    lambda p, out, cfg, d: record("pretrain", {"checkpoint": "P.pt"}),
  )

  def distill(p, out, cfg, method, teacher, init, b, d, k=0, init_gait=None):
    assert init_gait is None  # no gait stage without the pilot
    assert (teacher, init) == ("T.pt", "P.pt")
    name = f"distill_{method}" + (f"_seed{k}" if p.training_seeds > 1 else "")
    return record(name, {"checkpoint": f"{method}{k}.pt"})

  def evaluate(p, out, cfg, policies, b, d):
    n = p.training_seeds
    assert policies == {
      "oracle": ["T.pt"],
      "gallant": [f"gallant{k}.pt" for k in range(n)],
      "pgca": [f"pgca{k}.pt" for k in range(n)],
    }
    return record("evaluate", {"folder": "E", "report": "E/report.html"})

  monkeypatch.setattr(pipeline, "_distill", distill)
  monkeypatch.setattr(pipeline, "_evaluate", evaluate)
  return calls, fail


def test_stages_run_in_order_and_a_rerun_continues_where_it_stopped(
  fake_stages, tmp_path
):
  calls, fail = fake_stages
  cfg = PipelineConfig(
    preset="smoke", out=str(tmp_path), methods=("gallant", "pgca"), device="cpu"
  )
  fail["at"] = "distill_pgca"
  with pytest.raises(KeyboardInterrupt):
    run_pipeline(cfg)
  assert calls == ["teacher", "dataset", "pretrain", "distill_gallant", "distill_pgca"]
  state = json.loads((tmp_path / "pipeline.json").read_text())
  assert sorted(state["stages"]) == [
    "dataset",
    "distill_gallant",
    "pretrain",
    "teacher",
  ]
  assert all(s["done"] for s in state["stages"].values())
  calls.clear()
  fail["at"] = None
  state = run_pipeline(cfg)
  assert calls == ["distill_pgca", "evaluate"]  # finished stages are skipped
  assert state["stages"]["evaluate"]["report"] == "E/report.html"
  calls.clear()
  run_pipeline(cfg)
  assert calls == []


def test_bad_pipeline_input_is_refused(tmp_path, fake_stages):
  with pytest.raises(ValueError, match="unknown method 'dance'"):
    run_pipeline(PipelineConfig(out=str(tmp_path), methods=("dance",)))
  run_pipeline(
    PipelineConfig(out=str(tmp_path), methods=("gallant", "pgca"), device="cpu")
  )
  with pytest.raises(ValueError, match="preset 'smoke', not 'cpu'"):
    run_pipeline(PipelineConfig(preset="cpu", out=str(tmp_path), device="cpu"))


def test_the_paper_preset_distils_three_training_seeds_per_method(
  fake_stages, tmp_path, monkeypatch
):
  calls, _ = fake_stages
  assert pipeline.PRESETS["paper"].training_seeds == 3
  assert pipeline.PRESETS["paper"].eval_seeds == 3
  monkeypatch.setitem(
    pipeline.PRESETS,
    "smoke",
    dataclasses.replace(pipeline.PRESETS["smoke"], training_seeds=3),
  )
  run_pipeline(
    PipelineConfig(out=str(tmp_path), methods=("gallant", "pgca"), device="cpu")
  )
  assert calls[3:] == [  # seed by seed
    *(f"distill_{m}_seed{k}" for k in range(3) for m in ("gallant", "pgca")),
    "evaluate",
  ]


def test_kickstart_reaches_the_teacher_stage(tmp_path, monkeypatch):
  import focusnav.workflows.train as train

  seen = []
  monkeypatch.setattr(train, "run_train", lambda task, cfg: seen.append((task, cfg)))
  monkeypatch.setattr(pipeline, "_last_checkpoint", lambda root: (None, 0))
  p = pipeline.PRESETS["smoke"]
  cfg = PipelineConfig(out=str(tmp_path), kickstart="pilot", device="cpu")
  pipeline._teacher(p, tmp_path, cfg, "mujoco-c", "cpu")
  ((task, train_cfg),) = seen
  assert task == p.teacher_task and train_cfg.kickstart == "pilot"
  assert train_cfg.kick == p.kick and train_cfg.kick is not p.kick  # a copy
  assert pipeline.PRESETS["paper"].kick.replay_iterations == 2
  assert train_cfg.head == p.teacher_head == "mlp"


def test_the_teacher_head_reaches_the_teacher_stage(tmp_path, monkeypatch):
  import focusnav.workflows.train as train

  seen = []
  monkeypatch.setattr(train, "run_train", lambda task, cfg: seen.append(cfg))
  monkeypatch.setattr(pipeline, "_last_checkpoint", lambda root: (None, 0))
  p = pipeline.PRESETS["smoke"]
  cfg = PipelineConfig(out=str(tmp_path), teacher_head="prior", device="cpu")
  pipeline._teacher(p, tmp_path, cfg, "mujoco-c", "cpu")
  assert [c.head for c in seen] == ["prior"]


def test_a_rerun_keeps_the_kickstart_flag(tmp_path, fake_stages):
  run_pipeline(
    PipelineConfig(out=str(tmp_path), methods=("gallant", "pgca"), device="cpu")
  )
  with pytest.raises(ValueError, match="with --kickstart None, not pilot"):
    run_pipeline(PipelineConfig(out=str(tmp_path), kickstart="pilot", device="cpu"))


def test_the_students_cpu_preset_learns_from_the_pilot_and_the_committed_perception(
  fake_stages, tmp_path, monkeypatch
):
  """No teacher, dataset or pretraining stage: three seeds of each method distilled
  from the pilot with the committed walking perception, frozen; the pilot is the
  evaluation's reference row."""
  calls, _ = fake_stages
  p = pipeline.PRESETS["students-cpu"]
  assert (p.teacher, p.freeze_perception, p.training_seeds, p.eval_seeds) == (
    "pilot",
    True,
    3,
    3,
  )
  assert p.episodes >= 30 and p.reference == "paper"
  # The prior head with the steering law docking within 1 m of the goal, no gait
  # warm start (docs/results.md).
  assert (p.head, p.steer, p.steer_dock, p.gait_iterations) == ("prior", True, 1.0, 0)
  seen = {}

  def gait(p, out, cfg, b, d, k):
    calls.append(f"gait_seed{k}")
    return {"checkpoint": f"gait{k}.pt"}

  def distill(p, out, cfg, method, teacher, init, b, d, k=0, init_gait=None):
    seen[(method, k)] = (teacher, init, init_gait)
    calls.append(f"distill_{method}_seed{k}")
    return {"checkpoint": f"{method}{k}.pt"}

  def evaluate(p, out, cfg, policies, b, d):
    seen["policies"] = policies
    calls.append("evaluate")
    return {"folder": "E", "report": "E/report.html"}

  def fig11(p, out, cfg, policies, b, d, scenes=None):
    seen["fig11"] = (policies, scenes)
    calls.append("fig11")
    return {"folder": "F", "report": "F/report.html", "best_training_seeds": {}}

  monkeypatch.setattr(pipeline, "_gait", gait)
  monkeypatch.setattr(pipeline, "_distill", _writing(distill))
  monkeypatch.setattr(pipeline, "_evaluate", evaluate)
  monkeypatch.setattr(pipeline, "_fig11", fig11)
  pub = _published_to(monkeypatch, tmp_path / "pub")
  cfg = PipelineConfig(
    preset="students-cpu", out=str(tmp_path), methods=("gallant", "pgca"), device="cpu"
  )
  run_pipeline(cfg)
  # no gait warm start: each seed's methods start from the steering law
  assert calls == [
    *(
      name
      for k in range(3)
      for name in (f"distill_gallant_seed{k}", f"distill_pgca_seed{k}")
    ),
    "evaluate",
    "fig11",  # then Fig. 11's scenes for each method's best seed
  ]
  assert seen["fig11"] == (seen["policies"], None)
  assert seen[("gallant", 2)] == ("pilot", p.init, None)
  assert seen[("pgca", 2)] == ("pilot", p.init, None)
  # The published copies are evaluated (their paths outlive the run folder).
  assert seen["policies"] == {
    "pilot": ["pilot"],
    "gallant": [str(pub / "gallant" / f"seed{k}" / "model_299.pt") for k in range(3)],
    "pgca": [str(pub / "pgca" / f"seed{k}" / "model_299.pt") for k in range(3)],
  }
  with pytest.raises(ValueError, match="--init None, not other.pt"):
    run_pipeline(dataclasses.replace(cfg, init="other.pt"))
  with pytest.raises(FileNotFoundError, match="missing.pt is not there"):
    run_pipeline(dataclasses.replace(cfg, out=str(tmp_path / "b"), init="missing.pt"))


def test_a_run_with_another_perception_leaves_the_published_students_alone(
  fake_stages, tmp_path, monkeypatch
):
  """``--init`` away from the preset's: the published students (trained from the
  preset's perception) are not restored into the run nor overwritten by it, its own
  students are trained and evaluated from the run folder, and ``--publish-only`` is
  refused."""
  pub = _published_to(monkeypatch, tmp_path / "pub")
  p = pipeline.PRESETS["students-cpu"]
  campaign = pub / "gallant" / "seed0" / "model_299.pt"
  campaign.parent.mkdir(parents=True)
  campaign.write_bytes(b"the campaign's student")
  trained, seen = [], {}

  def distill(p, out, cfg, method, teacher, init, b, d, k=0, init_gait=None):
    trained.append((method, k, init))

  def evaluate(p, out, cfg, policies, b, d):
    seen["policies"] = policies
    return {"folder": "E", "report": "E/report.html"}

  monkeypatch.setattr(pipeline, "_distill", _writing(distill))
  monkeypatch.setattr(pipeline, "_evaluate", evaluate)
  wide = tmp_path / "wide.pt"
  wide.write_bytes(b"another perception")
  cfg = PipelineConfig(
    preset="students-cpu",
    out=str(tmp_path / "run"),
    methods=("gallant",),
    device="cpu",
    init=str(wide),
    seeds=(0,),
    eval_scenarios=("flat-static",),
  )
  assert pipeline.recipe_changes(cfg, p) == [f"--init {wide}"]
  assert pipeline.recipe_changes(dataclasses.replace(cfg, init=p.init), p) == []
  proportional = dataclasses.replace(cfg, init=p.init, steer_dock=0.0)
  assert pipeline.recipe_changes(proportional, p) == ["--steer-dock 0"]
  docking = dataclasses.replace(proportional, steer_dock=p.steer_dock)
  assert pipeline.recipe_changes(docking, p) == []
  run_pipeline(cfg)
  assert trained == [("gallant", 0, str(wide))]
  assert campaign.read_bytes() == b"the campaign's student"
  run = (
    tmp_path / "run" / "distill" / "gallant" / "seed0" / "run" / "t" / "model_299.pt"
  )
  assert seen["policies"]["gallant"] == [str(run)]
  assert not (tmp_path / "run" / "distill" / "gallant" / "seed0" / "published").exists()
  with pytest.raises(ValueError, match="not the preset's to publish"):
    run_pipeline(dataclasses.replace(cfg, publish_only=True))


def _published_to(monkeypatch, folder):
  """The students-cpu preset publishing to ``folder`` (not the repository's)."""
  monkeypatch.setitem(
    pipeline.PRESETS,
    "students-cpu",
    dataclasses.replace(
      pipeline.PRESETS["students-cpu"],
      publish=str(folder),
      publish_evaluation=str(folder / "evaluation"),
    ),
  )
  return folder


def _writing(distill):
  """A fake distill stage that also leaves its checkpoint where a real one would."""

  def run(p, out, cfg, method, teacher, init, b, d, k=0, init_gait=None):
    distill(p, out, cfg, method, teacher, init, b, d, k, init_gait)
    path = out / "distill" / method / f"seed{k}" / "run" / "t" / "model_299.pt"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"checkpoint")
    return {"checkpoint": str(path)}

  return run


def test_the_first_seeds_are_evaluated_while_later_ones_train(
  fake_stages, tmp_path, monkeypatch
):
  """``--seeds 0 1 --eval-scenarios ...``: the whole seeds' published students on
  those scenarios; a share must start at seed 0 (records number seeds in order)."""
  calls, _ = fake_stages
  asked = []

  def distill(p, out, cfg, method, teacher, init, b, d, k=0, init_gait=None):
    calls.append(f"distill_{method}_seed{k}")

  def evaluate(p, out, cfg, policies, b, d):
    asked.append((p.scenarios, policies))
    return {"folder": "E", "report": "E/report.html"}

  monkeypatch.setattr(
    pipeline, "_gait", lambda p, out, cfg, b, d, k: {"checkpoint": f"gait{k}.pt"}
  )
  monkeypatch.setattr(pipeline, "_distill", _writing(distill))
  monkeypatch.setattr(pipeline, "_evaluate", evaluate)
  pub = _published_to(monkeypatch, tmp_path / "pub")
  cfg = PipelineConfig(
    preset="students-cpu", out=str(tmp_path / "run"), methods=("pgca",), device="cpu"
  )
  state = run_pipeline(
    dataclasses.replace(cfg, seeds=(0, 1), eval_scenarios=("flat-static",))
  )
  assert calls == ["distill_pgca_seed0", "distill_pgca_seed1"]
  assert asked == [
    (
      ("flat-static",),
      {
        "pilot": ["pilot"],
        "pgca": [str(pub / "pgca" / f"seed{k}" / "model_299.pt") for k in (0, 1)],
      },
    )
  ]
  assert (pub / "pgca" / "seed1" / "model_299.pt").read_bytes() == b"checkpoint"
  assert "evaluate" not in state["stages"]
  with pytest.raises(ValueError, match="first training seeds, 0 to j - 1"):
    run_pipeline(dataclasses.replace(cfg, seeds=(1,), eval_scenarios=("flat-static",)))


def test_a_distill_stage_passes_the_presets_schedule(tmp_path, monkeypatch):
  import focusnav.workflows.distill as distill

  seen = []
  monkeypatch.setattr(distill, "run_distill", lambda task, cfg: seen.append(cfg))
  monkeypatch.setattr(pipeline, "_last_checkpoint", lambda root: (None, 0))
  p = pipeline.PRESETS["students-cpu"]
  cfg = PipelineConfig(preset="students-cpu", out=str(tmp_path), device="cpu")
  pipeline._distill(
    p, tmp_path, cfg, "pgca", "pilot", p.init, "mujoco-c", "cpu", 2, "g.pt"
  )
  (d,) = seen
  assert (d.teacher, d.method, d.seed) == ("pilot", "pgca", 2)
  assert (d.iterations, d.init_gait) == (p.distill_iterations, "g.pt")
  assert (d.head, d.steer) == ("prior", True)
  assert (d.beta_start, d.beta_decay) == (p.beta_start, p.beta_decay)
  assert (d.replay_rollouts, d.learning_rate, d.num_learning_epochs) == (
    p.distill_replay,
    p.distill_learning_rate,
    p.distill_epochs,
  )
  assert d.freeze_perception and d.init == p.init and d.resume is None
  assert (d.freeze_waypoints, d.rollouts_per_batch) == (
    p.freeze_waypoints,
    p.distill_rollouts_per_batch,
  )
  assert d.log_root == str(tmp_path / "distill" / "pgca" / "seed2")
  assert d.env.scene.num_envs == 16
  # The task's own terrain, as a plain ``focusnav distill`` run has it.
  assert d.env.scene.terrain.terrain_generator.num_rows == 10
  assert d.env.scene.terrain.max_init_terrain_level == 4


def test_a_gait_stage_passes_the_presets_schedule(tmp_path, monkeypatch):
  """Seed k's warm start: the preset's schedule, seed ``cfg.seed + k``, the
  task's own terrain at the preset's envs, in ``out/gait/seed<k>``."""
  import focusnav.workflows.gait as gait

  seen = []
  monkeypatch.setattr(gait, "run_gait", lambda cfg: seen.append(cfg) or "g.pt")
  # students-cpu without its steering law, with the gait warm start it had before
  p = dataclasses.replace(
    pipeline.PRESETS["students-cpu"], gait_iterations=120, steer=False
  )
  cfg = PipelineConfig(preset="students-cpu", out=str(tmp_path), seed=3, device="cpu")
  result = pipeline._gait(p, tmp_path, cfg, "mujoco-c", "cpu", 1)
  (g,) = seen
  assert result == {"checkpoint": "g.pt", "iterations": p.gait_iterations}
  assert (g.gait.iterations, g.gait.seed, g.gait.epochs) == (
    p.gait_iterations,
    4,
    p.gait.epochs,
  )
  assert p.gait.seed == 0  # the preset's own config is not changed
  assert g.out == str(tmp_path / "gait" / "seed1")
  assert (g.head, g.steer) == ("prior", False)
  assert g.env.scene.num_envs == p.gait_envs
  assert g.env.scene.terrain.terrain_generator.num_rows == 10


def test_runs_sharing_a_folder_split_the_training_seeds(
  fake_stages, tmp_path, monkeypatch
):
  """``--seeds``: each run does its seeds' stages only and leaves the evaluation;
  ``pipeline.json`` keeps the stages of both; a run of all seeds then evaluates."""
  calls, _ = fake_stages
  monkeypatch.setitem(
    pipeline.PRESETS,
    "smoke",
    dataclasses.replace(pipeline.PRESETS["smoke"], training_seeds=3),
  )
  cfg = PipelineConfig(out=str(tmp_path), methods=("gallant", "pgca"), device="cpu")
  first = run_pipeline(dataclasses.replace(cfg, seeds=(2,)))
  assert calls[3:] == ["distill_gallant_seed2", "distill_pgca_seed2"]
  # A second run that read pipeline.json before the first one wrote its stages.
  load_state = pipeline._load_state
  monkeypatch.setattr(
    pipeline, "_load_state", lambda out, cfg: {"preset": "smoke", "stages": {}}
  )
  calls.clear()
  run_pipeline(dataclasses.replace(cfg, seeds=(0, 1)))
  # Its first write took in the stages the first run had written: the dataset and
  # the pretraining are not done again.
  assert calls == [
    "teacher",
    *(f"distill_{m}_seed{k}" for k in (0, 1) for m in ("gallant", "pgca")),
  ]
  monkeypatch.setattr(pipeline, "_load_state", load_state)
  state = json.loads((tmp_path / "pipeline.json").read_text())
  assert "distill_pgca_seed2" in state["stages"]  # kept through the second write
  assert "distill_pgca_seed0" in state["stages"]
  assert "evaluate" not in state["stages"] and "evaluate" not in first["stages"]
  calls.clear()
  run_pipeline(cfg)
  assert calls == ["evaluate"]
  with pytest.raises(ValueError, match="training seeds 0 to 2"):
    run_pipeline(dataclasses.replace(cfg, seeds=(3,)))
  with pytest.raises(ValueError, match="each named once"):
    run_pipeline(dataclasses.replace(cfg, seeds=(1, 1)))


def test_runs_sharing_a_folder_split_the_evaluation_by_scenario(
  fake_stages, tmp_path, monkeypatch
):
  """``--eval-scenarios``: a run evaluates its share of the preset's scenarios and
  leaves the stage open; a run of every scenario then closes it."""
  calls, _ = fake_stages
  monkeypatch.setitem(
    pipeline.PRESETS,
    "smoke",
    dataclasses.replace(
      pipeline.PRESETS["smoke"], scenarios=("flat-static", "flat-dynamic")
    ),
  )
  asked = []

  def evaluate(p, out, cfg, policies, b, d):
    asked.append(p.scenarios)
    return {"folder": "E", "report": "E/report.html"}

  monkeypatch.setattr(pipeline, "_evaluate", evaluate)
  cfg = PipelineConfig(out=str(tmp_path), methods=("gallant",), device="cpu")
  state = run_pipeline(dataclasses.replace(cfg, eval_scenarios=("flat-dynamic",)))
  assert asked == [("flat-dynamic",)] and "evaluate" not in state["stages"]
  run_pipeline(dataclasses.replace(cfg, eval_scenarios=("flat-static",)))
  assert asked[-1] == ("flat-static",)
  state = run_pipeline(cfg)
  assert asked[-1] == ("flat-static", "flat-dynamic") and state["stages"]["evaluate"]
  assert calls.count("distill_gallant") == 1  # the stages before ran once
  with pytest.raises(ValueError, match="each named once"):
    run_pipeline(dataclasses.replace(cfg, eval_scenarios=("stairs-16cm",)))


def test_the_command_line_ends_a_share_without_an_evaluation(
  fake_stages, tmp_path, monkeypatch, capsys
):
  """``focusnav pipeline --seeds 2``: its stages, then a line saying the share is
  done (no report: the evaluation is another run's)."""
  from focusnav.cli import pipeline_main

  monkeypatch.setitem(
    pipeline.PRESETS,
    "smoke",
    dataclasses.replace(pipeline.PRESETS["smoke"], training_seeds=3),
  )
  argv = ["--out", str(tmp_path), "--methods", "gallant", "pgca", "--device", "cpu"]
  pipeline_main([*argv, "--seeds", "2"])
  assert "this share is done" in capsys.readouterr().out
  pipeline_main(argv)
  assert "report E/report.html" in capsys.readouterr().out


def _record(method, k, scenario, success, traverse):
  return {
    "method": method,
    "checkpoint": k,
    "scenario": scenario,
    "success": success,
    "traverse_rate": traverse,
  }


def test_the_best_training_seed_by_success_then_traverse_then_the_lower_seed():
  from focusnav.workflows.pipeline import best_training_seeds

  records = [
    # focusnav: seed 1 succeeds most (1 of 2 against 0 of 2)
    _record("focusnav", 0, "flat-static", 0.0, 0.9),
    _record("focusnav", 0, "flat-static", 0.0, 0.9),
    _record("focusnav", 1, "flat-static", 1.0, 0.2),
    _record("focusnav", 1, "flat-static", 0.0, 0.2),
    # pgca: equal success, seed 2 covers more of the way
    _record("pgca", 0, "flat-static", 1.0, 0.5),
    _record("pgca", 2, "flat-static", 1.0, 0.6),
    # gallant: a tie on both: the lower seed; other scenarios do not count
    _record("gallant", 1, "flat-static", 0.0, 0.5),
    _record("gallant", 0, "flat-static", 0.0, 0.5),
    _record("gallant", 2, "slope-22", 1.0, 1.0),
  ]
  best = best_training_seeds(records, ("focusnav", "pgca", "gallant"), ("flat-static",))
  assert best == {"focusnav": 1, "pgca": 2, "gallant": 0}
  with pytest.raises(ValueError, match="no evaluation records of wgsca_only"):
    best_training_seeds(records, ("wgsca_only",), ("flat-static",))


def test_the_fig11_stage_evaluates_the_best_seeds_and_can_be_shared(
  fake_stages, tmp_path, monkeypatch
):
  """Fig. 11's scenes for the pilot and each method's best seed, after the
  evaluation; a run naming some of the scenes does that share only."""
  import focusnav.workflows.evaluate as evaluate_mod
  from focusnav.evaluation.table import FIG11_SCENES

  def distill(p, out, cfg, method, teacher, init, b, d, k=0, init_gait=None):
    pass

  monkeypatch.setattr(
    pipeline, "_gait", lambda p, out, cfg, b, d, k: {"checkpoint": f"gait{k}.pt"}
  )
  monkeypatch.setattr(pipeline, "_distill", _writing(distill))

  def evaluate(p, out, cfg, policies, b, d):
    path = out / "evaluate" / "episodes.jsonl"
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = [_record("pgca", k, "flat-static", float(k == 1), 0.5) for k in range(3)]
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return {"folder": "E", "report": "E/report.html"}

  monkeypatch.setattr(pipeline, "_evaluate", evaluate)
  asked = []

  def run_evaluate(ecfg, write_figures=True):
    asked.append(
      (ecfg.policy, ecfg.scenarios, ecfg.seeds, ecfg.episodes, write_figures)
    )
    return {"episodes": 0}

  monkeypatch.setattr(evaluate_mod, "run_evaluate", run_evaluate)
  pub = _published_to(monkeypatch, tmp_path / "pub")
  p = pipeline.PRESETS["students-cpu"]
  cfg = PipelineConfig(
    preset="students-cpu", out=str(tmp_path / "run"), methods=("pgca",), device="cpu"
  )
  with pytest.raises(ValueError, match="run the evaluation first"):
    run_pipeline(dataclasses.replace(cfg, eval_scenarios=("slope-22",)))
  state = run_pipeline(cfg)
  best = str(pub / "pgca" / "seed1" / "model_299.pt")
  assert asked == [
    (("pilot=pilot", f"pgca={best}"), FIG11_SCENES, (0,), p.fig11_episodes, True)
  ]
  assert state["stages"]["fig11"]["best_training_seeds"] == {"pgca": 1}
  run_pipeline(dataclasses.replace(cfg, eval_scenarios=("slope-22", "stairs-16cm")))
  assert asked[-1][1:] == (("slope-22", "stairs-16cm"), (0,), p.fig11_episodes, False)
  with pytest.raises(ValueError, match="leave out --seeds"):
    run_pipeline(dataclasses.replace(cfg, seeds=(0,), eval_scenarios=("slope-22",)))
  with pytest.raises(ValueError, match="each named once"):  # no mixing of the two
    run_pipeline(dataclasses.replace(cfg, eval_scenarios=("slope-22", "flat-static")))
