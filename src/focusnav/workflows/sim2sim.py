"""``focusnav sim2sim``: an exported student in plain MuJoCo, on a scenario's episodes.

``export_scene`` builds the scenario once in the training simulator (one env) and
writes its world and episodes (``focusnav.deploy.scene``): the same episodes, drawn
from the same seeds, that ``focusnav evaluate`` runs. ``run_sim2sim`` then runs the
ONNX policy on them through ``focusnav.deploy.controller`` against
``focusnav.deploy.sim2sim.SimRobot`` (MuJoCo C, ``mj_multiRay`` sensors; no mjlab at
run time), prints the episode metrics, and with ``compare`` also runs the torch
checkpoint in the training simulator on the same episodes and reports the gap.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from focusnav.deploy.scene import SceneInfo
from focusnav.evaluation.table import TABLE_METRICS

SCENE_DIR = "scene"
RECORDS = "episodes.jsonl"
SUMMARY = "summary.json"


@dataclass
class Sim2SimConfig:
  """Run an exported student in plain MuJoCo on a scenario's episodes."""

  onnx: str = ""
  """The exported policy (``focusnav export``; it carries its deploy metadata)."""
  scenario: str = "flat-static"
  episodes: int = 10
  seed: int = 0
  """Evaluation seed: episode j is the one ``focusnav evaluate --seeds SEED`` runs."""
  num_rows: int = 5
  """Terrain rows of the scenario's world (as ``focusnav evaluate``)."""
  goal_distance: tuple[float, float] | None = None
  """Override the goal distance range [m] (as ``focusnav evaluate``)."""
  scene: str | None = None
  """A scene folder (``focusnav sim2sim --export-only``); default: exported into
  ``OUT/scene`` on first use (reused while the scenario, seed, rows, goal distance
  and episode count match)."""
  out: str = "runs/sim2sim"
  compare: str | None = None
  """A checkpoint (student .pt, or the ONNX file) to run in the training simulator on
  the same episodes; the gap per metric is printed."""
  compare_backend: str | None = None
  """Physics backend of the comparison (default mujoco-c on a CPU)."""
  video: str | None = None
  """Render the episodes offscreen into this .mp4 (needs an OpenGL: MUJOCO_GL=egl or
  osmesa on a headless machine)."""
  video_size: tuple[int, int] = (240, 320)
  """(height, width) of the video (software rendering costs about 0.1 s a frame at
  this size on a CPU; frames are drawn at 25 Hz)."""
  viewer: bool = False
  """Show MuJoCo's passive viewer (needs a display)."""
  max_steps: int | None = None
  """Stop each episode after this many control steps (quick checks); default: the
  episode's time budget."""
  cull: bool = True
  """Leave out of each cast the static geoms beyond the sensor's use (the cloud is
  unchanged; ``focusnav.deploy.sim2sim.SimRobot``); False: the whole world."""
  export_only: bool = False
  """Export the scene and stop."""
  clip_targets: bool = True
  """The controller clips joint targets to the joint limits (a robot's safety
  check); the training simulator does not, so ``--compare`` of a policy that aims
  past its limits shows the clip's effect too. False: no clip."""


def scene_request(
  scenario: str,
  episodes: int,
  seed: int,
  num_rows: int,
  goal_distance: tuple[float, float] | None,
) -> dict:
  """What a scene folder was exported for (its ``request.json``; sim2sim's summary)."""
  gd = None if goal_distance is None else [float(v) for v in goal_distance]
  return {"scenario": scenario, "seed": seed, "episodes": episodes,
          "num_rows": num_rows, "goal_distance": gd}  # fmt: skip


def ensure_scene(
  scene: str | Path,
  scenario: str,
  episodes: int,
  seed: int = 0,
  num_rows: int = 5,
  goal_distance: tuple[float, float] | None = None,
  tag: str = "sim2sim",
) -> Path:
  """The scene folder ``scene``, exported (``export_scene``) unless it holds one of
  the same request (scenario, seed, episodes, rows, goal distance: its
  ``request.json``)."""
  scene = Path(scene)
  key = scene_request(scenario, episodes, seed, num_rows, goal_distance)
  key_file = scene / "request.json"
  if not key_file.is_file() or json.loads(key_file.read_text()) != key:
    print(f"[{tag}] exporting {episodes} episodes of {scenario} to {scene}")
    export_scene(scenario, scene, episodes, seed, num_rows, goal_distance)
    key_file.write_text(json.dumps(key))
  return scene


