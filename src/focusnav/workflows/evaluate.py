"""``focusnav evaluate``: policies x scenarios x evaluation seeds, the paper's way.

Every env runs its own quota of episodes and the world of each episode depends on the
evaluation seed and the episode index only (``focusnav.evaluation.episodes``), so all
methods meet the same episodes. Records are appended to ``episodes.jsonl`` as episodes
finish; a rerun with the same ``--out`` runs only what is missing.
"""

from __future__ import annotations

import gc
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Literal

from focusnav.evaluation.table import TABLE1_SCENARIOS
from focusnav.workflows.common import choose_backend, default_device

RECORDS = "episodes.jsonl"
ROLLOUTS = "rollouts"
"""Per-step records of the recorded episodes (``focusnav.evaluation.recorder``)."""
FIGURES = "figures"
IDENTITY = "evaluate.json"


@dataclass
class EvaluateConfig:
  """Evaluate policies on scenarios: Table 1, Fig. 11, per-episode records."""

  policy: tuple[str, ...] = ()
  """``METHOD=PATH[,PATH...]``, one or more: several paths are the method's training
  seeds. PATH is an oracle or student checkpoint, an ``.onnx`` student, ``pilot``
  (the privileged pilot on the locomotion prior; ``pilot:fan`` without its space-time
  layer), ``loco:VX,VY,WZ`` (the prior with
  a constant command) or ``scripted:stand|teleport|fall@N``."""
  scenarios: tuple[str, ...] = TABLE1_SCENARIOS
  """Scenario names (``focusnav view-scenario`` lists them); the six Fig. 11 scenes
  are slope-22 stairs-16cm flat-boxes slope-dynamic slope-boxes stairs-boxes."""
  episodes: int = 100
  """Episodes per scenario, per checkpoint and per evaluation seed."""
  seeds: tuple[int, ...] = (0,)
  """Evaluation seeds (each gives its own episodes)."""
  num_envs: int = 16
  """Parallel envs; the episodes do not depend on it."""
  num_rows: int = 5
  """Terrain rows of each scenario's world (part of the episodes' identity)."""
  goal_distance: tuple[float, float] | None = None
  """Override the goal distance range [m] (shorter episodes for quick CPU checks;
  part of the episodes' identity)."""
  out: str = "runs/evaluate"
  """Output folder: episodes.jsonl, summary.json, table.{md,csv,tex}, fig11.png."""
  reference: Literal["none", "paper"] = "none"
  """``paper`` adds the paper's Table 1 rows, labelled as the paper's."""
  record_envs: int = 1
  """Envs whose episodes are recorded step by step for the analysis figures (the
  first ones; 0 = none)."""
  record_episodes: int = 1
  """Counted episodes recorded per recorded env, per policy, scenario and seed."""
  record_cloud: bool = True
  """Store the observed cloud in the records (about 40 kB per step)."""
  backend: str | None = None
  """Physics backend (warp or mujoco-c); default mujoco-c on a CPU, warp on a GPU."""
  device: str | None = None


@dataclass
class PolicySpec:
  method: str
  paths: list[str] = field(default_factory=list)


def split_paths(paths: str) -> list[str]:
  """The PATHs of ``METHOD=PATH[,PATH...]``: ``loco:VX,VY,WZ`` holds commas of its
  own, so it is one policy, not three paths."""
  return [paths] if paths.startswith("loco:") else [p for p in paths.split(",") if p]


