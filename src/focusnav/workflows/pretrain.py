"""``focusnav pretrain``: train the student's perception on a dataset (``focusnav
dataset``) with L_t + L_p, validate free-running, checkpoint atomically, resume."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from focusnav.workflows.common import default_device


@dataclass
class PretrainConfig:
  """Perception pretraining (BEV encoder, traversability decoder, waypoint predictor)."""

  dataset: str = "runs/dataset"
  """Dataset folder (``focusnav dataset``)."""
  train_frames: int | None = None
  """Train on the training split's first this many frames only (a dataset-size
  study); None: all of them."""
  out: str = "runs/pretrain"
  """Run folder: ``checkpoint.pt``, ``metrics.json``, tensorboard events."""
  method: str = "focusnav"
  """Student variant whose modules are trained (waypoints: focusnav, wgsca_only)."""
  sources: str = "both"
  """Points kept: lidar, depth or both (the cross-modal ablation)."""
  steps: int = 2000
  """Optimiser steps in all (a resumed run continues to this count)."""
  minutes: float | None = None
  """Stop after this wall time even if ``steps`` is not reached (a CPU budget)."""
  batch_size: int = 32
  lr: float = 3e-4
  lr_schedule: str = "constant"
  """constant, or cosine: from ``lr`` down to 5 % of it at ``steps``."""
  weight_decay: float = 1e-4
  loss: str = "bce"
  """Traversability loss: bce (eq. 7), weighted_bce, focal, dice or bce_dice
  (``focusnav.perception.losses``)."""
  blocked_weight: float = 10.0
  """weighted_bce: weight of a blocked cell against a traversable one."""
  focal_gamma: float = 2.0
  focal_alpha: float = 0.75
  """focal: weight of the blocked class."""
  augment_yaw_deg: float = 0.0
  """Rotate training frames by up to this yaw, labels resampled (0: off)."""
  drop_source: float = 0.0
  """Probability that a training frame loses one sensor's points."""
  jitter_m: float = 0.0
  """Std of the noise on each training point [m]."""
  traversability_skip: bool = False
  """The traversability decoder also reads full-resolution voxel features
  (``StudentModelCfg.traversability_skip``); a student initialised from this run
  gets the same decoder."""
  vfe_channels: int = 8
  """Channels of the voxel feature encoding (``StudentModelCfg.vfe_channels``)."""
  conv3d_channels: int = 16
  """Channels after the stride-2 3D convolution (``StudentModelCfg.conv3d_channels``)."""
  bev_channels: int = 32
  """C of F_bev (``StudentModelCfg.bev_channels``). A student initialised from this
  run (``distill --init``) takes its three widths."""
  eval_every: int = 250
  """Steps between validations and checkpoints."""
  seed: int = 0
  resume: bool = False
  """Continue from ``out/checkpoint.pt``."""
  device: str | None = None


