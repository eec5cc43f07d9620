"""sim2sim benchmark: can the plain-MuJoCo runtime run one robot in real time?

On each scenario's exported episodes (one robot, ``focusnav.deploy.sim2sim``), in one
process with torch and onnxruntime on one thread:

- the LiDAR frame (20k rays) and depth frame (64 x 40) cast with ``mj_multiRay``,
  against the geoms within each sensor's reach (the runtime's ``cull``) and, as the
  baseline, against the whole world; the sensing real-time factor is
  1 / (10 Hz x LiDAR frame + 30 Hz x depth frame);
- the controller's step (observations from the readings + the ONNX student) and the
  physics of one control period;
- the real-time factor of the whole loop (simulated / wall time).

Each episode's tile says which geoms it casts against (heightfields among them).
"""

from __future__ import annotations

import statistics
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from focusnav.bench.common import finish, median_seconds


@dataclass
class Sim2SimBenchConfig:
  """Real-time factors of the sim2sim runtime, per scenario and episode tile."""

  scenarios: tuple[str, ...] = ("flat-dynamic", "unstructured-dynamic")
  episodes: int = 4
  """Episodes (tiles) per scenario."""
  onnx: str | None = None
  """An exported student; default: a randomly initialised FocusNav student exported
  for the benchmark (the cost does not depend on the weights)."""
  repeats: int = 5
  """Timed casts per sensor and episode (median)."""
  loop_steps: int = 100
  """Control steps of the timed loop per episode."""
  threads: int = 1
  """torch / onnxruntime threads (one core, as on a robot's spare core)."""
  work_dir: str | None = None
  """Where the scenes and the ONNX go (default: a temporary folder)."""
  json: str | None = None


def _random_student(folder: Path) -> Path:
  import torch

  from focusnav.models import StudentModelCfg, StudentPolicy
  from focusnav.models.checkpoint import save_student
  from focusnav.workflows.export import ExportConfig, run_export

  torch.manual_seed(0)
  save_student(StudentPolicy(StudentModelCfg(method="focusnav")), folder / "s.pt")
  out, _ = run_export(ExportConfig(checkpoint=str(folder / "s.pt"), num_points=1024))
  return out


def _loop_rtf(robot, controller, episode, steps: int) -> float:
  import numpy as np

  from focusnav.deploy.controller import Goal
  from focusnav.deploy.safety import SafetyStop

  robot.start_episode(episode)
  controller.reset(Goal(np.asarray(episode.goal), episode.t_max))
  wall = 0.0
  for _ in range(steps):
    t = time.perf_counter()
    try:
      controller.step(robot)
    except SafetyStop:  # the untrained student falls: start over, untimed
      robot.start_episode(episode)
      controller.reset(Goal(np.asarray(episode.goal), episode.t_max))
      continue
    robot.step()
    wall += time.perf_counter() - t
  return steps * controller.meta.control_dt / wall


def _cast_set(robot, sensor, cull: bool) -> tuple[int, int]:
  """(geoms, heightfields) a LiDAR cast from the current pose goes through."""
  import mujoco
  import numpy as np

  m = robot.model
  use = np.isin(m.geom_group, (0, 1, 4))
  if cull:
    pos, _ = robot._sensor_pose(sensor)
    use[robot.beyond(pos, sensor.reach)] = False
  hfield = use & (m.geom_type == mujoco.mjtGeom.mjGEOM_HFIELD)
  return int(use.sum()), int(hfield.sum())