def parse_policies(specs: tuple[str, ...]) -> list[PolicySpec]:
  """``METHOD=PATH[,PATH...]`` -> specs; a clear error for a malformed one or a file
  that does not exist."""
  from focusnav.evaluation.policies import SCRIPTED, is_builtin, pilot_options

  if not specs:
    raise ValueError("no --policy given: pass METHOD=PATH[,PATH...] at least once")
  out, seen = [], set()
  for spec in specs:
    method, sep, paths = spec.partition("=")
    if not sep or not method or not paths:
      raise ValueError(f"--policy {spec!r}: expected METHOD=PATH[,PATH...]")
    if method in seen:
      raise ValueError(f"--policy: method {method!r} given twice")
    seen.add(method)
    items = split_paths(paths)
    for p in items:
      if p.startswith("loco:"):
        from focusnav.locomotion.env_pilot import LocoCommandPolicy

        LocoCommandPolicy.parse(p)  # a malformed command fails here, not minutes on
      pilot_options(p)  # so does an unknown pilot option
      if not is_builtin(p) and not Path(p).is_file():
        raise FileNotFoundError(f"--policy {method}: no such file {p}")
      if p.startswith("scripted:") and not any(
        p[9:] == s or (s == "fall@N" and p[9:].startswith("fall@")) for s in SCRIPTED
      ):
        raise ValueError(
          f"--policy {method}: unknown {p}; valid: {', '.join(SCRIPTED)}"
        )
    out.append(PolicySpec(method, items))
  return out


def _identity(cfg: EvaluateConfig) -> dict:
  """What the episodes depend on besides the seed and the index: the protocol
  (``focusnav.protocol``) and the world's settings."""
  from focusnav.protocol import PROTOCOL

  return {
    "protocol": PROTOCOL,
    "num_rows": cfg.num_rows,
    "goal_distance": list(cfg.goal_distance) if cfg.goal_distance else None,
  }


def _check_identity(out: Path, cfg: EvaluateConfig) -> None:
  import json

  from focusnav.io import write_json
  from focusnav.protocol import check_protocol

  path = out / IDENTITY
  ident = _identity(cfg)
  if path.is_file():
    stored = json.loads(path.read_text()).get("identity")
    check_protocol(stored.get("protocol"), str(out))
    if stored != ident:
      diff = {k: (stored.get(k), v) for k, v in ident.items() if stored.get(k) != v}
      raise ValueError(
        f"{out} holds episodes of another world setting {diff} (stored, asked); "
        "use another --out"
      )
  write_json({"identity": ident, "config": asdict(cfg)}, path)


def refuse_other_policies(
  records: list[dict],
  paths: dict,
  versions: dict,
  where: Path,
  digests: dict | None = None,
) -> None:
  """Records that are not this evaluation's policy's under its name are refused:
  those of another path, and those of another pilot (or of students of another
  pilot) even under the same name and path.

  Args:
    records: The folder's episode records.
    paths: ``(method, training seed) -> --policy path``.
    versions: The same keys -> the pilot each path is or learned from (None: no
      pilot; ``focusnav.evaluation.policies.pilot_version``).
    where: The records' file (for the message).
    digests: The same keys -> the file's ``checkpoint_digest`` (None: not a file);
      a record that holds another digest was made by another file at that path.
      Records made before digests were recorded are not checked.

  Raises:
    ValueError: A record of a policy in ``paths`` names another path, holds
      another pilot version than ``versions`` (version 1 where it holds none), or
      another file's digest.
  """
  for r in records:
    key = (r["method"], r["checkpoint"])
    if key in paths and r.get("checkpoint_path") != paths[key]:
      raise ValueError(
        f"{where} has episodes of {r['method']} (training seed {key[1]}) from "
        f"{r.get('checkpoint_path')}, not {paths[key]}; use another --out or method name"
      )
    want = versions.get(key)
    if want is not None and r.get("pilot_version", 1) != want:
      raise ValueError(
        f"{where} has episodes of {r['method']} (training seed {key[1]}) of pilot "
        f"version {r.get('pilot_version', 1)}; {paths[key]} is of pilot version "
        f"{want}; use another --out"
      )
    held = r.get("checkpoint_sha256")
    have = (digests or {}).get(key)
    if held is not None and have is not None and held != have:
      raise ValueError(
        f"{where} has episodes of {r['method']} (training seed {key[1]}) made by "
        f"another file at {paths[key]} (SHA-256 {held}..., now {have}...): the "
        "checkpoint was replaced since; use another --out"
      )


