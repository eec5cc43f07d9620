"""``make demo``: what walks first, then what is being built. The pilot walking (its
report and an MP4), the committed FocusNav student on one episode (report, MP4),
then a smoke check of the oracle's PPO pipeline (a few CPU iterations, evaluated on
one episode per scenario); one ``index.html`` links the three."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import NamedTuple

from focusnav.io import write_json
from focusnav.workflows.common import choose_backend, default_device

DISCLAIMER = (
  "NOTE: the oracle stage is a few PPO iterations on a CPU with a handful of envs. It\n"
  "checks the pipeline end to end; it does NOT make a walking policy. Its metrics are\n"
  "those of an untrained robot, not the paper's results. Train on a GPU with\n"
  "`focusnav train FocusNav-Oracle-Rough-Unitree-G1 --env.scene.num-envs 4096`."
)


PILOT_NOTE = (
  "What walks: the pilot, a privileged planner (the goal's geodesic field, the moving "
  "obstacles' exact tracks) driving holosoma's pretrained G1 locomotion prior with "
  "velocity commands: the hierarchical velocity-command baseline the paper argues "
  "against, not a FocusNav result. The PPO oracle of this demo (a few CPU "
  "iterations) does not walk."
)


@dataclass
class DemoConfig:
  """Small CPU demo: the pilot walking, the committed student on one episode, then
  the oracle trained briefly and evaluated on one episode per scenario (with a
  held-still robot beside it); ``index.html`` links the three reports."""

  num_envs: int = 4
  """Training envs."""
  iterations: int = 3
  """PPO iterations (a few CPU iterations do not make a walking policy)."""
  out: str = "runs/demo"
  """Output root; each run writes ``<out>/<time>/``."""
  device: str | None = None
  backend: str | None = None
  """Physics backend (warp or mujoco-c); default mujoco-c on a CPU, warp on a GPU."""
  scenarios: tuple[str, ...] = field(
    default_factory=lambda: (
      "flat-static",
      "flat-dynamic",
      "unstructured-static",
      "unstructured-dynamic",
    )
  )
  pilot_scenarios: tuple[str, ...] = ("flat-static", "flat-dynamic")
  """Where the pilot (which walks) is evaluated; () skips it."""
  pilot_episodes: int = 8
  """Pilot episodes per scenario."""
  video_tries: int = 8
  """Episodes tried for the MP4 of a successful pilot episode that passes a moving
  obstacle (0: no video)."""
  video_scenario: str = "flat-dynamic"
  """Where the pilot's MP4 is taken (a scenario with moving obstacles)."""
  video_size: tuple[int, int] = (480, 640)
  """(height, width) of the MP4s [px]."""
  pass_distance: float = 1.5
  """The pilot's MP4 shows an episode in which a moving obstacle came within this
  distance of the robot's base [m] (the first such success; any success when the
  scenario has no moving obstacles)."""
  student_dir: str = "results/students_cpu/focusnav/seed0"
  """Folder of the committed FocusNav student (its newest ``model_<it>.pt`` is
  played); skipped when there is none."""
  student_scenario: str = "flat-dynamic"
  """Where the student plays one episode (top-down track and MP4)."""


