"""``focusnav export``: a student checkpoint's inference step as ONNX, checked in
onnxruntime."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from focusnav.models.config import Method, StudentModelCfg
from focusnav.workflows.common import task_ids


@dataclass
class ExportConfig:
  """Export a student checkpoint's inference step to ONNX and check it in onnxruntime."""

  checkpoint: str
  """Student checkpoint (``focusnav.models.checkpoint.save_student``)."""
  method: Method = "focusnav"
  """Variant the checkpoint must hold: focusnav, wgsca_only, pgca or gallant."""
  model: StudentModelCfg = field(default_factory=StudentModelCfg)
  """Sizes the checkpoint must have (its method comes from ``--method``): those given
  other than their defaults are checked, the rest are the checkpoint's own (a
  distilled student carries its config, ``traversability_skip`` included)."""
  out: str | None = None
  """ONNX file to write; default: the checkpoint's path with ``.onnx``."""
  num_points: int = 4096
  """Points per cloud of the example input (the exported graph takes any P)."""
  task: str = "FocusNav-Student-Rough-Unitree-G1"
  """Task whose env the deploy metadata is read from (joints, gains, periods,
  observation layout, sensors, grid; ``focusnav.deploy.metadata``); '' to leave it
  out."""
  oracle_task: str = "FocusNav-Oracle-Rough-Unitree-G1"
  """For an oracle (``focusnav train``) checkpoint: the task it is built on and its
  metadata read from (a one-env build; the oracle always needs it)."""


def run_export(cfg: ExportConfig) -> tuple[Path, float]:
  """Write the ONNX file; returns its path and the largest onnxruntime-vs-torch
  difference of the check.

  Raises:
    FileNotFoundError, CheckpointMismatchError: the checkpoint is missing or does not
      hold a student of ``cfg.method`` with ``cfg.model``'s sizes.
  """
  from focusnav.deploy.onnx_export import check_onnx, export_onnx
  from focusnav.io import read_checkpoint_file
  from focusnav.models.checkpoint import load_student

  if not Path(cfg.checkpoint).is_file():
    raise FileNotFoundError(f"checkpoint not found: {cfg.checkpoint}")
  data = read_checkpoint_file(cfg.checkpoint)
  if isinstance(data, dict) and "actor_state_dict" in data:
    return export_oracle(cfg)
  asked = replace(cfg.model, method=cfg.method)
  policy = load_student(cfg.checkpoint, _asked_cfg(data, asked))
  meta = student_metadata(cfg.task, policy.cfg.grid) if cfg.task else None
  out = Path(cfg.out) if cfg.out else Path(cfg.checkpoint).with_suffix(".onnx")
  export_onnx(policy, out, cfg.num_points)
  diff = check_onnx(policy, out, cfg.num_points)
  if meta is not None:
    from focusnav.deploy.metadata import write_metadata

    write_metadata(out, meta)
  return out, diff


def _asked_cfg(data: dict, asked: StudentModelCfg) -> StudentModelCfg:
  """The model config to load a checkpoint (``data``, read) with: its own, with the
  sizes ``asked`` sets away from the defaults laid over it and ``asked``'s method,
  so that ``load_student`` refuses a checkpoint that differs in any of those."""
  from dataclasses import fields

  from focusnav.models.checkpoint import cfg_from_dict

  if not isinstance(data, dict) or "model_cfg" not in data:
    return asked  # not a student checkpoint: load_student says so
  default = StudentModelCfg(method=asked.method)
  given = {
    f.name: getattr(asked, f.name)
    for f in fields(asked)
    if getattr(asked, f.name) != getattr(default, f.name)
  }
  return replace(cfg_from_dict(data["model_cfg"]), **given, method=asked.method)


def student_metadata(task: str, grid):
  """The deploy metadata of ``task``'s student (a one-env build of its world);
  refuses a task whose BEV grid differs from the policy's."""
  import dataclasses

  from mjlab.envs import ManagerBasedRlEnv
  from mjlab.tasks.registry import load_env_cfg

  import focusnav.tasks  # noqa: F401  (registers the tasks, the backend switch)
  from focusnav.deploy.metadata import metadata_from_env
  from focusnav.workflows.common import choose_backend, default_device

  if task not in task_ids():
    raise ValueError(f"unknown task {task!r}; choose one of {task_ids()}")
  task = task.removesuffix("-Play")
  env_cfg = load_env_cfg(task, play=True)
  if dataclasses.asdict(env_cfg.grid) != dataclasses.asdict(grid):
    raise ValueError(
      f"task {task} uses grid {env_cfg.grid}, the checkpoint {grid}; "
      "export with the task the student was trained on"
    )
  env_cfg.scene.num_envs = 1
  env_cfg.scene.terrain.terrain_generator.num_rows = 1
  device = default_device()
  env_cfg.sim.backend = choose_backend(None, device)
  env = ManagerBasedRlEnv(env_cfg, device=device)
  try:
    env.reset()
    return metadata_from_env(env, task, "student")
  finally:
    env.close()


def export_oracle(cfg: ExportConfig) -> tuple[Path, float]:
  """An oracle checkpoint's deterministic actor (rsl_rl's ONNX wrapper: inputs
  ``obs`` = the actor group [B, D] and ``maps`` [B, 2, H, W]) with its deploy
  metadata; checked against torch on the env's observation."""
  import dataclasses

  import numpy as np
  import onnxruntime as ort
  import torch
  from mjlab.tasks.registry import load_env_cfg

  from focusnav.deploy.metadata import metadata_from_env, write_metadata
  from focusnav.learning.runner import OracleRunner
  from focusnav.tasks.nav.rl_cfg import oracle_ppo_runner_cfg
  from focusnav.workflows.common import build_env, choose_backend

  task = cfg.oracle_task
  if task not in task_ids():
    raise ValueError(f"unknown task {task!r}; choose one of {task_ids()}")
  task = task.removesuffix("-Play")
  from focusnav.learning.checkpoint import actor_history_of
  from focusnav.learning.prior_head_ppo import refuse_prior_head

  refuse_prior_head(cfg.checkpoint, "the ONNX export")
  from focusnav.tasks.nav.env_cfgs import with_observation_history

  env_cfg = with_observation_history(
    load_env_cfg(task, play=True), "actor", actor_history_of(cfg.checkpoint)
  )
  env_cfg.scene.num_envs = 1
  env_cfg.scene.terrain.terrain_generator.num_rows = 1
  env_cfg.sim.backend = choose_backend(None, "cpu")
  env = build_env(env_cfg, "cpu")
  out = Path(cfg.out) if cfg.out else Path(cfg.checkpoint).with_suffix(".onnx")
  out.parent.mkdir(parents=True, exist_ok=True)
  try:
    runner = OracleRunner(env, dataclasses.asdict(oracle_ppo_runner_cfg()), None, "cpu")
    runner.load(cfg.checkpoint, map_location="cpu")
    tmp = out.with_name(out.name + ".tmp")
    runner.export_policy_to_onnx(str(tmp.parent), tmp.name)
    obs = env.get_observations()
    with torch.inference_mode():
      ref = runner.get_inference_policy("cpu")(obs).numpy()
    session = ort.InferenceSession(str(tmp), providers=["CPUExecutionProvider"])
    feeds = {"obs": obs["actor"].numpy(), "maps": obs["maps"].numpy()}
    got = session.run(None, feeds)[0]
    write_metadata(tmp, metadata_from_env(env.unwrapped, task, "oracle"))
    tmp.replace(out)
  finally:
    env.close()
  return out, float(np.abs(got - ref).max())