def scenario_cfg(
  cfg: EvaluateConfig,
  scenario: str,
  student: bool,
  backend: str,
  actor_history: dict[str, int] | None = None,
):
  """The env config of one scenario for this evaluation (a student's: only what a
  student and the recorder read, ``student_evaluation_env_cfg``; an oracle's with
  the actor's observation history its checkpoint was trained with, if any)."""
  from focusnav.tasks.nav.env_cfgs import (
    GOAL,
    scenario_env_cfg,
    student_evaluation_env_cfg,
    with_observation_history,
  )

  env_cfg = scenario_env_cfg(
    scenario, num_envs=cfg.num_envs, num_rows=cfg.num_rows, student=student
  )
  env_cfg.sim.backend = backend
  # The robot's randomised physics (friction, encoder bias, COM) is drawn per episode
  # at its seeded reset, not once per env at startup: the episode then fixes it, as
  # it fixes the start and goal, whatever env runs it.
  for term in env_cfg.events.values():
    if term.mode == "startup":
      term.mode = "reset"
  if cfg.goal_distance is not None:
    env_cfg.commands[GOAL].distance_range = tuple(cfg.goal_distance)
  if student:
    return student_evaluation_env_cfg(env_cfg)
  return with_observation_history(env_cfg, "actor", actor_history or {})


def with_terrain(records: list[dict], cfg: EvaluateConfig) -> list[dict]:
  """``records``, each naming its tile's sub-terrain (``terrain``): records written
  before the harness named it get it from their scenario's world, laid out again
  from its config (``focusnav.terrains.layout``); the file is left as it is."""
  from focusnav.terrains.layout import tile_names

  layouts: dict[str, list[list[str]] | None] = {}
  out = []
  for r in records:
    if "terrain" not in r and "tile" in r:
      sc = r["scenario"]
      if sc not in layouts:
        gen = scenario_cfg(cfg, sc, False, "mujoco-c").scene.terrain.terrain_generator
        layouts[sc] = tile_names(gen) if gen is not None else None
      names = layouts[sc]
      if names is not None:
        row, col = r["tile"]
        r = {**r, "terrain": names[row][col]}
    out.append(r)
  return out


def env_kind(policy) -> tuple[str, tuple[tuple[str, int], ...]]:
  """The env a policy runs in: its world and the actor's observation history
  (``OraclePolicy.actor_history``; none for the other policies), sortable."""
  history = getattr(policy, "actor_history", None) or {}
  return policy.world, tuple(sorted(history.items()))


def evaluate_in_env(
  env,
  policy,
  *,
  method: str,
  checkpoint: int,
  checkpoint_path: str,
  scenario: str,
  seed: int,
  episodes: int,
  done: set[int],
  writer,
  bar=None,
  recorder=None,
  pilot_version: int | None = None,
  checkpoint_digest: str | None = None,
) -> int:
  """Run one (policy, scenario, seed) in an open env, appending each new record to
  ``writer`` (with ``pilot_version``, the pilot the policy is or learned from, and
  ``checkpoint_digest`` as ``checkpoint_sha256``, its file's, where not None);
  returns the records written."""
  from focusnav.evaluation.episodes import EpisodePlan
  from focusnav.evaluation.harness import num_tiles, run_episodes

  plan = EpisodePlan(
    seed=seed,
    num_episodes=episodes,
    num_envs=env.num_envs,
    num_tiles=num_tiles(env),
    skip=frozenset(done),
  )
  tags = {
    "method": method,
    "checkpoint": checkpoint,
    "checkpoint_path": checkpoint_path,
    "scenario": scenario,
    "seed": seed,
    **({"pilot_version": pilot_version} if pilot_version is not None else {}),
    **(
      {"checkpoint_sha256": checkpoint_digest} if checkpoint_digest is not None else {}
    ),
  }
  start = bar.n if bar is not None else 0

  def record(r: dict) -> None:
    writer.write({**tags, **r})

  def progress(n: int) -> None:
    if bar is not None:
      bar.update_to(start + n)

  return run_episodes(env, policy, plan, record, progress, recorder=recorder)