def run_demo(cfg: DemoConfig) -> Path:
  """The pilot, the student, then the oracle's smoke check (module docstring).

  Returns the run directory: ``index.html``, ``metrics.json``, ``pilot/`` and
  ``student/`` (reports, MP4s), the training run under ``train/`` and its
  evaluation under ``evaluate/`` (tables, top-down tracks, ``report.html``).
  """
  from mjlab.tasks.registry import load_env_cfg, load_rl_cfg

  from focusnav.evaluation.table import format_summary
  from focusnav.learning.checkpoint import checkpoints_in
  from focusnav.tasks.nav import ORACLE_ROUGH
  from focusnav.workflows.evaluate import EvaluateConfig, run_evaluate, write_outputs
  from focusnav.workflows.train import TrainConfig, run_train

  t0 = time.time()
  device = cfg.device or default_device()
  out = Path(cfg.out) / datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
  out.mkdir(parents=True, exist_ok=True)
  backend = choose_backend(cfg.backend, device)
  print(f"[demo] physics backend: {backend} on {device}")
  pilot = _pilot_stage(cfg, out, backend, device) if cfg.pilot_scenarios else None
  student = _student_stage(cfg, out, backend, device)

  print(DISCLAIMER)
  env_cfg = load_env_cfg(ORACLE_ROUGH)
  env_cfg.sim.backend = backend
  env_cfg.scene.num_envs = cfg.num_envs
  assert env_cfg.scene.terrain is not None and env_cfg.scene.terrain.terrain_generator
  env_cfg.scene.terrain.terrain_generator.num_rows = 2
  env_cfg.scene.terrain.max_init_terrain_level = 1
  agent = load_rl_cfg(ORACLE_ROUGH)
  agent.max_iterations = cfg.iterations
  train = TrainConfig(
    env=env_cfg, agent=agent, log_root=str(out / "train"), smoke=True, device=device
  )
  print(f"[demo] 3/3 the oracle's smoke check: {cfg.iterations} PPO iterations")
  run_dir = run_train(ORACLE_ROUGH, train)
  checkpoint = checkpoints_in(run_dir)[-1]
  print(f"[demo] evaluating it on {len(cfg.scenarios)} scenarios (1 episode each)")
  evaluation = run_evaluate(
    EvaluateConfig(
      policy=(f"oracle={checkpoint}", "stand=scripted:stand"),
      scenarios=tuple(cfg.scenarios),
      episodes=1,
      num_envs=1,
      num_rows=2,
      out=str(out / "evaluate"),
      backend=backend,
      device=device,
    ),
    write_figures=False,
  )
  write_outputs(out / "evaluate", note=DISCLAIMER.replace("\n", " "))
  metrics = {
    "note": DISCLAIMER,
    "checkpoint": str(checkpoint),
    "iterations": cfg.iterations,
    "num_envs": cfg.num_envs,
    "device": device,
    "summary": evaluation["summary"],
    "report": str(out / "evaluate" / "report.html"),
    "pilot": pilot,
    "student": student,
    "wall_time_s": round(time.time() - t0, 1),
  }
  write_json(metrics, out / "metrics.json")
  index = write_index(out, pilot, student, str(out / "evaluate" / "report.html"))
  metrics["index"] = str(index)
  write_json(metrics, out / "metrics.json")
  if pilot is not None:
    print(format_summary(pilot["summary"]))
    print(PILOT_NOTE)
  if student is not None:
    print(format_summary(student["summary"]))
    print(student["note"])
  print(format_summary(evaluation["summary"]))
  print(DISCLAIMER)
  print(f"[demo] wrote {out} ({metrics['wall_time_s']} s); open {index}")
  return out


def write_index(
  out: Path, pilot: dict | None, student: dict | None, oracle_report: str
) -> Path:
  """``<out>/index.html``: the pilot's MP4 and report first, then the student's,
  then the oracle's smoke check, each with what it shows (paths relative to
  ``out``, so the folder can be moved)."""
  import html
  import os

  def rel(path: str | None) -> str | None:
    return None if path is None else os.path.relpath(path, out)

  def section(title: str, note: str, report: str | None, video: str | None) -> str:
    parts = [f"<h2>{html.escape(title)}</h2>", f"<p>{html.escape(note)}</p>"]
    if video is not None:
      parts.append(
        f'<video src="{html.escape(rel(video))}" controls loop muted width="640">'
        "</video>"
      )
    if report is not None:
      parts.append(f'<p><a href="{html.escape(rel(report))}">report</a></p>')
    return "\n".join(parts)

  body = ["<h1>FocusNav demo</h1>"]
  if pilot is not None:
    body.append(
      section("1. The pilot walking", pilot["note"], pilot["report"], pilot["video"])
    )
  else:
    body.append("<h2>1. The pilot</h2><p>Skipped (no pilot scenarios).</p>")
  if student is not None:
    body.append(
      section(
        "2. The committed FocusNav student",
        student["note"],
        student["report"],
        student["video"],
      )
    )
  else:
    body.append("<h2>2. The student</h2><p>No committed student: skipped.</p>")
  body.append(
    section(
      "3. The oracle's smoke check", DISCLAIMER.replace("\n", " "), oracle_report, None
    )
  )
  path = out / "index.html"
  path.write_text(
    "<!doctype html><html><head><meta charset='utf-8'><title>FocusNav demo</title>"
    "</head><body>\n" + "\n".join(body) + "\n</body></html>\n"
  )
  return path


