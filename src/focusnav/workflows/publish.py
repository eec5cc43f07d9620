"""Campaign runs that outlive the machine they ran on.

A long pipeline (``students-cpu``) spans sessions, and its run folder (``runs/``) is
not committed. With a preset's ``publish`` folder, the newest checkpoint of every
gait and distillation stage is copied there (``publish``), with what shows its
progress: a gait run's ``metrics.jsonl`` and ``curves.png``, a distillation run's
``params/`` and ``curves.png``. Only the newest checkpoint of a stage is kept there.
Before a rerun, ``restore`` copies each published checkpoint that is newer than the
run folder's back into it, where the stage resumes from it as from its own, unless it
learned from another pilot (``stale``): a campaign of a newer pilot starts afresh and
its checkpoints replace the stale ones as they come:

- gait: ``<publish>/gait/seed<k>/gait_<it>.pt`` -> ``<out>/gait/seed<k>/``;
- distillation: ``<publish>/<method>/seed<k>/model_<it>.pt`` ->
  ``<out>/distill/<method>/seed<k>/published/restored/`` (a run folder of its own,
  which the pipeline's search for the newest ``model_<it>.pt`` finds).
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

RESTORED_RUN = ("published", "restored")
"""The run folder (two levels, as rsl_rl's experiment/time) a restored distillation
checkpoint goes into."""


@dataclass(frozen=True)
class StageFolders:
  """Where one stage's run lives and where it is published."""

  kind: str
  """``gait`` or ``distill``."""
  run: Path
  """The stage's folder under the pipeline's ``--out``."""
  published: Path
  recipe: tuple[tuple[str, object], ...] = ()
  """(model-config field, the campaign's value) pairs a distillation checkpoint must
  hold to be the campaign's (``stale``); a field it lacks has
  ``StudentModelCfg``'s default."""


def stage_folders(
  out: str | Path,
  publish: str | Path,
  methods: tuple[str, ...],
  training_seeds: int,
  gait: bool,
  seeds: tuple[int, ...] | None = None,
  recipe: dict | None = None,
) -> list[StageFolders]:
  """Every gait (when ``gait``) and distillation stage of a pipeline, in its order
  (of the training seeds ``seeds`` only, when given); ``recipe``: the model-config
  fields its students must hold (``StageFolders.recipe``)."""
  held = tuple(sorted((recipe or {}).items()))
  out, publish = Path(out), Path(publish)
  folders = []
  for k in range(training_seeds) if seeds is None else seeds:
    if gait:
      folders.append(
        StageFolders("gait", out / "gait" / f"seed{k}", publish / "gait" / f"seed{k}")
      )
    for m in methods:
      run = out / "distill" / m
      if training_seeds > 1:
        run = run / f"seed{k}"
      folders.append(StageFolders("distill", run, publish / m / f"seed{k}", held))
  return folders


def _iteration(path: Path) -> int:
  return int(path.stem.split("_")[1])


def newest_checkpoint(folder: StageFolders, where: str) -> Path | None:
  """The newest checkpoint of a stage in its run folder (``where="run"``: for a
  distillation, in any of its run folders) or in its published folder."""
  from focusnav.learning.checkpoint import checkpoints_in, newest_checkpoint_under
  from focusnav.workflows.gait import checkpoints

  root = folder.run if where == "run" else folder.published
  if not root.is_dir():
    return None
  if folder.kind == "gait":
    found = checkpoints(root)
  elif where == "run":
    return newest_checkpoint_under(root)
  else:
    found = checkpoints_in(root)
  return max(found, key=_iteration) if found else None


def _copy(src: Path, dst: Path) -> None:
  """Copy a file through a temporary name (a crash leaves no half file)."""
  from focusnav.io import atomic_path

  with atomic_path(dst) as tmp:
    shutil.copyfile(src, tmp)


def _newer(a: Path | None, b: Path | None) -> bool:
  return a is not None and (b is None or _iteration(a) > _iteration(b))


def stale(path: Path | None, recipe: tuple[tuple[str, object], ...] = ()) -> bool:
  """A checkpoint that learned from another pilot than this one
  (``focusnav.locomotion.teacher.PILOT_VERSION``), or whose model config differs
  from ``recipe`` (``StageFolders.recipe``): not this campaign's, whatever its
  iteration (a checkpoint of an oracle's student is never stale by its pilot)."""
  from dataclasses import fields

  from focusnav.io import CheckpointMismatchError, read_checkpoint_file
  from focusnav.locomotion.teacher import PILOT_VERSION, pilot_version_of
  from focusnav.models.config import StudentModelCfg

  if path is None:
    return False
  try:
    data = read_checkpoint_file(path)
  except CheckpointMismatchError:  # unreadable: the stage's own check says so
    return False
  held = pilot_version_of(data)
  if held is not None and held != PILOT_VERSION:
    return True
  saved = data.get("model_cfg") or {} if isinstance(data, dict) else {}
  defaults = {f.name: f.default for f in fields(StudentModelCfg)}
  return any(saved.get(k, defaults.get(k)) != v for k, v in recipe)


def publish(folders: list[StageFolders]) -> list[Path]:
  """Copy each stage's newest checkpoint (and its progress files) to its published
  folder when it is newer than what is there; returns the checkpoints copied."""
  copied = []
  for f in folders:
    src = newest_checkpoint(f, "run")
    there = newest_checkpoint(f, "published")
    if (
      src is None
      or stale(src, f.recipe)
      or not (_newer(src, there) or stale(there, f.recipe))
    ):
      continue
    f.published.mkdir(parents=True, exist_ok=True)
    dst = f.published / src.name
    _copy(src, dst)
    pattern = "gait_*.pt" if f.kind == "gait" else "model_*.pt"
    for old in f.published.glob(pattern):
      if old != dst:
        old.unlink()
    if f.kind == "gait":
      for name in ("metrics.jsonl", "curves.png", "params.json"):
        if (src.parent / name).is_file():
          _copy(src.parent / name, f.published / name)
    else:
      _publish_distill_extras(src.parent, f.run, f.published)
    copied.append(dst)
  return copied


def _publish_distill_extras(run_dir: Path, stage: Path, published: Path) -> None:
  """The newest run's ``params/`` and the curves of all the stage's runs."""
  params = run_dir / "params"
  if params.is_dir():
    for p in params.iterdir():
      if p.is_file():
        _copy(p, published / "params" / p.name)
  from focusnav.evaluation.curves import plot_curves

  try:
    plot_curves(stage, published / "curves.png", str(published))
  except (FileNotFoundError, KeyError, ValueError) as exc:  # no scalars logged yet
    print(f"[publish] no curves for {stage}: {exc}")


def restore(folders: list[StageFolders]) -> list[Path]:
  """Copy each published checkpoint that is newer than its stage's run folder's
  into it (see the module docstring); returns the files written."""
  written = []
  for f in folders:
    src = newest_checkpoint(f, "published")
    if not _newer(src, newest_checkpoint(f, "run")):
      continue
    if stale(src, f.recipe):
      print(f"[publish] {src} learned from another pilot or recipe: not restored")
      continue
    if f.kind == "gait":
      dst = f.run / src.name
      _copy(src, dst)
      if (f.published / "metrics.jsonl").is_file():
        _copy(f.published / "metrics.jsonl", f.run / "metrics.jsonl")
    else:
      dst = f.run.joinpath(*RESTORED_RUN) / src.name
      _copy(src, dst)
    written.append(dst)
  return written


def _records(folder: Path) -> int:
  """Episode records in an evaluation folder's ``episodes.jsonl`` (0 if none)."""
  from focusnav.workflows.evaluate import RECORDS

  path = folder / RECORDS
  if not path.is_file():
    return 0
  return sum(1 for line in path.read_text().splitlines() if line.strip())


def _copy_tree(src: Path, dst: Path) -> None:
  for path in sorted(src.rglob("*")):
    if path.is_file():
      _copy(path, dst / path.relative_to(src))


def stale_records(folder: str | Path, pilot_version: int | None) -> bool:
  """Whether an evaluation folder holds records of another pilot than
  ``pilot_version`` (or of students of another pilot; records without the key are
  of version 1); never for ``pilot_version`` None (an oracle's campaign)."""
  from focusnav.evaluation.records import read_records
  from focusnav.workflows.evaluate import RECORDS

  path = Path(folder) / RECORDS
  if pilot_version is None or not path.is_file():
    return False
  return any(r.get("pilot_version", 1) != pilot_version for r in read_records(path))


def publish_evaluation(
  run: str | Path, published: str | Path, pilot_version: int | None = None
) -> bool:
  """Copy an evaluation folder (records, tables, figures, report, recorded
  roll-outs) to ``published`` when it holds more episode records than what is
  there, or when what is there is of another pilot (``stale_records``: cleared
  first, but for the evaluation folders inside it); returns whether it did."""
  from focusnav.workflows.evaluate import RECORDS

  run, published = Path(run), Path(published)
  if stale_records(published, pilot_version) and _records(run) > 0:
    for child in published.iterdir():
      if child.is_dir() and (child / RECORDS).is_file():
        continue  # another stage's evaluation (Fig. 11's), published on its own
      shutil.rmtree(child) if child.is_dir() else child.unlink()
  elif _records(run) <= _records(published):
    return False
  _copy_tree(run, published)
  return True


def restore_evaluation(
  run: str | Path, published: str | Path, pilot_version: int | None = None
) -> bool:
  """Copy a published evaluation back into the run folder when it holds more
  episode records (the evaluation then runs only the missing episodes), unless
  they are of another pilot (``stale_records``)."""
  run, published = Path(run), Path(published)
  if _records(published) <= _records(run):
    return False
  if stale_records(published, pilot_version):
    print(f"[publish] {published} holds records of another pilot: not restored")
    return False
  _copy_tree(published, run)
  return True