def run_pretrain(cfg: PretrainConfig) -> dict:
  """Train; returns the final validation metrics (also in ``out/metrics.json``)."""
  import torch
  from tqdm import tqdm

  from focusnav.io import (
    atomic_torch_save,
    plain_data,
    read_checkpoint_file,
    write_json,
  )
  from focusnav.models.checkpoint import FORMAT as STUDENT_FORMAT
  from focusnav.models.checkpoint import cfg_to_dict
  from focusnav.models.policy import StudentPolicy
  from focusnav.perception.augment import AugmentCfg, augment
  from focusnav.perception.dataset import load_split, read_manifest
  from focusnav.perception.losses import TraversabilityLossCfg
  from focusnav.perception.pretrain import (
    evaluate,
    learning_rate_factor,
    model_cfg_for,
    perception_losses,
    perception_state,
    select_sources,
  )

  learning_rate_factor(cfg.lr_schedule, 0, cfg.steps)  # a bad name fails first
  device = cfg.device or default_device()
  manifest = read_manifest(cfg.dataset)
  train = load_split(cfg.dataset, "train", cfg.train_frames)
  val = load_split(cfg.dataset, "val")
  model_cfg = model_cfg_for(
    manifest,
    cfg.method,
    traversability_skip=cfg.traversability_skip,
    vfe_channels=cfg.vfe_channels,
    conv3d_channels=cfg.conv3d_channels,
    bev_channels=cfg.bev_channels,
  )
  torch.manual_seed(cfg.seed)
  model = StudentPolicy(model_cfg).to(device)
  params = [p for n, p in model.named_parameters() if n in perception_state(model)]
  opt = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
  out = Path(cfg.out)
  ckpt_path = out / "checkpoint.pt"
  step = 0
  history: list[dict] = []
  if cfg.resume:
    if not ckpt_path.is_file():
      raise FileNotFoundError(f"--resume: no checkpoint at {ckpt_path}")
    ckpt = read_checkpoint_file(ckpt_path)
    if ckpt.get("config", {}).get("method") != cfg.method:
      raise ValueError(f"{ckpt_path} is a {ckpt.get('config', {}).get('method')} run")
    saved, defaults = ckpt.get("config", {}), PretrainConfig()
    for key in (
      "sources",
      "train_frames",
      "loss",
      "traversability_skip",
      "vfe_channels",
      "conv3d_channels",
      "bev_channels",
    ):
      was = saved.get(key, getattr(defaults, key))  # older runs: the default
      if was != getattr(cfg, key):
        raise ValueError(
          f"--resume: {ckpt_path} was trained with {key}={was!r}, "
          f"this run asks for {getattr(cfg, key)!r}"
        )
    model.load_state_dict(ckpt["model_state_dict"])
    opt.load_state_dict(ckpt["optimizer"])
    step, history = ckpt["step"], ckpt["history"]
  gen = torch.Generator().manual_seed(cfg.seed + step)
  loss_cfg = TraversabilityLossCfg(
    cfg.loss, cfg.blocked_weight, cfg.focal_gamma, cfg.focal_alpha
  )
  aug_cfg = AugmentCfg(cfg.augment_yaw_deg, cfg.drop_source, cfg.jitter_m)
  aug_gen = torch.Generator(device=device).manual_seed(cfg.seed + 1_000_003 + step)

  def to_device(batch):
    batch = {k: v.to(device) for k, v in batch.items()}
    batch["cloud"] = select_sources(batch["cloud"], cfg.sources)
    return batch

  def validate() -> dict:
    metrics = evaluate(model, (to_device(b) for b in val.batches(cfg.batch_size)))
    metrics["step"] = step
    history.append(metrics)
    # A student checkpoint (``load_student``, ``focusnav export``) plus the run.
    state = {
      "format": STUDENT_FORMAT,
      "method": model_cfg.method,
      "model_cfg": cfg_to_dict(model_cfg),
      "model_state_dict": model.state_dict(),
      "perception": perception_state(model),
      "optimizer": opt.state_dict(),
      "step": step,
      "history": history,
      "config": plain_data(cfg),
      "dataset": {"path": str(cfg.dataset), "layout": manifest["layout"]},
    }
    atomic_torch_save(state, ckpt_path)
    write_json(metrics, out / "metrics.json")
    return metrics

  try:
    from torch.utils.tensorboard import SummaryWriter

    writer = SummaryWriter(str(out))
  except ImportError:  # tensorboard is optional
    writer = None
  start = time.perf_counter()
  model.train()
  bar = tqdm(total=cfg.steps, initial=step, desc="[focusnav] pretrain", unit=" step")
  batches = iter(())
  while step < cfg.steps:
    if cfg.minutes is not None and time.perf_counter() - start > 60 * cfg.minutes:
      break
    batch = next(batches, None)
    if batch is None:
      batches = train.batches(cfg.batch_size, gen)
      batch = next(batches)
    batch = to_device(batch)
    if aug_cfg.active:
      batch = augment(batch, aug_cfg, model_cfg.grid, aug_gen)
    losses = perception_losses(model, batch, loss_cfg)
    for group in opt.param_groups:
      group["lr"] = cfg.lr * learning_rate_factor(cfg.lr_schedule, step, cfg.steps)
    opt.zero_grad(set_to_none=True)
    losses.total.backward()
    torch.nn.utils.clip_grad_norm_(params, 1.0)
    opt.step()
    step += 1
    bar.update(1)
    bar.set_postfix(
      L_t=f"{float(losses.traversability):.3f}", L_p=f"{float(losses.waypoints):.3f}"
    )
    if writer is not None:
      writer.add_scalar("loss/traversability", float(losses.traversability), step)
      writer.add_scalar("loss/waypoints", float(losses.waypoints), step)
      writer.add_scalar("lr", opt.param_groups[0]["lr"], step)
    if step % cfg.eval_every == 0:
      m = validate()
      if writer is not None:
        writer.add_scalar("val/iou", m["traversability_all"]["iou"], step)
        if "waypoints" in m:
          writer.add_scalar("val/ade", m["waypoints"]["ade"], step)
  bar.close()
  metrics = validate() if not history or history[-1]["step"] != step else history[-1]
  if writer is not None:
    writer.close()
  return metrics