def run_evaluate(cfg: EvaluateConfig, write_figures: bool = True) -> dict:
  """Evaluate; returns the summary (also in ``out/summary.json``) and writes the
  table and, when a Fig. 11 scene was run, ``fig11.png``.

  ``write_figures=False`` leaves the tables, figures and report to the caller
  (``write_outputs``, e.g. with a note made from the summary): they are drawn once.

  Raises:
    ValueError, FileNotFoundError, CheckpointMismatchError: Bad scenario, policy spec,
      file or a policy that does not fit its task.
  """
  from focusnav.evaluation.policies import load_policy
  from focusnav.evaluation.recorder import RolloutRecorder
  from focusnav.evaluation.records import RecordWriter, read_records
  from focusnav.evaluation.table import summarize
  from focusnav.io import write_json
  from focusnav.progress import CountBar
  from focusnav.terrains.presets import SCENARIOS
  from focusnav.workflows.common import build_env

  for sc in cfg.scenarios:
    if sc not in SCENARIOS:
      raise ValueError(f"unknown scenario {sc!r}; valid: {', '.join(SCENARIOS)}")
  if cfg.episodes < 1 or cfg.num_envs < 1 or not cfg.seeds:
    raise ValueError("--episodes and --num-envs must be positive, --seeds non-empty")
  specs = parse_policies(cfg.policy)
  device = cfg.device or default_device()
  backend = choose_backend(cfg.backend, device)
  out = Path(cfg.out)
  out.mkdir(parents=True, exist_ok=True)
  _check_identity(out, cfg)
  records_path = out / RECORDS
  existing = read_records(records_path, repair=True)
  done: dict[tuple, set[int]] = {}
  for r in existing:
    key = (r["method"], r["checkpoint"], r["scenario"], r["seed"])
    done.setdefault(key, set()).add(r["episode"])

  paths = {(s.method, i): p for s in specs for i, p in enumerate(s.paths)}
  from focusnav.evaluation.policies import checkpoint_digest, pilot_version

  versions = {k: pilot_version(p) for k, p in paths.items()}
  digests = {k: checkpoint_digest(p) for k, p in paths.items()}
  refuse_other_policies(existing, paths, versions, records_path, digests)

  # Load every policy first: a bad file fails before minutes of building worlds.
  policies = {
    (s.method, i): load_policy(p, device) for s in specs for i, p in enumerate(s.paths)
  }
  total = len(policies) * len(cfg.scenarios) * len(cfg.seeds) * cfg.episodes
  already = sum(
    len({j for j in done.get((m, i, sc, seed), set()) if j < cfg.episodes})
    for (m, i) in policies
    for sc in cfg.scenarios
    for seed in cfg.seeds
  )
  t0 = time.time()
  with RecordWriter(records_path) as writer, CountBar(total, "episodes") as bar:
    bar.update_to(already)
    # One world per kind of env a policy needs: the oracle's (by the actor's
    # observation history) or the student's.
    kinds = sorted({env_kind(p) for p in policies.values()})
    for sc in cfg.scenarios:
      for kind in kinds:
        world, history = kind[0], dict(kind[1])
        todo = [k for k, p in policies.items() if env_kind(p) == kind]
        missing = [
          (k, seed)
          for k in todo
          for seed in cfg.seeds
          if len({j for j in done.get((*k, sc, seed), set()) if j < cfg.episodes})
          < cfg.episodes
        ]
        if not missing:
          continue
        env = build_env(
          scenario_cfg(cfg, sc, world == "student", backend, history), device
        )
        try:
          for (method, i), seed in missing:
            spec = next(s for s in specs if s.method == method)
            tags = {"scenario": sc, "method": method, "checkpoint": i, "seed": seed}
            recorder = (
              RolloutRecorder(
                out / ROLLOUTS,
                tags,
                env_ids=tuple(range(min(cfg.record_envs, cfg.num_envs))),
                episodes=cfg.record_episodes,
                with_cloud=cfg.record_cloud,
              )
              if cfg.record_envs > 0
              else None
            )
            evaluate_in_env(
              env,
              policies[(method, i)],
              method=method,
              checkpoint=i,
              checkpoint_path=spec.paths[i],
              scenario=sc,
              seed=seed,
              episodes=cfg.episodes,
              done=done.get((method, i, sc, seed), set()),
              writer=writer,
              bar=bar,
              recorder=recorder,
              pilot_version=versions[(method, i)],
              checkpoint_digest=digests[(method, i)],
            )
        finally:
          env.close()
          # Free the closed world now (its simulation sits in reference cycles)
          # rather than beside the next scenario's.
          gc.collect()

  records = [
    r
    for r in read_records(records_path)
    if r["episode"] < cfg.episodes
    and r["scenario"] in cfg.scenarios
    and r["seed"] in cfg.seeds
    and (r["method"], r["checkpoint"]) in policies
  ]
  summary = summarize(with_terrain(records, cfg))
  result = {
    "protocol": _identity(cfg)["protocol"],
    "summary": summary,
    "episodes": len(records),
    "wall_time_s": round(time.time() - t0, 1),
    "device": device,
    "backend": backend,
    "policies": {s.method: s.paths for s in specs},
    "config": asdict(cfg),
  }
  write_json(result, out / "summary.json")
  if write_figures:
    result["figures"] = write_outputs(out, reference=cfg.reference)
  return result