def export_scene(
  scenario: str,
  out: str | Path,
  episodes: int,
  seed: int = 0,
  num_rows: int = 5,
  goal_distance: tuple[float, float] | None = None,
  backend: str = "mujoco-c",
) -> Path:
  """Write the scene folder of ``episodes`` episodes of ``scenario`` (seed ``seed``).

  The scenario is built as ``focusnav evaluate`` builds it (one env, the student's
  world), and each episode is reset exactly as there, so the start state, goal,
  obstacle tracks and randomised physics are the evaluation's.
  """
  import torch

  from focusnav.deploy.scene import write_scene
  from focusnav.evaluation.episodes import EpisodePlan
  from focusnav.evaluation.harness import _SeededResets, num_tiles
  from focusnav.workflows.common import build_env
  from focusnav.workflows.evaluate import EvaluateConfig, scenario_cfg

  ecfg = EvaluateConfig(num_envs=1, num_rows=num_rows, goal_distance=goal_distance)
  env = build_env(scenario_cfg(ecfg, scenario, student=True, backend=backend), "cpu")
  try:
    base = env.unwrapped
    plan = EpisodePlan(seed, episodes, 1, num_tiles(env))
    resets = _SeededResets(base, plan, lambda e, r: None)
    resets.install()
    zero = torch.zeros(1, dtype=torch.long, device=base.device)
    recorded = []
    with torch.inference_mode():
      env.reset()
      for j in range(episodes):
        if j > 0:
          base._reset_idx(zero)
          base.scene.write_data_to_sim()
          base.sim.forward()
        running = resets.running[0]
        assert running is not None and running["episode"] == j
        recorded.append(record_episode(base, j, running["episode_seed"],
                                       running["tile"]))  # fmt: skip
    resets.uninstall()
    info = scene_info(base, scenario, seed, [e for e, _ in recorded])
    return write_scene(out, model_bytes(base.sim), info, [f for _, f in recorded])
  finally:
    env.close()


def model_bytes(sim) -> bytes:
  """The compiled model of a training simulator as MJB bytes."""
  import mujoco

  m = sim.mj_model
  buf = np.zeros(mujoco.mj_sizeModel(m), dtype=np.uint8)
  mujoco.mj_saveModel(m, None, buf)
  return buf.tobytes()


def scene_info(base, scenario: str, seed: int, episodes: list) -> SceneInfo:
  """The settings of a scene from its training env (``base``: the mjlab env)."""
  from focusnav.deploy.scene import SceneInfo
  from focusnav.tasks.nav.env_cfgs import GOAL

  term = base.command_manager.get_term(GOAL)
  fall = base.cfg.terminations["fell_over"].params["limit_angle"]
  return SceneInfo(
    task=f"scenario:{scenario}",
    scenario=scenario,
    seed=seed,
    control_dt=float(base.step_dt),
    success_radius=float(term.cfg.success_radius),
    fall_angle=float(fall),
    metric_cell=float(term.cfg.metric_cell),
    tile_half=float(term.cfg.tile_half),
    clearance=float(term.cfg.clearance),
    illegal_bodies=["pelvis", "torso_link"],
    episodes=episodes,
  )


def record_episode(base, episode: int, episode_seed: int, tile) -> tuple:
  """(``SceneEpisode``, geodesic field [M, M]) of env 0's current episode, read
  right after its reset."""
  import torch

  from focusnav.deploy.scene import SceneEpisode
  from focusnav.obstacles.moving import footprint_samples
  from focusnav.tasks.nav.env_cfgs import GOAL

  sim = base.sim
  term = base.command_manager.get_term(GOAL)
  action = base.action_manager.get_term("joint_pos")
  robot = base.scene["robot"]
  zero = torch.zeros(1, dtype=torch.long, device=base.device)
  ep = SceneEpisode(
    episode=int(episode),
    episode_seed=int(episode_seed),
    tile=[int(v) for v in tile],
    tile_center=[*term.tile_center_w[0].tolist(), float(base.scene.env_origins[0, 2])],
    qpos=sim.data.qpos[0].double().tolist(),
    qvel=sim.data.qvel[0].double().tolist(),
    goal=term.goal_w[0].tolist(),
    t_max=float(term.t_max[0]),
    distance0=float(term.distance0[0]),
    geodesic0=float(term.geodesic0[0]),
    obstacles=[
      _track(base.scene[n], n, footprint_samples) for n in term.cfg.obstacle_names
    ],  # fmt: skip
    model_rows=_randomised_rows(sim),
    encoder_bias=robot.data.encoder_bias[0, action.target_ids].tolist(),
  )
  return ep, term.geodesic_field(zero)[0].cpu().numpy()


