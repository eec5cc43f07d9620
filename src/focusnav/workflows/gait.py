"""``focusnav gait``: the student's GRU and head learn the teacher's gait, blind, by
DAgger in the student task without sensors (``focusnav.learning.gait``).

The run folder holds ``gait_<it>.pt`` checkpoints (written atomically; a rerun on
the same ``--out`` continues from the newest), ``metrics.jsonl`` (one line per
iteration) and, at the end, ``curves.png``. ``focusnav distill --init-gait
<out>/gait_<it>.pt`` starts a student of any method from it.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from focusnav.learning.gait import GaitCfg
from focusnav.tasks.nav.env_cfgs import NavEnvCfg
from focusnav.workflows.common import build_env, default_device

GAIT_KIND = "gait"
"""The ``kind`` of a gait checkpoint."""

METRICS = "metrics.jsonl"


@dataclass
class GaitConfig:
  """DAgger of the student's GRU and head on the pilot, without sensors."""

  env: NavEnvCfg
  """Environment config of the student task (its sensors are removed)."""
  out: str = "runs/gait"
  """Run folder: gait_<it>.pt, metrics.jsonl, curves.png."""
  teacher: str = "pilot"
  """The teacher: ``pilot`` (the privileged pilot on the locomotion prior)."""
  gait: GaitCfg = field(default_factory=GaitCfg)
  head: str = "mlp"
  """The action head after the GRU: ``mlp`` (learned from scratch) or ``prior`` (the
  locomotion prior's network driven by a latent command; ``--gait.head-lr`` 0 holds
  it fixed). A student started from this gait takes the same ``--head``."""
  prior: str = "fastsac"
  """The locomotion prior a ``prior`` head starts from (fastsac or ppo)."""
  steer: bool = False
  """A ``prior`` head adds the steering law's command on c_t to its latent command
  (``StudentModelCfg.steer``; beyond the paper). A student started from this gait
  keeps it."""
  save_interval: int = 25
  smoke: bool = False
  """2 iterations of 8 steps, 2 gradient steps each (checks the run, learns nothing)."""
  device: str | None = None


def checkpoints(out: str | Path) -> list[Path]:
  """``gait_<it>.pt`` in ``out``, oldest first."""
  found = [p for p in Path(out).glob("gait_*.pt") if p.stem.split("_")[1].isdigit()]
  return sorted(found, key=lambda p: int(p.stem.split("_")[1]))


def load_gait(path: str | Path):
  """The ``GruPolicy`` of a gait checkpoint and the checkpoint's content.

  Raises:
    FileNotFoundError, CheckpointMismatchError: No such file; not a gait checkpoint.
  """
  from focusnav.io import CheckpointMismatchError, read_checkpoint_file
  from focusnav.learning.gait import gait_policy
  from focusnav.models.checkpoint import cfg_from_dict

  path = Path(path)
  if not path.is_file():
    raise FileNotFoundError(f"no gait checkpoint at {path}")
  data = read_checkpoint_file(path)
  if not isinstance(data, dict) or data.get("kind") != GAIT_KIND:
    raise CheckpointMismatchError(
      f"{path} is not a gait checkpoint of `focusnav gait` (kind "
      f"{data.get('kind') if isinstance(data, dict) else type(data).__name__!r})"
    )
  policy = gait_policy(cfg_from_dict(data["model_cfg"]))
  policy.load_state_dict(data["learner"]["policy"])
  return policy, data