def _pilot_stage(cfg: DemoConfig, out: Path, backend: str, device: str) -> dict:
  """The pilot on ``cfg.pilot_scenarios`` (top-down tracks in its report) and an MP4
  of its first successful episode on the first of them."""
  from focusnav.workflows.evaluate import EvaluateConfig, run_evaluate, write_outputs

  folder = out / "pilot"
  print(f"[demo] 1/3 the pilot on {', '.join(cfg.pilot_scenarios)}")
  result = run_evaluate(
    EvaluateConfig(
      policy=("pilot=pilot",),
      scenarios=tuple(cfg.pilot_scenarios),
      episodes=cfg.pilot_episodes,
      num_envs=cfg.pilot_episodes,
      num_rows=2,
      record_envs=2,
      record_cloud=False,
      out=str(folder),
      backend=backend,
      device=device,
    ),
    write_figures=False,
  )
  summary = result["summary"]
  walked = [
    f"{sc}: success {e['success']['mean']:.0f} %, traverse "
    f"{e['traverse_rate']['mean']:.0f} % over {e['episodes']} episodes"
    for sc, e in summary.get("pilot", {}).items()
  ]
  note = PILOT_NOTE + " Measured here: " + "; ".join(walked) + "."
  write_outputs(folder, note=note)
  video = None
  if cfg.video_tries > 0:
    video = policy_video(
      "pilot", cfg.video_scenario, folder / "pilot_success.mp4",
      cfg.video_tries, backend, device, size=tuple(cfg.video_size),
      pass_distance=cfg.pass_distance,
    )  # fmt: skip
  return {
    "summary": summary,
    "report": str(folder / "report.html"),
    "video": None if video is None else str(video.path),
    "note": note,
  }


def _student_stage(cfg: DemoConfig, out: Path, backend: str, device: str):
  """The committed FocusNav student (newest checkpoint of ``cfg.student_dir``) on
  one episode of ``cfg.student_scenario``: its report with the top-down track, and
  an MP4 of the episode. None when no student is committed there."""
  from focusnav.learning.checkpoint import checkpoints_in
  from focusnav.learning.distill_runner import teacher_kind
  from focusnav.workflows.evaluate import EvaluateConfig, run_evaluate, write_outputs

  folder = Path(cfg.student_dir)
  found = checkpoints_in(folder) if folder.is_dir() else []
  if not found:
    print(f"[demo] no committed student in {folder}: its episode is skipped")
    return None
  checkpoint = found[-1]
  teacher = teacher_kind(checkpoint)
  print(f"[demo] 2/3 the FocusNav student {checkpoint} on {cfg.student_scenario}")
  result = run_evaluate(
    EvaluateConfig(
      policy=(f"focusnav={checkpoint}",),
      scenarios=(cfg.student_scenario,),
      episodes=1,
      num_envs=1,
      num_rows=2,
      record_cloud=False,
      out=str(out / "student"),
      backend=backend,
      device=device,
    ),
    write_figures=False,
  )
  e = result["summary"]["focusnav"][cfg.student_scenario]
  note = (
    f"The FocusNav student {checkpoint}, distilled on this CPU from the {teacher} "
    f"(not the paper's training), on one {cfg.student_scenario} episode: success "
    f"{e['success']['mean']:.0f} %, traverse {e['traverse_rate']['mean']:.0f} %."
  )
  video = None
  if cfg.video_tries > 0:
    video = policy_video(
      str(checkpoint), cfg.student_scenario, out / "student" / "student.mp4", 1,
      backend, device, need_success=False, size=tuple(cfg.video_size),
    )  # fmt: skip
  if video is not None:
    note += f" {video.path.name} shows this episode."
  write_outputs(out / "student", note=note)
  return {
    "checkpoint": str(checkpoint),
    "teacher": teacher,
    "summary": result["summary"],
    "report": str(out / "student" / "report.html"),
    "video": None if video is None else str(video.path),
    "video_record": None if video is None else video.record,
    "note": note,
  }