def _track(obstacle, name: str, footprint) -> dict:
  from focusnav.deploy.scene import ObstacleTrack

  return ObstacleTrack(
    body=f"{name}/body",
    start=obstacle.start_w[0].tolist(),
    end=obstacle.end_w[0].tolist(),
    speed=float(obstacle.speed[0]),
    phase0=float(obstacle.phase[0]),
    ground_z=float(obstacle.ground_z[0]),
    footprint=footprint(obstacle.cfg).tolist(),
  )


def _randomised_rows(sim) -> dict[str, list[list[float]]]:
  """Env 0's model entries that differ from the compiled model (domain randomisation
  of this episode: friction, COM offsets, ...)."""
  import warp as wp

  rows = {}
  for name in sorted(sim.expanded_fields):
    values = wp.to_torch(getattr(sim.wp_model, name))[0].cpu().numpy().reshape(-1)
    compiled = np.asarray(getattr(sim.mj_model, name)).reshape(-1)
    if values.shape != compiled.shape:
      continue
    idx = np.flatnonzero(values != compiled.astype(values.dtype))
    if idx.size:
      rows[name] = [idx.tolist(), values[idx].astype(np.float64).tolist()]
  return rows


def summarise(records: list[dict]) -> dict[str, float]:
  """Mean of each table metric over the records."""
  return {
    m: float(np.mean([r[m] for r in records])) if records else math.nan
    for m in TABLE_METRICS
  }


class _Frames:
  """Offscreen frames of the episodes (``OffscreenVideo``), as ``run_episode``'s
  ``on_step`` calls them."""

  def __init__(
    self, model, size: tuple[int, int], base_body: int, every: int = 2
  ) -> None:
    from focusnav.evaluation.video import OffscreenVideo

    self.video = OffscreenVideo(model, size, base_body, every)
    self.every = every

  def __call__(self, robot) -> None:
    goal = None if robot.episode is None else robot.episode.goal
    self.video.add(robot.data, goal)

  def close(self) -> None:
    self.video.close()

  def write(self, path: str | Path, fps: float) -> Path:
    return self.video.write(path, fps)