def write_partial(
  run: str | Path, out: str | Path, reference: str = "none"
) -> tuple[dict, dict]:
  """The summary, tables and report of an evaluation stopped part-way (or still
  running), written to ``out`` (not into ``run``, whose files a resumed
  evaluation and the pipeline's publishing own), summarised as at the end of a
  run from the records of ``run`` so far: those of its configuration's
  (``evaluate.json``) policies, seeds and episodes, in every scenario recorded
  (runs sharing a folder may each have asked for other scenarios), and only each
  (policy, scenario, evaluation seed) whose episodes are all there, so that no
  mean leans on the episodes that happened to finish first. The table's footnote
  and the report give the count used against the count asked.
  ``focusnav analyze RUN --partial OUT``.

  Returns:
    (the summary written to ``out/summary.json``, figure kind -> files).

  Raises:
    FileNotFoundError: ``run`` holds no ``evaluate.json`` or no records.
    ValueError: ``out`` is ``run``.
  """
  import json

  from focusnav.evaluation.records import read_records
  from focusnav.evaluation.table import summarize
  from focusnav.io import write_json

  run, out = Path(run), Path(out)
  if out.resolve() == run.resolve():
    raise ValueError(f"write the partial outputs of {run} to another folder")
  ident_path, records_path = run / IDENTITY, run / RECORDS
  for p in (ident_path, records_path):
    if not p.is_file():
      raise FileNotFoundError(f"{p}: not an evaluation folder (run focusnav evaluate)")
  saved = json.loads(ident_path.read_text())
  raw = saved.get("config", {})
  known = {f.name for f in fields(EvaluateConfig)}
  cfg = EvaluateConfig(
    **{k: tuple(v) if isinstance(v, list) else v for k, v in raw.items() if k in known}
  )
  paths = {}
  for spec in cfg.policy:
    method, _, listed = spec.partition("=")
    paths.update({(method, i): p for i, p in enumerate(split_paths(listed))})
  asked = [
    r
    for r in read_records(records_path)
    if r["episode"] < cfg.episodes
    and r["seed"] in cfg.seeds
    and (r["method"], r["checkpoint"]) in paths
  ]
  cells: dict[tuple, set[int]] = {}
  for r in asked:
    key = (r["method"], r["checkpoint"], r["scenario"], r["seed"])
    cells.setdefault(key, set()).add(r["episode"])
  complete = {k for k, eps in cells.items() if len(eps) == cfg.episodes}
  records = [
    r
    for r in asked
    if (r["method"], r["checkpoint"], r["scenario"], r["seed"]) in complete
  ]
  scenarios = set(cfg.scenarios) | {r["scenario"] for r in asked}
  expected = len(paths) * len(scenarios) * len(cfg.seeds) * cfg.episodes
  result = {
    "protocol": saved.get("identity", {}).get("protocol", "v1"),
    "summary": summarize(with_terrain(records, cfg)),
    "episodes": len(records),
    "partial": {"episodes": len(records), "expected": expected, "of": str(run)},
    "policies": {m: [paths[k] for k in sorted(paths) if k[0] == m] for m, _ in paths},
    "config": asdict(cfg),
  }
  out.mkdir(parents=True, exist_ok=True)
  write_json(result, out / "summary.json")
  return result, write_outputs(out, reference=reference)