class EpisodeVideo(NamedTuple):
  """An MP4 of one evaluation episode and that episode's record."""

  path: Path
  record: dict
  """The harness's record (``focusnav.evaluation.harness.run_episodes``)."""


def policy_video(
  spec: str,
  scenario: str,
  path: Path,
  tries: int,
  backend: str,
  device: str,
  need_success: bool = True,
  seed: int = 0,
  size: tuple[int, int] = (480, 640),
  pass_distance: float | None = None,
) -> EpisodeVideo | None:
  """An MP4 (``size`` = (height, width), a camera following the robot) of the first
  of episodes 0 .. ``tries - 1`` of evaluation seed ``seed`` of the policy ``spec``
  (an ``evaluate --policy`` path) on ``scenario`` that succeeds, with a moving
  obstacle passing within ``pass_distance`` of the robot's base if given (and the
  scenario has any), or of episode 0 when ``need_success`` is False (one env,
  offscreen); None when none qualifies. These are the evaluation's own seeded
  episodes (``focusnav.evaluation.episodes``) in a world of 2 rows: the demo's MP4
  shows an episode its report counts."""
  import torch

  from focusnav.evaluation.episodes import EpisodePlan
  from focusnav.evaluation.harness import num_tiles, run_episodes
  from focusnav.evaluation.policies import load_policy
  from focusnav.evaluation.video import OffscreenVideo
  from focusnav.locomotion.env_pilot import PARKED_BELOW
  from focusnav.tasks.nav.env_cfgs import GOAL
  from focusnav.workflows.common import build_env
  from focusnav.workflows.evaluate import EvaluateConfig, scenario_cfg
  from focusnav.workflows.play import EnvZeroView

  policy = load_policy(spec, device)
  student = policy.world == "student"
  env = build_env(scenario_cfg(EvaluateConfig(num_envs=1, num_rows=2), scenario,
                               student, backend), device)  # fmt: skip
  try:
    base = env.unwrapped
    view = EnvZeroView(base)
    goal = base.command_manager.get_term(GOAL)
    movers = [base.scene[n] for n in goal.cfg.obstacle_names]
    robot = base.scene["robot"]
    for i in range(tries if need_success else 1):
      frames = OffscreenVideo(view.model, tuple(size), view.base_body)
      records: list[dict] = []
      closest = [float("inf")]

      def add_frame(env, policy, dones: torch.Tensor, frames=frames, closest=closest):
        if not bool(dones[0]):
          view.sync()
          frames.add(view.data, goal.goal_w[0].cpu().numpy())
          here = robot.data.root_link_pos_w[0, :2]
          for o in movers:  # parked ones are far below and far away
            if float(o.ground_z[0]) > PARKED_BELOW:
              closest[0] = min(closest[0], float((o.pos_w[0, :2] - here).norm()))

      plan = EpisodePlan(
        seed=seed,
        num_episodes=i + 1,
        num_envs=1,
        num_tiles=num_tiles(env),
        skip=frozenset(range(i)),
      )
      try:
        run_episodes(env, policy, plan, records.append, on_step=add_frame)
        (record,) = records
        passed = pass_distance is None or closest[0] <= pass_distance
        passed = passed or not any(float(o.ground_z[0]) > PARKED_BELOW for o in movers)
        if (record["success"] and passed) or not need_success:
          out = frames.write(path, 1.0 / (frames.every * base.step_dt))
          outcome = "a success" if record["success"] else "not a success"
          print(f"[demo] wrote {out} (episode {i} of seed {seed}: {outcome})")
          return EpisodeVideo(out, record)
      finally:
        frames.close()
    print(f"[demo] no episode of {tries} qualified: no video")
    return None
  finally:
    env.close()
