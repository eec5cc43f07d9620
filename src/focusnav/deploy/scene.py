"""A scenario's world and episodes, exported once from a task for the sim2sim runtime.

A scene folder holds:

- ``scene.mjb``: the compiled MuJoCo model of one env (terrain grid, pillars, boxes,
  the G1 with its position actuators, moving obstacles as mocap bodies), with the
  physics options of the task;
- ``scene.json``: what it is (task, scenario, evaluation seed, names) and every
  episode: the tile, the start state, the goal and its time budget, each moving
  obstacle's trajectory, the robot's randomised physics of that episode;
- ``fields.npz``: per episode, the geodesic distance to the goal over the tile (the
  traverse rate's remaining distance).

Written by ``focusnav.workflows.sim2sim.export_scene``; read here with nothing but
numpy (``load_scene`` also loads the model with ``mujoco``).
"""

from __future__ import annotations

import json
import shutil
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

SCENE_FORMAT = 1
MODEL_FILE = "scene.mjb"
INFO_FILE = "scene.json"
FIELDS_FILE = "fields.npz"


@dataclass
class ObstacleTrack:
  """One moving obstacle's motion in an episode: its bottom centre goes
  ``start + (end - start) * triangle_wave(phase0 + speed * t / |end - start|)``."""

  body: str
  """Its mocap body in the model."""
  start: list[float]
  """[2] segment start, world frame [m]."""
  end: list[float]
  """[2] segment end, world frame [m]."""
  speed: float
  """[m/s]."""
  phase0: float
  """Phase at the episode start (segment lengths)."""
  ground_z: float
  """Bottom z where no ground is found under it; ``PARK_Z`` (-20) when parked [m]."""
  footprint: list[list[float]]
  """[F, 2] points of its footprint relative to its centre [m] (its ground is the
  highest terrain under them)."""


@dataclass
class SceneEpisode:
  """One episode of the scenario, as the training simulator drew it."""

  episode: int
  episode_seed: int
  tile: list[int]
  """(row, col) of its terrain tile."""
  tile_center: list[float]
  """[3] the tile's origin, world frame [m]."""
  qpos: list[float]
  """[nq] start state (the whole model's qpos)."""
  qvel: list[float]
  """[nv]."""
  goal: list[float]
  """[3] goal, world frame [m] (z = ground)."""
  t_max: float
  """Time budget [s]."""
  distance0: float
  """Start-goal distance [m]."""
  geodesic0: float
  """Geodesic start-goal distance on the static world [m]."""
  obstacles: list[ObstacleTrack] = field(default_factory=list)
  model_rows: dict[str, list[list[float]]] = field(default_factory=dict)
  """Randomised model entries of this episode: field -> [flat indices, values]."""
  encoder_bias: list[float] = field(default_factory=list)
  """[J] joint encoder offsets, action order [rad] (read = true + bias)."""


@dataclass
class SceneInfo:
  task: str
  scenario: str
  seed: int
  """Evaluation seed of the episodes (``focusnav.evaluation.episodes``)."""
  control_dt: float
  success_radius: float
  """Reached when the base is this close to the goal [m]."""
  fall_angle: float
  """A base tilt beyond this ends the episode as a fall [rad]."""
  metric_cell: float
  tile_half: float
  clearance: float
  """Of the geodesic fields (``focusnav.planning.geodesic.distance_from_field``)."""
  illegal_bodies: list[str]
  """Bodies whose contact with the terrain ends an episode."""
  episodes: list[SceneEpisode]
  format: int = SCENE_FORMAT


def write_scene(
  out: str | Path, model_bytes: bytes, info: SceneInfo, fields: list[np.ndarray]
) -> Path:
  """Write a scene folder atomically (a temporary folder, then renamed)."""
  out = Path(out)
  if len(fields) != len(info.episodes):
    raise ValueError(f"{len(fields)} fields for {len(info.episodes)} episodes")
  tmp = out.with_name(out.name + ".tmp")
  if tmp.exists():
    shutil.rmtree(tmp)
  tmp.mkdir(parents=True)
  (tmp / MODEL_FILE).write_bytes(model_bytes)
  (tmp / INFO_FILE).write_text(json.dumps(asdict(info)))
  np.savez_compressed(
    tmp / FIELDS_FILE,
    **{f"episode_{e.episode}": f for e, f in zip(info.episodes, fields, strict=True)},
  )
  if out.exists():
    shutil.rmtree(out)
  tmp.rename(out)
  return out


def read_scene_info(path: str | Path) -> SceneInfo:
  """The ``scene.json`` of a scene folder, checked."""
  path = Path(path)
  file = path / INFO_FILE
  if not file.is_file():
    raise FileNotFoundError(f"no scene at {path} (expected {INFO_FILE} there)")
  try:
    raw = json.loads(file.read_text())
  except json.JSONDecodeError as err:
    raise ValueError(f"{file}: not JSON ({err})") from err
  if raw.get("format") != SCENE_FORMAT:
    raise ValueError(
      f"{file}: scene format {raw.get('format')!r}; this focusnav reads {SCENE_FORMAT}"
    )
  episodes = []
  for e in raw.pop("episodes"):
    e["obstacles"] = [ObstacleTrack(**o) for o in e.get("obstacles", [])]
    episodes.append(SceneEpisode(**e))
  return SceneInfo(**raw, episodes=episodes)


def load_scene(path: str | Path):
  """(``mujoco.MjModel``, ``SceneInfo``, geodesic fields by episode index)."""
  import mujoco

  path = Path(path)
  info = read_scene_info(path)
  model = mujoco.MjModel.from_binary_path(str(path / MODEL_FILE))
  with np.load(path / FIELDS_FILE) as data:
    fields = {int(k.split("_")[1]): data[k] for k in data.files}
  missing = [e.episode for e in info.episodes if e.episode not in fields]
  if missing:
    raise ValueError(f"{path}: no geodesic field for episodes {missing}")
  return model, info, fields