def write_outputs(out: str | Path, reference: str = "none", note: str = "") -> dict:
  """Tables, figures and ``report.html`` of an evaluation folder, from its files
  alone (``summary.json``, ``rollouts/``); returns figure kind -> files. This is what
  ``focusnav analyze DIR`` redraws."""
  import json

  from focusnav.evaluation.analysis import draw_all
  from focusnav.evaluation.fig11 import plot_fig11
  from focusnav.evaluation.ordering import (
    ORDER_METRICS,
    method_ordering,
    ordering_text,
  )
  from focusnav.evaluation.report import write_report
  from focusnav.evaluation.table import (
    FIG11_SCENES,
    METHOD_NAMES,
    table_csv,
    table_latex,
    table_markdown,
    with_paper_reference,
  )
  from focusnav.io import write_json

  out = Path(out)
  path = out / "summary.json"
  if not path.is_file():
    raise FileNotFoundError(f"{path}: not an evaluation folder (run focusnav evaluate)")
  result = json.loads(path.read_text())
  summary = result["summary"]
  protocol = result.get("protocol", "v1")
  table = with_paper_reference(summary) if reference == "paper" else summary
  footnote = f"\nEpisodes of protocol {protocol} (docs/evaluation.md).\n"
  partial = result.get("partial")
  if partial:
    # An interrupted evaluation's records so far (``write_partial``).
    done = (
      f"Partial: {partial['episodes']} of the {partial['expected']} episodes asked "
      f"of {partial['of']} in the scenarios recorded so far (only evaluation seeds "
      "whose episodes are all there)."
    )
    footnote += done + "\n"
    note = (note + " " if note else "") + done
  (out / "table.md").write_text(table_markdown(table) + footnote)
  (out / "table.csv").write_text(table_csv(table))
  (out / "table.tex").write_text(
    table_latex(table) + f"% Episodes of protocol {protocol} (docs/evaluation.md).\n"
  )
  figures: dict[str, list[str]] = {}
  if any(sc in FIG11_SCENES for s in summary.values() for sc in s):
    figures["fig11"] = [str(plot_fig11(summary, out / "fig11.png"))]
  if (out / ROLLOUTS).is_dir():
    figures.update(draw_all(out / ROLLOUTS, out / FIGURES))
  if any(_is_pilot_row(result, m) for m in summary):
    note = (note + " " if note else "") + PILOT_ROW_NOTE
  note = (note + " " if note else "") + f"Episodes of protocol {protocol}."
  # The paper's ordering on success, and on the traverse rate (which still ranks the
  # methods where few episodes succeed).
  orderings = {
    m: o for m in ORDER_METRICS if (o := method_ordering(summary, metric=m)) is not None
  }
  ordering_path = out / "ordering.json"
  if orderings:
    write_json(orderings, ordering_path)
  elif ordering_path.is_file():
    ordering_path.unlink()  # a folder re-evaluated without every method
  write_report(
    out,
    table,
    figures,
    result.get("config", {}),
    note=note,
    ordering=" ".join(ordering_text(o, METHOD_NAMES) for o in orderings.values()),
  )
  return figures


PILOT_ROW_NOTE = (
  "The pilot's row is the hierarchical velocity-command baseline: a privileged "
  "planner (the goal's geodesic field, the moving obstacles' exact tracks) driving "
  "holosoma's pretrained G1 locomotion prior. It is the paradigm the paper argues "
  "against; no peer reports it."
)


def _is_pilot_row(result: dict, method: str) -> bool:
  """Whether ``method`` of an evaluation ran the built-in pilot."""
  from focusnav.evaluation.policies import is_pilot

  for spec in result.get("config", {}).get("policy", []):
    name, _, paths = str(spec).partition("=")
    if name == method and is_pilot(paths):
      return True
  return False
