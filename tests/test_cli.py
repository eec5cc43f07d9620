"""Training, checkpoints, resume, play and the CLI's error paths."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from mjlab.tasks.registry import load_env_cfg, load_rl_cfg

from focusnav.cloud_layout import VALID
from focusnav.io import CheckpointMismatchError, atomic_torch_save
from focusnav.learning.checkpoint import checkpoints_in
from focusnav.tasks.nav import ORACLE_FLAT, ORACLE_ROUGH
from focusnav.workflows.play import play
from focusnav.workflows.train import TrainConfig, run_train

pytestmark = pytest.mark.slow  # builds simulated worlds and starts subprocesses


def small_cfg(tmp_path: Path, iterations: int = 2) -> TrainConfig:
  env = load_env_cfg(ORACLE_FLAT)
  env.scene.num_envs = 2
  env.scene.terrain.terrain_generator.num_rows = 1
  env.scene.terrain.max_init_terrain_level = 0
  cfg = TrainConfig(
    env=env, agent=load_rl_cfg(ORACLE_FLAT), log_root=str(tmp_path), smoke=True
  )
  cfg.agent.max_iterations = iterations
  return cfg


HISTORY = 2
"""Frames of the smoke teacher's actor history: every reader of the checkpoint below
(resume, play in both worlds, export, distill, imitation, evaluate) must build it."""


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
  tmp = tmp_path_factory.mktemp("train")
  cfg = small_cfg(tmp)
  cfg.env.observations["actor"].history_length = HISTORY
  run_dir = run_train(ORACLE_FLAT, cfg)
  return cfg, run_dir


def test_smoke_run_writes_checkpoints_in(trained):
  cfg, run_dir = trained
  ckpts = checkpoints_in(run_dir)
  assert [p.name for p in ckpts][-1] == "model_1.pt"
  data = torch.load(ckpts[-1], weights_only=False)
  assert data["iter"] == 1
  assert "optimizer_state_dict" in data and "actor_state_dict" in data
  assert not list(run_dir.glob(".model_*"))  # no temp files left behind


def test_the_checkpoint_records_the_actors_history_and_its_input_fits_it(trained):
  """The actor reads HISTORY frames of every term: HISTORY times the input of the
  committed oracle, trained on the same terms without a history (whose checkpoint,
  from before the key existed, reads as none); the evaluation gives it a world of
  its own beside a policy of the plain oracle world."""
  from focusnav.evaluation.policies import OraclePolicy, load_policy
  from focusnav.learning.checkpoint import actor_history_of
  from focusnav.workflows.evaluate import env_kind

  cfg, run_dir = trained
  ckpt = checkpoints_in(run_dir)[-1]
  terms = list(cfg.env.observations["actor"].terms)
  assert actor_history_of(ckpt) == {t: HISTORY for t in terms}
  ours = torch.load(ckpt, weights_only=False)["actor_state_dict"]
  plain_path = "results/oracle_kickstart_cpu/model_190.pt"
  plain = torch.load(plain_path, map_location="cpu", weights_only=False)
  assert actor_history_of(plain) == {}
  key = "obs_normalizer._mean"  # [1, actor input]
  assert ours[key].shape[1] == HISTORY * plain["actor_state_dict"][key].shape[1]
  policy = load_policy(str(ckpt))
  assert isinstance(policy, OraclePolicy)
  assert env_kind(policy) == ("oracle", tuple(sorted((t, HISTORY) for t in terms)))
  assert env_kind(load_policy(plain_path)) == ("oracle", ())
  assert env_kind(load_policy("scripted:stand")) == ("oracle", ())


def test_resume_continues_iterations_and_optimizer(trained, tmp_path):
  cfg, run_dir = trained
  last = checkpoints_in(run_dir)[-1]
  resumed = small_cfg(tmp_path, iterations=2)
  resumed.resume = str(last)
  new_dir = run_train(ORACLE_FLAT, resumed)
  data = torch.load(checkpoints_in(new_dir)[-1], weights_only=False)
  assert data["iter"] == 2  # continued from iteration 1
  old = torch.load(last, weights_only=False)
  assert old["optimizer_state_dict"]["state"], "optimiser state was saved"
  step_old = old["optimizer_state_dict"]["state"][0]["step"]
  step_new = data["optimizer_state_dict"]["state"][0]["step"]
  assert float(step_new) > float(step_old)


def test_play_loads_checkpoint_and_reports_metrics(trained):
  """A checkpoint trained on the Warp backend plays on the C backend."""
  cfg, run_dir = trained
  env_cfg = load_env_cfg(ORACLE_FLAT, play=True)
  env_cfg.scene.num_envs = 2
  env_cfg.scene.terrain.terrain_generator.num_rows = 1
  env_cfg.sim.backend = "mujoco-c"
  episodes, track, env = play(
    ORACLE_FLAT, env_cfg, cfg.agent, str(checkpoints_in(run_dir)[-1]), 2, "cpu"
  )
  env.close()
  assert len(episodes) == 2
  for ep in episodes:
    assert 0.0 <= ep["traverse_rate"] <= 1.0
    assert 0.0 < ep["stability"] <= 1.0
    assert ep["success"] in (0.0, 1.0)
    assert ep["duration_s"] > 0
  assert len(track.robot_xy) > 10
  # The track is env 0's first episode: it starts where that episode's robot started,
  # and the moving obstacles' tracks record motion, not one aliased final position.
  assert abs(track.robot_xy[0] - track.start_xy).max() < 1e-4
  for xy in track.obstacles_xy.values():
    assert abs(xy[-1] - xy[0]).max() > 0.05


def test_runner_reads_a_checkpoint_once(trained, monkeypatch):
  from pathlib import Path as _Path

  from focusnav.learning.checkpoint import actor_history_of
  from focusnav.tasks.nav.env_cfgs import with_observation_history
  from focusnav.workflows.common import build_env, build_runner

  cfg, run_dir = trained
  env_cfg = load_env_cfg(ORACLE_FLAT, play=True)
  env_cfg.scene.num_envs = 1
  env_cfg.scene.terrain.terrain_generator.num_rows = 1
  ckpt = checkpoints_in(run_dir)[-1]
  env = build_env(env_cfg, "cpu")  # without the actor's history: refused, and why
  try:
    with pytest.raises(CheckpointMismatchError, match="observation history"):
      build_runner(ORACLE_FLAT, env, cfg.agent, None, "cpu").load(str(ckpt))
  finally:
    env.close()
  env = build_env(
    with_observation_history(env_cfg, "actor", actor_history_of(ckpt)), "cpu"
  )
  try:
    runner = build_runner(ORACLE_FLAT, env, cfg.agent, None, "cpu")
    reads, loads = [], []
    read_bytes, load = _Path.read_bytes, torch.load
    monkeypatch.setattr(_Path, "read_bytes", lambda p: reads.append(p) or read_bytes(p))
    monkeypatch.setattr(torch, "load", lambda *a, **k: loads.append(1) or load(*a, **k))
    runner.load(str(checkpoints_in(run_dir)[-1]))
  finally:
    env.close()
  assert len(reads) == 1 and len(loads) == 1
  assert runner.current_learning_iteration == 1


def test_checkpoint_of_other_shape_names_the_tensor(trained, tmp_path):
  cfg, run_dir = trained
  data = torch.load(checkpoints_in(run_dir)[-1], weights_only=False)
  key = next(k for k in data["actor_state_dict"] if k.endswith("weight"))
  w = data["actor_state_dict"][key]
  data["actor_state_dict"][key] = torch.zeros(w.shape[0] + 1, *w.shape[1:])
  bad = tmp_path / "bad.pt"
  atomic_torch_save(data, bad)
  env_cfg = load_env_cfg(ORACLE_FLAT, play=True)
  env_cfg.scene.num_envs = 1
  env_cfg.scene.terrain.terrain_generator.num_rows = 1
  with pytest.raises(CheckpointMismatchError, match=key.replace(".", r"\.")):
    play(ORACLE_FLAT, env_cfg, cfg.agent, str(bad), 1, "cpu")
  (tmp_path / "junk.pt").write_text("not a checkpoint")
  with pytest.raises(CheckpointMismatchError, match="not a readable checkpoint"):
    play(ORACLE_FLAT, env_cfg, cfg.agent, str(tmp_path / "junk.pt"), 1, "cpu")


def focusnav(*args: str) -> subprocess.CompletedProcess:
  return subprocess.run(
    [sys.executable, "-m", "focusnav.cli", *args],
    capture_output=True,
    text=True,
    timeout=300,
  )


def test_the_entry_point_runs_and_lists_tasks(capsys):
  out = focusnav("--help")  # the installed module as a user runs it
  assert out.returncode == 0 and "sim2sim --onnx PATH" in out.stdout
  # The task list in this process (a fresh one spends 10 s importing mjlab's tasks).
  code, text = run_main(capsys, "tasks")
  assert code == 0 and ORACLE_FLAT in text and ORACLE_ROUGH + "-Play" in text


def run_main(capsys, *args: str) -> tuple[int, str]:
  """``focusnav ARGS`` in this process: exit code and everything printed."""
  from focusnav.cli import main

  code = 0
  try:
    main(list(args))
  except SystemExit as exc:
    code = exc.code if isinstance(exc.code, int) else 1
  out = capsys.readouterr()
  return code, out.out + out.err


def test_cli_rejects_unknown_task_ids(capsys):
  code, text = run_main(capsys, "train", "FocusNav-Oracle-Moon-Unitree-G1")
  assert code == 2
  assert "unknown task id 'FocusNav-Oracle-Moon-Unitree-G1'" in text
  assert ORACLE_ROUGH in text


def test_cli_malformed_flag_names_the_flag(capsys):
  code, text = run_main(capsys, "train", ORACLE_FLAT, "--env.scene.num-envs", "many")
  assert code != 0
  assert "--env.scene.num-envs" in text


def test_cli_refuses_a_flag_given_twice(capsys):
  """tyro keeps the last of two ``--policy`` flags: one of them would be dropped."""
  from focusnav.cli import repeated_flag

  code, text = run_main(
    capsys, "evaluate", "--policy", "a=pilot", "--policy", "b=pilot"
  )
  assert code == 2 and "--policy is given twice" in text
  assert repeated_flag(["--policy", "a=pilot", "b=pilot", "--seeds", "0", "1"]) is None
  assert repeated_flag(["--out=x", "--seeds", "0", "--out", "y"]) == "--out"
  assert repeated_flag(["--x", "1", "--", "--x"]) is None


def test_cli_play_missing_checkpoint_is_a_clear_error(tmp_path, capsys):
  code, text = run_main(
    capsys, "play", ORACLE_FLAT, "--checkpoint", str(tmp_path / "nope.pt")
  )
  assert code == 2
  assert "checkpoint not found" in text


def test_cli_rejects_unknown_scenarios(capsys):
  code, text = run_main(capsys, "view-scenario", "moon")
  assert code == 2 and "unknown scenario 'moon'" in text and "slope-22" in text


def test_view_sensors_writes_the_cloud_picture(tmp_path, capsys):
  import matplotlib.image as mpimg

  from focusnav.cli import main

  out = tmp_path / "cloud.png"
  main(
    [
      "view-sensors",
      "FocusNav-Student-Rough-Unitree-G1-Play",
      "--steps",
      "2",
      "--num-rows",
      "1",
      "--out",
      str(out),
    ]
  )
  image = mpimg.imread(out)
  assert image.shape[0] > 400 and image.shape[1] > 800
  # Red (LiDAR) and blue (depth) points are both drawn.
  rgb = image[..., :3]
  red = ((rgb[..., 0] > 0.7) & (rgb[..., 1] < 0.3) & (rgb[..., 2] < 0.3)).sum()
  blue = ((rgb[..., 2] > 0.6) & (rgb[..., 0] < 0.3)).sum()
  assert red > 500 and blue > 500
  with pytest.raises(SystemExit) as exc:
    main(["view-sensors", ORACLE_FLAT, "--out", str(tmp_path / "x.png")])
  assert exc.value.code == 2
  assert "no student sensors" in capsys.readouterr().out


def test_oracle_checkpoint_plays_in_the_student_world_on_the_c_backend(trained):
  from focusnav.tasks.nav import STUDENT_ROUGH

  _, run_dir = trained
  env_cfg = load_env_cfg(STUDENT_ROUGH, play=True)
  env_cfg.scene.num_envs = 2
  env_cfg.scene.terrain.terrain_generator.num_rows = 1
  env_cfg.sim.backend = "mujoco-c"
  agent = load_rl_cfg(STUDENT_ROUGH)
  episodes, _, env = play(
    STUDENT_ROUGH, env_cfg, agent, str(checkpoints_in(run_dir)[-1]), 2, "cpu"
  )
  cloud = env.unwrapped.observation_manager.compute()["student"]["cloud"]
  env.close()
  assert len(episodes) == 2 and all(0.0 < ep["stability"] <= 1.0 for ep in episodes)
  assert cloud[..., VALID].sum() > 100  # the student's sensors were live


def test_oracle_checkpoint_exports_with_its_metadata(trained, tmp_path):
  from focusnav.deploy.metadata import read_metadata
  from focusnav.workflows.export import ExportConfig, run_export

  _, run_dir = trained
  out, diff = run_export(
    ExportConfig(
      checkpoint=str(checkpoints_in(run_dir)[-1]),
      oracle_task=ORACLE_FLAT,
      out=str(tmp_path / "oracle.onnx"),
    )
  )
  assert diff <= 1e-4
  meta = read_metadata(out)
  assert meta.policy == "oracle" and meta.task == ORACLE_FLAT
  terms = [(t.group, t.name, t.shape, t.history) for t in meta.observations]
  assert terms[0] == ("actor", "base_lin_vel", [3 * HISTORY], HISTORY)
  assert terms[-1][:2] == ("maps", "maps") and terms[-1][3] == 0
  assert not meta.lidar  # the oracle has no student sensors


def _smoke_distill_cfg(log_root, **kw):
  """A smoke ``focusnav distill`` of the gallant student: 2 envs, one terrain row, the
  C backend."""
  from focusnav.tasks.nav import STUDENT_ROUGH
  from focusnav.workflows.distill import DistillConfig

  env = load_env_cfg(STUDENT_ROUGH)
  env.scene.num_envs = 2
  env.scene.terrain.terrain_generator.num_rows = 1
  env.scene.terrain.max_init_terrain_level = 0
  env.sim.backend = "mujoco-c"
  return DistillConfig(
    env=env, method="gallant", log_root=str(log_root), smoke=True, **kw
  )


def test_distill_from_a_smoke_teacher_exports_and_resumes(trained, tmp_path):
  """A ``train --smoke`` checkpoint is the teacher; two DAgger iterations on the
  student task write checkpoints that ``focusnav export`` reads as they are
  (onnxruntime parity), and a resume continues the iteration count; a teacher of
  another shape is refused by name."""
  from focusnav.tasks.nav import STUDENT_ROUGH
  from focusnav.workflows.distill import run_distill
  from focusnav.workflows.evaluate import EvaluateConfig, run_evaluate
  from focusnav.workflows.export import ExportConfig, run_export

  _, run_dir = trained
  teacher = checkpoints_in(run_dir)[-1]

  def cfg(**kw):
    return _smoke_distill_cfg(tmp_path, **kw)

  out = run_distill(STUDENT_ROUGH, cfg(teacher=str(teacher)))
  ckpts = checkpoints_in(out)
  assert ckpts and (out / "params" / "storage.json").is_file()
  data = torch.load(ckpts[-1], map_location="cpu", weights_only=False)
  assert data["iter"] == 1 and "student_state_dict" in data
  # The teacher group was built with the teacher's history, and the checkpoint says
  # so for a resume.
  assert set(data["teacher_history"].values()) == {HISTORY}
  onnx, diff = run_export(ExportConfig(checkpoint=str(ckpts[-1]), method="gallant"))
  assert onnx.is_file() and diff <= 1e-4
  # ``focusnav evaluate`` takes the teacher (oracle world) and the distilled student
  # (student world) as they are, on the same episodes.
  ev = EvaluateConfig(
    policy=(f"oracle={teacher}", f"gallant={ckpts[-1]}"),
    scenarios=("flat-static",),
    episodes=1,
    num_envs=1,
    num_rows=1,
    goal_distance=(1.0, 1.2),
    out=str(tmp_path / "ev"),
    record_envs=1,
    record_cloud=False,
  )
  result = run_evaluate(ev)
  records = [json.loads(x) for x in (tmp_path / "ev" / "episodes.jsonl").open()]
  assert sorted(r["method"] for r in records) == ["gallant", "oracle"]
  assert records[0]["start_xy"] == records[1]["start_xy"]
  # Each record names the file it was made with (replaced files are told apart).
  from focusnav.evaluation.policies import checkpoint_digest

  by = {r["method"]: r["checkpoint_sha256"] for r in records}
  assert by == {
    "oracle": checkpoint_digest(str(teacher)),
    "gallant": checkpoint_digest(str(ckpts[-1])),
  }
  assert len(result["figures"]["tracks"]) == 2 and "fig6a" in result["figures"]
  # The recorded env's Î_t was decoded at every step (only the recorder reads it).
  from focusnav.evaluation.records import load_rollout

  rolled = load_rollout(next((tmp_path / "ev" / "rollouts").glob("gallant_*.npz")))
  assert torch.isfinite(torch.as_tensor(rolled["traversability"]).float()).all()
  # Its imitation error on a held-out roll-out that the teacher drives (the formula
  # itself is checked by hand in test_distillation.py).
  from focusnav.workflows.imitation import ImitationConfig, run_imitation

  imit = run_imitation(
    ImitationConfig(
      teacher=str(teacher),
      students=(str(ckpts[0]), str(ckpts[-1])),
      num_envs=1,
      steps=10,
      num_rows=1,
    )
  )
  assert set(imit["students"]) == {str(ckpts[0]), str(ckpts[-1])}
  assert all(0.0 < e < float("inf") for e in imit["students"].values())
  # ``focusnav play`` plays it as the student (not as an empty PPO actor).
  play_cfg = load_env_cfg(STUDENT_ROUGH, play=True)
  play_cfg.scene.num_envs = 1
  play_cfg.scene.terrain.terrain_generator.num_rows = 1
  play_cfg.sim.backend = "mujoco-c"
  episodes, _, env = play(
    STUDENT_ROUGH, play_cfg, load_rl_cfg(STUDENT_ROUGH), str(ckpts[-1]), 1, "cpu"
  )
  env.close()
  assert len(episodes) == 1 and 0.0 < episodes[0]["stability"] <= 1.0
  again = run_distill(STUDENT_ROUGH, cfg(resume=str(ckpts[-1])))
  # model_1 holds 2 updates; 2 more are iterations 2 and 3, as in one run of 4.
  assert torch.load(checkpoints_in(again)[-1], weights_only=False)["iter"] == 3
  bad = dict(torch.load(teacher, weights_only=False))
  bad["actor_state_dict"] = {
    k: v[..., :-1] if v.ndim == 2 else v for k, v in bad["actor_state_dict"].items()
  }
  atomic_torch_save(bad, tmp_path / "bad.pt")
  with pytest.raises(CheckpointMismatchError, match="teacher: tensor"):
    run_distill(STUDENT_ROUGH, cfg(teacher=str(tmp_path / "bad.pt")))


def test_distill_from_the_pilot_and_resume_its_schedule(tmp_path):
  """``--teacher pilot``: a smoke distillation from the walking pilot; its checkpoint
  says so, and a resume (no ``--teacher`` needed) continues the iteration count and
  beta where they stopped."""
  from focusnav.tasks.nav import STUDENT_ROUGH
  from focusnav.workflows.distill import run_distill

  def cfg(**kw):
    return _smoke_distill_cfg(tmp_path, beta_start=0.5, beta_decay=0.5, **kw)

  out = run_distill(STUDENT_ROUGH, cfg(teacher="pilot"))
  # The roll-out stores neither the oracle's maps nor the planner's labels (the
  # gallant student has no waypoints): only what the pilot and the update read.
  stored = json.loads((out / "params" / "storage.json").read_text())
  assert set(stored["bytes_per_env_step"]) == {"student", "teacher", "ground_truth"}
  last = torch.load(checkpoints_in(out)[-1], map_location="cpu", weights_only=False)
  assert last["iter"] == 1 and last["teacher_kind"] == "pilot"
  assert last["dagger_beta"] == pytest.approx(0.5 * 0.5**2)
  assert last["teacher_state_dict"] == {}  # the pilot has no weights
  # The resume replays earlier roll-outs (an empty replay at the start).
  again = run_distill(
    STUDENT_ROUGH, cfg(resume=str(checkpoints_in(out)[-1]), replay_rollouts=2)
  )
  resumed = torch.load(checkpoints_in(again)[-1], weights_only=False)
  # Two more updates (the smoke preset's two iterations) from where beta stopped:
  # the iteration count and beta of one uninterrupted run of four.
  assert resumed["iter"] == 3 and resumed["teacher_kind"] == "pilot"
  assert resumed["dagger_beta"] == pytest.approx(last["dagger_beta"] * 0.5**2)
  assert resumed["dagger_beta"] == pytest.approx(0.5 * 0.5**4)
  # Each checkpoint names the pilot it learned from; one of another pilot is not
  # resumed (its teacher behaved otherwise).
  from focusnav.locomotion.teacher import PILOT_VERSION

  assert last["pilot_version"] == resumed["pilot_version"] == PILOT_VERSION
  older = dict(resumed, pilot_version=PILOT_VERSION - 1)
  atomic_torch_save(older, tmp_path / "older.pt")
  with pytest.raises(ValueError, match="learned from pilot version"):
    run_distill(STUDENT_ROUGH, cfg(resume=str(tmp_path / "older.pt")))
  # ``focusnav imitation --teacher pilot`` scores it on a roll-out the pilot drives,
  # per joint as well.
  from focusnav.workflows.imitation import ImitationConfig, run_imitation

  student = str(checkpoints_in(again)[-1])
  imit = run_imitation(
    ImitationConfig(
      teacher="pilot", students=(student,), num_envs=1, steps=5, num_rows=1
    )
  )
  assert 0.0 < imit["students"][student] < float("inf")
  assert imit["commands"] == {} and imit["driver"] == "teacher"  # an MLP head
  per = imit["per_joint"][student]
  assert len(per) == 29 and "left_knee_joint" in per


def test_a_distillation_env_holds_only_what_its_readers_need():
  """From the pilot: no oracle maps or critic inputs (the pilot reads the env's
  state); a waypoint predictor that does not learn: no planner labels; a frozen
  perception: no I_t."""
  from focusnav.tasks.nav.env_cfgs import (
    distillation_env_cfg,
    oracle_env_cfg,
    student_env_cfg,
  )

  cfg = student_env_cfg("flat", num_rows=1)
  full = distillation_env_cfg(cfg, pilot_teacher=False, waypoint_labels=True)
  assert list(full.observations) == list(cfg.observations)
  assert set(full.observations["ground_truth"].terms) == {
    "traversability",
    "waypoints",
    "stability",
  }
  lean = distillation_env_cfg(cfg, pilot_teacher=True, waypoint_labels=False)
  assert set(lean.observations) == {"student", "teacher", "ground_truth"}
  assert set(lean.observations["ground_truth"].terms) == {"traversability", "stability"}
  # A frozen perception as well: no I_t (its L_t has no gradient); S_m stays (L_g).
  leanest = distillation_env_cfg(cfg, True, False, traversability_labels=False)
  assert set(leanest.observations["ground_truth"].terms) == {"stability"}
  assert "maps" in cfg.observations  # the input is untouched
  assert "waypoints" in cfg.observations["ground_truth"].terms
  with pytest.raises(ValueError, match="not a student task"):
    distillation_env_cfg(oracle_env_cfg("flat", num_rows=1), True, False)


def test_distill_refuses_frozen_waypoints_without_a_frozen_perception(tmp_path):
  from focusnav.tasks.nav import STUDENT_ROUGH
  from focusnav.workflows.distill import run_distill

  with pytest.raises(ValueError, match="--freeze-waypoints needs --freeze-perception"):
    run_distill(
      STUDENT_ROUGH,
      _smoke_distill_cfg(tmp_path, teacher="pilot", freeze_waypoints=True),
    )
  with pytest.raises(ValueError, match="--replay-rollouts"):
    run_distill(
      STUDENT_ROUGH,
      _smoke_distill_cfg(tmp_path, teacher="pilot", rollouts_per_batch=2),
    )


def test_every_verb_takes_lists_of_names_as_words():
  """``--scenarios a b`` on every verb that lists names (the form ``evaluate`` always
  took); numeric lists the same way or as a Python tuple."""
  import importlib

  from focusnav.bench import BENCHES
  from focusnav.cli import _parse
  from focusnav.workflows.compare_perception import ComparePerceptionConfig
  from focusnav.workflows.demo import DemoConfig
  from focusnav.workflows.evaluate import EvaluateConfig
  from focusnav.workflows.evaluate_perception import EvaluatePerceptionConfig
  from focusnav.workflows.imitation import ImitationConfig
  from focusnav.workflows.pipeline import PipelineConfig

  two = ["flat-static", "unstructured-dynamic"]
  cases = [
    (EvaluateConfig, "evaluate", "scenarios"),
    (EvaluatePerceptionConfig, "evaluate-perception", "scenarios"),
    (DemoConfig, "demo", "scenarios"),
    (DemoConfig, "demo", "pilot_scenarios"),
    (ImitationConfig, "imitation", "students"),
    (PipelineConfig, "pipeline", "methods"),
    (ComparePerceptionConfig, "compare-perception", "runs"),
    (ComparePerceptionConfig, "compare-perception", "heldout"),
  ]
  for name in ("sim2sim", "policy"):
    module, cls_name, _, _ = BENCHES[name]
    field = "scenarios" if name == "sim2sim" else "methods"
    cases.append((getattr(importlib.import_module(module), cls_name), "bench", field))
  for cls, verb, field in cases:
    cfg = _parse(cls, [f"--{field.replace('_', '-')}", *two], verb)
    assert tuple(getattr(cfg, field)) == tuple(two), (verb, field)
  cfg = _parse(EvaluatePerceptionConfig, ["--scenarios", "unstructured-dynamic"], "x")
  assert cfg.scenarios == ("unstructured-dynamic",)
  module, cls_name, _, _ = BENCHES["sensors"]
  sensors = getattr(importlib.import_module(module), cls_name)
  for argv in (["--num-envs", "16", "256"], ["--num-envs", "(16, 256)"]):
    assert _parse(sensors, argv, "bench sensors").num_envs == (16, 256)
  for argv in (["--seeds", "0", "2"], ["--seeds", "(0, 2)"]):
    assert _parse(PipelineConfig, argv, "pipeline").seeds == (0, 2)


def test_a_verb_that_builds_an_env_picks_the_backend_for_its_device(capsys):
  """Without --env.sim.backend, the C backend on a CPU (said in one line); a given
  backend is kept."""
  from types import SimpleNamespace

  from focusnav.cli import _pick_backend

  cfg = SimpleNamespace(env=SimpleNamespace(sim=SimpleNamespace(backend="warp")))
  cfg.device = "cpu"
  _pick_backend(cfg, ["--num-envs", "2"])
  assert cfg.env.sim.backend == "mujoco-c"
  assert "physics backend: mujoco-c on cpu" in capsys.readouterr().out
  cfg.env.sim.backend = "warp"
  _pick_backend(cfg, ["--env.sim.backend", "warp"])
  _pick_backend(cfg, ["--env.sim.backend=warp"])
  assert cfg.env.sim.backend == "warp" and capsys.readouterr().out == ""


def test_warps_module_load_lines_are_hidden_unless_asked_for(monkeypatch):
  import warp

  import focusnav.tasks  # noqa: F401  (quiets Warp on import)
  from focusnav.sim.warp_log import VERBOSE_ENV, quiet_warp

  before = warp.config.log_level
  try:
    monkeypatch.delenv(VERBOSE_ENV, raising=False)
    assert warp.config.log_level >= warp.LOG_WARNING
    warp.config.log_level = warp.LOG_INFO
    monkeypatch.setenv(VERBOSE_ENV, "1")
    quiet_warp()
    assert warp.config.log_level == warp.LOG_INFO  # asked for: kept
    monkeypatch.setenv(VERBOSE_ENV, "0")
    quiet_warp()
    assert warp.config.log_level == warp.LOG_WARNING
  finally:
    warp.config.log_level = before