def run_sim2sim(cfg: Sim2SimConfig) -> dict:
  """Run ``cfg.onnx`` on the scenario's episodes in plain MuJoCo (see the module
  docstring); writes ``OUT/episodes.jsonl`` and ``OUT/summary.json``."""
  from focusnav.deploy.controller import Controller
  from focusnav.deploy.metadata import read_metadata
  from focusnav.deploy.safety import SafetyCfg
  from focusnav.deploy.scene import load_scene
  from focusnav.deploy.sim2sim import SimRobot, run_episode
  from focusnav.progress import CountBar
  from focusnav.terrains.presets import SCENARIOS

  if not cfg.onnx:
    raise ValueError("--onnx is required")
  if cfg.scenario not in SCENARIOS:
    raise ValueError(
      f"unknown scenario {cfg.scenario!r}; valid: {', '.join(SCENARIOS)}"
    )
  if cfg.episodes < 1:
    raise ValueError(f"--episodes must be positive, got {cfg.episodes}")
  meta = read_metadata(cfg.onnx)
  out = Path(cfg.out)
  out.mkdir(parents=True, exist_ok=True)
  scene = Path(cfg.scene) if cfg.scene else out / SCENE_DIR
  key = scene_request(cfg.scenario, cfg.episodes, cfg.seed, cfg.num_rows,
                      cfg.goal_distance)  # fmt: skip
  if cfg.scene is None:
    ensure_scene(scene, cfg.scenario, cfg.episodes, cfg.seed, cfg.num_rows,
                 cfg.goal_distance)  # fmt: skip
  if cfg.export_only:
    return {"scene": str(scene)}
  model, info, fields = load_scene(scene)
  if len(info.episodes) < cfg.episodes:
    raise ValueError(f"{scene} holds {len(info.episodes)} episodes, not {cfg.episodes}")
  robot = SimRobot(model, info, meta, fields, cfg.cull)
  controller = Controller(cfg.onnx, SafetyCfg(clip_to_joint_limits=cfg.clip_targets))
  frames = _Frames(model, cfg.video_size, robot.base_body) if cfg.video else None
  viewer = None
  if cfg.viewer:
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
      raise RuntimeError("--viewer needs a display; use --video on a headless machine")
    import mujoco.viewer

    viewer = mujoco.viewer.launch_passive(model, robot.data)

  def on_step(r) -> None:
    if frames is not None:
      frames(r)
    if viewer is not None:
      viewer.sync()

  records = []
  sim_time = wall = 0.0
  with (out / RECORDS).open("w") as f, CountBar(cfg.episodes, "episodes") as bar:
    for ep in info.episodes[: cfg.episodes]:
      rec = run_episode(robot, controller, ep, fields[ep.episode],
                        cfg.max_steps, on_step)  # fmt: skip
      sim_time += rec["steps"] * info.control_dt
      wall += rec["wall_s"]
      records.append(rec)
      f.write(json.dumps(rec, sort_keys=True) + "\n")
      bar.update_to(len(records))
  if viewer is not None:
    viewer.close()
  summary = {
    "onnx": cfg.onnx,
    "scene": str(scene),
    **key,
    "sim2sim": summarise(records),
    "clip_targets": cfg.clip_targets,
    "real_time_factor": sim_time / wall if wall > 0 else math.nan,
    "real_time_factor_note": "simulated / wall time of the control loop (sensing, "
    "inference, physics), rendering and the viewer left out",
  }
  if frames is not None:
    summary["video"] = str(
      frames.write(cfg.video, 1.0 / (frames.every * info.control_dt))
    )
    frames.close()
  if cfg.compare:
    train = compare_in_training(cfg)
    summary["training"] = summarise(train)
    summary["gap"] = {
      m: summary["sim2sim"][m] - summary["training"][m] for m in TABLE_METRICS
    }
    keep = (*TABLE_METRICS, "duration_s", "failed")
    by_episode = {r["episode"]: r for r in train}
    summary["episodes"] = [
      {
        "episode": r["episode"],
        "sim2sim": {k: r[k] for k in keep},
        "training": {k: by_episode[r["episode"]][k] for k in keep}
        if r["episode"] in by_episode
        else None,
      }
      for r in records
    ]
  (out / SUMMARY).write_text(json.dumps(summary, indent=2))
  return summary


def compare_in_training(cfg: Sim2SimConfig) -> list[dict]:
  """The same episodes with ``cfg.compare`` in the training simulator."""
  import torch

  from focusnav.evaluation.policies import load_policy
  from focusnav.workflows.common import build_env, choose_backend
  from focusnav.workflows.evaluate import EvaluateConfig, evaluate_in_env, scenario_cfg

  backend = choose_backend(cfg.compare_backend, "cpu")
  ecfg = EvaluateConfig(
    num_envs=min(cfg.episodes, 8),
    num_rows=cfg.num_rows,
    goal_distance=cfg.goal_distance,
  )
  env = build_env(
    scenario_cfg(ecfg, cfg.scenario, student=True, backend=backend), "cpu"
  )
  records: list[dict] = []

  class _Writer:
    def write(self, r: dict) -> None:
      records.append(r)

  try:
    policy = load_policy(cfg.compare, "cpu")
    with torch.inference_mode():
      evaluate_in_env(env, policy, method="training", checkpoint=0,
                      checkpoint_path=cfg.compare, scenario=cfg.scenario,
                      seed=cfg.seed, episodes=cfg.episodes, done=set(),
                      writer=_Writer())  # fmt: skip
  finally:
    env.close()
  return sorted(records, key=lambda r: r["episode"])


def format_summary(summary: dict) -> str:
  """The metrics as a small table (and the gap with ``--compare``)."""
  cols = ["sim2sim"] + [c for c in ("training", "gap") if c in summary]
  lines = ["| metric | " + " | ".join(cols) + " |", "|---" * (len(cols) + 1) + "|"]
  for m in TABLE_METRICS:
    row = [f"{summary[c][m]:.3f}" for c in cols]
    lines.append(f"| {m} | " + " | ".join(row) + " |")
  lines.append(f"real-time factor: {summary['real_time_factor']:.2f}")
  return "\n".join(lines)


__all__ = ["Sim2SimConfig", "ensure_scene", "export_scene", "run_sim2sim"]