def bench_sim2sim(cfg: Sim2SimBenchConfig, progress=print) -> dict:
  import mujoco
  import numpy as np
  import torch

  from focusnav.deploy.controller import Controller, Goal
  from focusnav.deploy.metadata import read_metadata
  from focusnav.deploy.scene import load_scene, read_scene_info
  from focusnav.deploy.sim2sim import SimRobot
  from focusnav.workflows.sim2sim import export_scene

  torch.set_num_threads(cfg.threads)
  work = Path(cfg.work_dir or tempfile.mkdtemp(prefix="focusnav_bench_sim2sim_"))
  work.mkdir(parents=True, exist_ok=True)
  onnx = Path(cfg.onnx) if cfg.onnx else _random_student(work)
  meta = read_metadata(onnx)
  controller = Controller(onnx, threads=cfg.threads)
  result: dict = {"threads": cfg.threads, "onnx": str(onnx), "scenarios": {}}
  for name in cfg.scenarios:
    scene = work / name
    try:  # a scene this benchmark exported before
      ready = len(read_scene_info(scene).episodes) == cfg.episodes
    except (FileNotFoundError, ValueError):
      ready = False
    if not ready:
      progress(f"[bench sim2sim] {name}: exporting {cfg.episodes} episodes")
      export_scene(name, scene, cfg.episodes)
    model, info, fields = load_scene(scene)
    rows = []
    for ep in info.episodes:
      per = {"episode": ep.episode, "tile": ep.tile}
      for cull, key in ((True, "near"), (False, "world")):
        robot = SimRobot(model, info, meta, fields, cull=cull)
        robot.start_episode(ep)
        per[f"{key}_geoms"], per[f"{key}_hfields"] = _cast_set(
          robot, robot._sensors["lidar"], cull
        )
        lidar = robot._sensors["lidar"]
        depth = robot._sensors["depth"]
        t_l = median_seconds(lambda s=lidar, r=robot: r._cast(s), cfg.repeats)
        t_d = median_seconds(lambda s=depth, r=robot: r._cast(s), cfg.repeats)
        per[f"{key}_lidar_frame_ms"] = round(1e3 * t_l, 3)
        per[f"{key}_depth_frame_ms"] = round(1e3 * t_d, 3)
        per[f"{key}_lidar_rays_per_s"] = round(meta.lidar["rays_per_frame"] / t_l)
        if cull:  # the same cast with the heightfields left out: what they cost
          hf = robot.model.geom_type == mujoco.mjtGeom.mjGEOM_HFIELD
          saved = robot.model.geom_group[hf].copy()
          robot.model.geom_group[hf] = 5
          t_h = median_seconds(lambda s=lidar, r=robot: r._cast(s), cfg.repeats)
          robot.model.geom_group[hf] = saved
          per["near_no_hfield_lidar_frame_ms"] = round(1e3 * t_h, 3)
        per[f"{key}_sensing_rtf"] = round(
          1.0 / (lidar.rate_hz * t_l + depth.rate_hz * t_d), 2
        )
      robot = SimRobot(model, info, meta, fields)
      robot.start_episode(ep)
      controller.reset(Goal(np.asarray(ep.goal), ep.t_max))

      def observe(c=controller, r=robot):
        c._lidar_key = None  # voxelise the LiDAR frame again (once per frame live)
        return c.inputs(r)

      feeds = observe()
      t_obs = median_seconds(observe, cfg.repeats)
      t_net = median_seconds(
        lambda f=feeds: controller.session.run(None, f), cfg.repeats
      )

      def physics(r=robot):
        for _ in range(r.decimation):
          mujoco.mj_step(r.model, r.data)

      per["observation_ms"] = round(1e3 * t_obs, 3)
      per["onnx_ms"] = round(1e3 * t_net, 3)
      per["physics_period_ms"] = round(1e3 * median_seconds(physics, cfg.repeats), 3)
      per["loop_rtf"] = round(_loop_rtf(robot, controller, ep, cfg.loop_steps), 2)
      per["near_vs_world_lidar"] = round(
        per["world_lidar_frame_ms"] / per["near_lidar_frame_ms"], 2
      )
      progress(f"[bench sim2sim] {name} episode {ep.episode}: {per}")
      rows.append(per)
    result["scenarios"][name] = {
      "episodes": rows,
      "median_loop_rtf": statistics.median(r["loop_rtf"] for r in rows),
      "min_sensing_rtf": min(r["near_sensing_rtf"] for r in rows),
    }
  return finish(result, cfg.json)