def run_gait(cfg: GaitConfig) -> Path:
  """Run (or continue) the warm start; returns the newest checkpoint.

  Raises:
    ValueError: An unknown teacher or bad sizes.
    RuntimeError: The loss became NaN (the simulator or the teacher gave NaN).
  """
  import math

  import torch

  from focusnav.io import atomic_torch_save, read_checkpoint_file, write_json
  from focusnav.learning.gait import GaitLearner, gait_input, gait_policy
  from focusnav.locomotion.teacher import (
    PILOT_TEACHER,
    PILOT_VERSION,
    PilotTeacher,
    pilot_version_of,
  )
  from focusnav.models.checkpoint import cfg_to_dict
  from focusnav.models.config import StudentModelCfg
  from focusnav.models.prior_head import NOTICE
  from focusnav.progress import CountBar
  from focusnav.tasks.nav.env_cfgs import PROPRIO_TERMS, sensorless_student_env_cfg

  if cfg.teacher != PILOT_TEACHER:
    raise ValueError(
      f"--teacher {cfg.teacher!r}: the gait warm start learns from the pilot only "
      f"(--teacher {PILOT_TEACHER}); an oracle's students start with `focusnav distill`"
    )
  if cfg.save_interval < 1:
    raise ValueError(f"--save-interval must be >= 1, got {cfg.save_interval}")
  g = cfg.gait
  if cfg.smoke:
    g.iterations, g.num_steps_per_env, g.epochs = 2, 8, 2
    cfg.save_interval = 1
    g.rollouts_per_batch = min(g.rollouts_per_batch, 2)
  out = Path(cfg.out)
  out.mkdir(parents=True, exist_ok=True)
  device = cfg.device or default_device()
  env_cfg = sensorless_student_env_cfg(cfg.env, keep_teacher=False)
  num_envs = cfg.env.scene.num_envs
  found = checkpoints(out)
  start = read_checkpoint_file(found[-1]) if found else None
  held = pilot_version_of(start) if start is not None else PILOT_VERSION
  if held != PILOT_VERSION:
    raise ValueError(
      f"{found[-1]} learned from pilot version {held}, not this pilot's "
      f"{PILOT_VERSION}: use another --out"
    )
  if start is not None:
    saved_cfg = start.get("model_cfg") or {}
    have = (
      saved_cfg.get("head", "mlp"),
      saved_cfg.get("prior", "fastsac"),
      bool(saved_cfg.get("steer", False)),
    )
    want = (cfg.head, cfg.prior if cfg.head == "prior" else have[1], cfg.steer)
    if have != want:
      raise ValueError(
        f"{found[-1]} has a {have[0]!r} head ({have[1]}, steer={have[2]}), not "
        f"{cfg.head!r} (steer={cfg.steer}): use the same --head, --prior and "
        "--steer or another --out"
      )
    if start.get("num_envs") != num_envs:
      raise ValueError(
        f"{found[-1]} was written with {start.get('num_envs')} envs, not "
        f"{num_envs}: use the same --env.scene.num-envs or another --out"
      )
  # Fresh episodes on resume (the iteration the run goes on from).
  env_cfg.seed = g.seed + (start["learner"]["iteration"] if start else 0)
  env = build_env(env_cfg, device)
  try:
    scale = None
    if cfg.head == "prior":
      from focusnav.locomotion.env_pilot import prior_action_scale

      scale = prior_action_scale(env.unwrapped, cfg.prior)
    model_cfg = StudentModelCfg(
      head=cfg.head, prior=cfg.prior, action_scale=scale, steer=cfg.steer
    )
    policy = gait_policy(model_cfg)
    learner = GaitLearner(policy, g, num_envs)
    if start is not None:
      learner.load_state_dict(start["learner"])
      print(f"[focusnav] gait: continuing {found[-1]} (iteration {learner.iteration})")
      if learner.iteration >= g.iterations:
        env.close()
        return found[-1]
  except BaseException:
    env.close()
    raise
  write_json(
    {
      "gait": asdict(g),
      "teacher": cfg.teacher,
      "num_envs": num_envs,
      "head": cfg.head,
      "prior": cfg.prior,
      "steer": cfg.steer,
    },
    out / "params.json",
  )

  def save() -> Path:
    path = out / f"gait_{learner.iteration}.pt"
    atomic_torch_save(
      {
        "kind": GAIT_KIND,
        "teacher": cfg.teacher,
        "pilot_version": PILOT_VERSION,
        "num_envs": num_envs,
        "model_cfg": cfg_to_dict(model_cfg),
        "learner": learner.state_dict(),
        **({"notice": NOTICE} if cfg.head == "prior" else {}),
      },
      path,
    )
    return path

  last = found[-1] if found else None
  try:
    teacher = PilotTeacher(env)
    obs = env.get_observations()
    lengths = torch.zeros(num_envs)
    with CountBar(g.iterations, "it", "[focusnav] gait") as bar:
      bar.update_to(learner.iteration)
      while learner.iteration < g.iterations:
        t0 = time.time()
        ended, falls = [], 0
        for _ in range(g.num_steps_per_env):
          student = obs["student"]
          proprio = torch.cat([student[k] for k in PROPRIO_TERMS], dim=-1).cpu()
          x = gait_input(proprio, student["command"].cpu(), model_cfg.d_model)
          with torch.no_grad():
            target = teacher(obs).cpu()
          issued = teacher.pilot.last_command
          executed = learner.act(x, target, None if issued is None else issued.cpu())
          teacher.executed(executed.to(device))
          obs, _, dones, extras = env.step(executed.to(device))
          dones = dones.cpu().bool()
          teacher.reset(dones)
          learner.step_done(dones)
          lengths += 1
          time_outs = extras.get("time_outs")
          for i in dones.nonzero().flatten().tolist():
            ended.append(int(lengths[i]))
            falls += int(time_outs is None or not bool(time_outs[i]))
            lengths[i] = 0
        stats = learner.update()
        if not math.isfinite(stats["loss"]):
          raise RuntimeError(
            f"gait: the loss is {stats['loss']} at iteration {learner.iteration}: "
            "NaN from the simulator or the teacher"
          )
        record = {
          "iteration": learner.iteration,
          **stats,
          "episodes": len(ended),
          "falls": falls,
          "mean_length": sum(ended) / len(ended) if ended else None,
          "env_steps_per_s": num_envs * g.num_steps_per_env / (time.time() - t0),
        }
        with open(out / METRICS, "a") as f:
          f.write(json.dumps(record) + "\n")
        bar.update_to(learner.iteration)
        if (
          learner.iteration % cfg.save_interval == 0
          or learner.iteration == g.iterations
        ):
          last = save()
  finally:
    env.close()
  from focusnav.evaluation.curves import plot_gait_curves

  plot_gait_curves(out / METRICS, out / "curves.png", f"gait warm start ({out})")
  return last
