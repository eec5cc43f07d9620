"""``focusnav feasibility``: which of a scenario's episodes can be finished at all?

The episodes are the evaluation's (``focusnav evaluate --seeds S`` draws the same
starts, goals, budgets and obstacle tracks), exported once per seed as sim2sim's
scene folders (``focusnav.workflows.sim2sim.export_scene``). For each episode and
each (top speed, robot radius) the earliest contact-free arrival of a disc robot
(``focusnav.planning.feasibility``) is compared with the time budget: an episode it
cannot finish in time is one no G1 controller walking no faster than that can
finish without touching a moving obstacle. With ``--records``, each episode's bound
stands beside a policy's outcome on it (an evaluation's ``episodes.jsonl``).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

FOOTPRINT_INSET = 0.95
"""``footprint_samples`` puts its outline points this far in from the rim."""


@dataclass
class FeasibilityConfig:
  """The contact-free bound of every episode of a scenario."""

  scenario: str = "flat-dynamic"
  episodes: int = 50
  """Episodes per evaluation seed (the evaluation's first ones)."""
  seeds: tuple[int, ...] = (0,)
  """Evaluation seeds."""
  num_rows: int = 5
  goal_distance: tuple[float, float] | None = None
  speeds: tuple[float, ...] = (0.5, 0.7)
  """Top speeds of the disc robot [m/s] (the prior walks at up to 0.71)."""
  radii: tuple[float, ...] = (0.2, 0.3)
  """Its radii against the moving obstacles [m]."""
  records: tuple[str, ...] = ()
  """Evaluations' ``episodes.jsonl``: their policies' outcomes beside the bound
  (method names must differ between files)."""
  out: str = "runs/feasibility"
  """Scene folders (``scene_s<seed>/``), ``episodes.jsonl`` and ``summary.json``."""


def episode_problem(info, episode, field) -> dict:
  """The disc-robot problem of one scene episode: the static free cells, start,
  goal, budget and the active obstacles' tracks, all relative to the tile's centre."""
  import numpy as np
  import torch

  from focusnav.obstacles.moving import PARK_Z
  from focusnav.planning.feasibility import Track

  cx, cy = episode.tile_center[0], episode.tile_center[1]
  start = (episode.qpos[0] - cx, episode.qpos[1] - cy)
  goal = (episode.goal[0] - cx, episode.goal[1] - cy)
  d0 = math.hypot(goal[0] - start[0], goal[1] - start[1])
  if abs(d0 - episode.distance0) > 0.02:
    raise ValueError(
      f"episode {episode.episode}: the start read from qpos is {d0:.3f} m from the "
      f"goal, the scene says {episode.distance0:.3f} m"
    )
  tracks = []
  for o in episode.obstacles:
    if o.ground_z <= PARK_Z + 1.0:  # parked under the world
      continue
    poly = (np.asarray(o.footprint) / FOOTPRINT_INSET).tolist()
    tracks.append(
      Track(
        start=(o.start[0] - cx, o.start[1] - cy),
        end=(o.end[0] - cx, o.end[1] - cy),
        speed=o.speed,
        phase0=o.phase0,
        footprint=poly,
      )
    )
  return {
    "free": torch.from_numpy(np.isfinite(field)),
    "start": start,
    "goal": goal,
    "t_max": episode.t_max,
    "tracks": tracks,
    "cell": info.metric_cell,
    "half": info.tile_half,
    "success_radius": info.success_radius,
  }


def bounds_of(problem: dict, speeds, radii) -> dict:
  """Earliest arrivals [s] of one episode: ``static_v<speed>`` without the moving
  obstacles and ``v<speed>_r<radius>`` with them (inf: none within the budget)."""
  from focusnav.planning.feasibility import FeasibilityCfg, earliest_arrival

  out = {}
  args = (problem["free"], problem["cell"], problem["half"], problem["start"],
          problem["goal"], problem["success_radius"], problem["t_max"])  # fmt: skip
  for v in speeds:
    out[f"static_v{v:g}"] = earliest_arrival(FeasibilityCfg(speed=v), *args)
    for r in radii:
      cfg = FeasibilityCfg(speed=v, robot_radius=r)
      out[f"v{v:g}_r{r:g}"] = earliest_arrival(cfg, *args, problem["tracks"])
  return out


def _scene(cfg: FeasibilityConfig, seed: int) -> Path:
  """The seed's scene folder, exported unless one of the same request is there."""
  from focusnav.workflows.sim2sim import ensure_scene

  return ensure_scene(Path(cfg.out) / f"scene_s{seed}", cfg.scenario, cfg.episodes,
                      seed, cfg.num_rows, cfg.goal_distance, "feasibility")  # fmt: skip


def read_outcomes(path: str | Path, scenario: str) -> dict:
  """(method, seed, episode) -> the record, from an evaluation's ``episodes.jsonl``."""
  path = Path(path)
  if not path.is_file():
    raise FileNotFoundError(f"--records: no file at {path}")
  out = {}
  for n, line in enumerate(path.read_text().splitlines(), 1):
    if not line.strip():
      continue
    try:
      r = json.loads(line)
    except json.JSONDecodeError as err:
      raise ValueError(f"{path}:{n}: not JSON ({err})") from err
    if r.get("scenario") == scenario:
      key = (f"{r['method']}_{r.get('checkpoint', 0)}", r["seed"], r["episode"])
      out[key] = r
  return out


def summarise(rows: list[dict], keys: list[str], outcomes: dict) -> dict:
  """Shares of episodes finishable in time per bound, and per policy of
  ``outcomes``: its success, and how its time-outs and its failures split into
  finishable and not."""
  n = len(rows)
  summary = {"episodes": n, "feasible": {}}
  for k in keys:
    summary["feasible"][k] = sum(r[k] <= r["t_max"] for r in rows) / max(n, 1)
  policies = sorted({m for m, _, _ in outcomes})
  summary["policies"] = {}
  for m in policies:
    got = [(r, outcomes.get((m, r["seed"], r["episode"]))) for r in rows]
    got = [(r, o) for r, o in got if o is not None]
    if not got:
      continue
    bad = [r for r, o in got if abs(o["t_max_s"] - r["t_max"]) > 0.05]
    if bad:
      raise ValueError(
        f"{m}: {len(bad)} records' budgets differ from the scene's (other episodes; "
        "check --seeds, --num-rows and --goal-distance)"
      )
    per = {
      "episodes": len(got),
      "success": sum(o["success"] for _, o in got) / len(got),
    }
    timeouts = [r for r, o in got if not o["success"] and not o.get("failed", 0.0)]
    for k in keys:
      ok = [(r, o) for r, o in got if r[k] <= r["t_max"]]
      per[k] = {
        "success_where_feasible": (
          sum(o["success"] for _, o in ok) / len(ok) if ok else None
        ),
        "time_outs": len(timeouts),
        "time_outs_feasible": sum(r[k] <= r["t_max"] for r in timeouts),
      }
    summary["policies"][m] = per
  return summary


def run_feasibility(cfg: FeasibilityConfig) -> dict:
  """The bounds of every episode (module docstring); writes ``episodes.jsonl`` and
  ``summary.json`` in ``cfg.out`` and returns the summary."""
  from focusnav.deploy.scene import load_scene
  from focusnav.io import write_json
  from focusnav.progress import CountBar
  from focusnav.terrains.presets import SCENARIOS

  if cfg.scenario not in SCENARIOS:
    raise ValueError(
      f"unknown scenario {cfg.scenario!r}; valid: {', '.join(SCENARIOS)}"
    )
  if cfg.episodes < 1 or not cfg.seeds:
    raise ValueError("--episodes must be positive and --seeds not empty")
  if not cfg.speeds or not cfg.radii:
    raise ValueError("--speeds and --radii need a value each at least")
  outcomes = {}
  for path in cfg.records:
    more = read_outcomes(path, cfg.scenario)
    both = {m for m, _, _ in more} & {m for m, _, _ in outcomes}
    if both:
      raise ValueError(f"--records: {path} repeats the policies {sorted(both)}")
    outcomes.update(more)
  out = Path(cfg.out)
  out.mkdir(parents=True, exist_ok=True)
  rows = []
  keys = [f"static_v{v:g}" for v in cfg.speeds] + [
    f"v{v:g}_r{r:g}" for v in cfg.speeds for r in cfg.radii
  ]
  with CountBar(cfg.episodes * len(cfg.seeds), "episodes", "[feasibility]") as bar:
    for seed in cfg.seeds:
      _, info, fields = load_scene(_scene(cfg, seed))
      for ep in info.episodes[: cfg.episodes]:
        problem = episode_problem(info, ep, fields[ep.episode])
        row = {"seed": seed, "episode": ep.episode, "t_max": ep.t_max,
               "geodesic0": ep.geodesic0, "obstacles": len(problem["tracks"])}  # fmt: skip
        row.update(bounds_of(problem, cfg.speeds, cfg.radii))
        rows.append(row)
        bar.update_to(len(rows))
  text = "\n".join(
    json.dumps({k: (None if v == math.inf else v) for k, v in r.items()}) for r in rows
  )
  tmp = out / "episodes.jsonl.tmp"
  tmp.write_text(text + "\n")
  tmp.replace(out / "episodes.jsonl")
  summary = {
    "scenario": cfg.scenario,
    "seeds": list(cfg.seeds),
    **summarise(rows, keys, outcomes),
  }
  write_json(summary, out / "summary.json")
  return summary


def format_summary(summary: dict) -> str:
  """The summary as a markdown table (a row per bound, a column per policy)."""
  pols = list(summary["policies"])
  head = "| bound | finishable in time | " + " | ".join(
    f"{m}: success where finishable / time-outs finishable" for m in pols
  )
  lines = [head + " |", "|---" * (2 + len(pols)) + "|"]
  for k, share in summary["feasible"].items():
    cells = []
    for m in pols:
      p = summary["policies"][m][k]
      s = p["success_where_feasible"]
      cells.append(
        f"{'-' if s is None else f'{100 * s:.1f} %'} / "
        f"{p['time_outs_feasible']} of {p['time_outs']}"
      )
    lines.append(f"| {k} | {100 * share:.1f} % | " + " | ".join(cells) + " |")
  return "\n".join(lines)
