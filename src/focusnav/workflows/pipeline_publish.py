"""Publishing the pipeline's outputs: each student's newest checkpoint and the
evaluation folders copied to the preset's ``publish`` folders
(``focusnav.workflows.publish``)."""

from __future__ import annotations

from pathlib import Path

from focusnav.workflows.pipeline_presets import PipelinePreset

FIG11 = "fig11"
"""The Fig. 11 stage's folder name."""


def _published_policies(
  policies: dict[str, list[str]],
  folders: list,
  methods: tuple[str, ...],
  seeds: tuple[int, ...],
) -> dict[str, list[str]]:
  """Each student's published checkpoint in place of its run folder's (published
  first, so it is the same file); the teacher's row as it is."""
  from focusnav.workflows import publish

  publish.publish(folders)
  by_stage = {
    (f.published.parent.name, f.published.name): f
    for f in folders
    if f.kind == "distill"
  }
  out = dict(policies)
  for m in methods:
    paths = []
    for k, path in zip(seeds, policies[m], strict=True):
      published = by_stage[(m, f"seed{k}")].published / Path(path).name
      if not published.is_file():
        raise FileNotFoundError(f"{path} was not published to {published}")
      paths.append(str(published))
    out[m] = paths
  return out


def _evaluation_folders(p: PipelinePreset, out: Path) -> list[tuple[Path, Path]]:
  """(run folder, published folder) of the evaluation and the Fig. 11 stage."""
  assert p.publish_evaluation is not None
  pairs = [(out / "evaluate", Path(p.publish_evaluation))]
  if p.fig11_episodes > 0:
    pairs.append((out / FIG11, Path(p.publish_evaluation) / FIG11))
  return pairs


def _publish_evaluations(p: PipelinePreset, out: Path) -> list[Path]:
  """Publish the evaluation folders that hold more records than their published
  copies; returns the published folders written."""
  from focusnav.workflows import publish

  return [
    published
    for run, published in _evaluation_folders(p, out)
    if publish.publish_evaluation(run, published, campaign_pilot_version(p))
  ]


def campaign_pilot_version(p: PipelinePreset) -> int | None:
  """The pilot version of a campaign whose teacher is the pilot (None: an
  oracle's)."""
  from focusnav.locomotion.teacher import PILOT_TEACHER, PILOT_VERSION

  return PILOT_VERSION if p.teacher == PILOT_TEACHER else None
