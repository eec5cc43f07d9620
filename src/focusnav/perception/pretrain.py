"""Supervised pretraining of the student's perception (pure torch; no simulator).

The BEV encoder and the traversability decoder (eq. 6-7) learn I_t with L_t; the
waypoint predictor (eq. 8-9) learns q_k with L_p under teacher forcing and is
validated free-running. The modules are those of ``StudentPolicy``, so a checkpoint
initialises distillation by parameter name (``perception_state``); the policy head
(GRU, WGSCA, gate) is not trained here.

``sources`` keeps the points of one sensor (``lidar`` or ``depth``) or of both, for the
cross-modal ablation on the same data.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch

from focusnav.models.bev_encoder import traversability_loss
from focusnav.models.config import StudentModelCfg
from focusnav.models.policy import StudentPolicy
from focusnav.models.waypoint_predictor import waypoint_loss
from focusnav.perception.losses import TraversabilityLossCfg, traversability_objective
from focusnav.perception.metrics import (
  ade_fde,
  average_precision,
  blocked_scores,
  grid_cells,
  thin_blocked,
  waypoint_scores,
)

SOURCES = {"lidar": (0,), "depth": (1,), "both": (0, 1)}
"""Which cloud ``source`` values each ``sources`` setting keeps."""
PERCEPTION_PREFIXES = (
  "bev.",
  "traversability.",
  "patch_embed.",
  "pe.",
  "waypoint_predictor.",
)
"""``StudentPolicy`` parameters that pretraining trains (and hands on)."""


@dataclass
class PerceptionLosses:
  traversability: torch.Tensor
  """L_t (eq. 7)."""
  waypoints: torch.Tensor
  """L_p (eq. 9); 0 without a waypoint predictor."""
  total: torch.Tensor
  """lambda_1 L_t + lambda_2 L_p."""


LR_SCHEDULES = ("constant", "cosine")


def learning_rate_factor(
  schedule: str, step: int, steps: int, final: float = 0.05
) -> float:
  """Multiplier of the base rate at optimiser step ``step`` of ``steps``.

  ``constant``: 1. ``cosine``: final + (1 - final) (1 + cos(pi step / steps)) / 2,
  from 1 at step 0 to ``final`` at ``steps`` (held there after).
  """
  import math

  if schedule not in LR_SCHEDULES:
    raise ValueError(
      f"unknown lr schedule {schedule!r}; valid: {', '.join(LR_SCHEDULES)}"
    )
  if schedule == "constant":
    return 1.0
  t = min(max(step / max(steps, 1), 0.0), 1.0)
  return final + (1.0 - final) * 0.5 * (1.0 + math.cos(math.pi * t))


def select_sources(cloud: torch.Tensor, sources: str) -> torch.Tensor:
  """The cloud [B, P, 5] with points of other sensors marked invalid."""
  if sources not in SOURCES:
    raise ValueError(f"unknown sources {sources!r}; use one of {', '.join(SOURCES)}")
  keep = torch.zeros_like(cloud[..., 4], dtype=torch.bool)
  for s in SOURCES[sources]:
    keep |= cloud[..., 4].round() == s
  out = cloud.clone()
  out[..., 3] = out[..., 3] * keep
  return out


def perception_forward(
  model: StudentPolicy, batch: dict[str, torch.Tensor], teacher_forcing: bool
):
  """(traversability logits [B, H, W], WaypointPrediction or None) of a batch."""
  from focusnav.cloud_layout import unpack_cloud

  points, mask, source = unpack_cloud(batch["cloud"])
  bev, fine = model.bev.features(points, mask, source)
  logits = model.traversability(bev, fine)
  pred = None
  if model.waypoint_predictor is not None:
    tokens = model.tokens(bev)
    memory = model.waypoint_predictor.encode(tokens, model.centres, batch["proprio"])
    teacher = batch["waypoints"] if teacher_forcing else None
    pred = model.waypoint_predictor(memory, batch["command"][:, :2], teacher)
  return logits, pred


def perception_losses(
  model: StudentPolicy, batch: dict, loss: TraversabilityLossCfg | None = None
) -> PerceptionLosses:
  """L_t and L_p (teacher forcing) of a batch. ``loss`` replaces eq. 7's BCE with
  another traversability objective (``focusnav.perception.losses``), over the cells
  of ``batch["label_mask"]`` where an augmentation left one."""
  cfg = model.cfg
  logits, pred = perception_forward(model, batch, teacher_forcing=True)
  if loss is None:
    l_t = traversability_loss(logits, batch["traversability"])
  else:
    l_t = traversability_objective(
      loss, logits, batch["traversability"], batch.get("label_mask")
    )
  l_p = (
    waypoint_loss(pred, batch["waypoints"], cfg.lambda_reg)
    if pred is not None
    else l_t.new_zeros(())
  )
  return PerceptionLosses(l_t, l_p, cfg.lambda_t * l_t + cfg.lambda_p * l_p)


@torch.no_grad()
def evaluate(model: StudentPolicy, batches, observed_min_points: int = 1) -> dict:
  """Metrics over ``batches`` (free-running decode): traversability IoU / F1 /
  accuracy / precision / recall of the non-traversable class over all cells, over
  observed cells (a cell with at least ``observed_min_points`` valid points in its
  column) and over the other, unobserved ones; ADE / FDE
  [m], waypoints on traversable cells, collision-free paths; and the losses."""
  was_training = model.training
  model.eval()
  grid = model.cfg.grid
  preds, truths, seen, wp_pred, wp_true, trav = [], [], [], [], [], []
  blocked_prob = []
  l_t = l_p = 0.0
  n = 0
  for batch in batches:
    logits, pred = perception_forward(model, batch, teacher_forcing=False)
    losses = perception_losses(model, batch)
    b = len(logits)
    l_t += float(losses.traversability) * b
    l_p += float(losses.waypoints) * b
    n += b
    preds.append(logits < 0)
    blocked_prob.append(torch.sigmoid(-logits))
    truths.append(batch["traversability"] < 0.5)
    seen.append(_observed(batch["cloud"], grid, observed_min_points))
    trav.append(batch["traversability"])
    if pred is not None:
      wp_pred.append(pred.waypoints)
      wp_true.append(batch["waypoints"])
  if was_training:
    model.train()
  p, t, observed = torch.cat(preds), torch.cat(truths), torch.cat(seen)
  out = {
    "frames": n,
    "loss_traversability": l_t / max(n, 1),
    "loss_waypoints": l_p / max(n, 1),
    "traversability_all": {
      **blocked_scores(p, t),
      # Threshold-free: how well P(non-traversable) ranks the blocked cells.
      "average_precision": average_precision(torch.cat(blocked_prob), t),
    },
    "traversability_observed": blocked_scores(p, t, observed),
    # The cells no point reached: what must be inferred (occlusion, range).
    "traversability_unobserved": blocked_scores(p, t, ~observed),
  }
  # Aliasing: one-cell dots and dashes of blocked cells, apart.
  thin = thin_blocked(t)
  out["traversability_thin"] = {
    "share_of_blocked": float(thin.sum() / t.sum().clamp(min=1)),
    "recall": float((p & thin).sum() / thin.sum().clamp(min=1)),
  }
  out["traversability_without_thin"] = blocked_scores(p, t, ~thin)
  if wp_pred:
    q_hat, q = torch.cat(wp_pred), torch.cat(wp_true)
    ade, fde = ade_fde(q_hat, q)
    out["waypoints"] = {
      "ade": ade,
      "fde": fde,
      **waypoint_scores(q_hat, torch.cat(trav), grid),
    }
  return out


def _observed(cloud: torch.Tensor, grid, min_points: int) -> torch.Tensor:
  """[B, H, W] cells whose column holds at least ``min_points`` valid points."""
  h, w = grid.map_shape
  b = cloud.shape[0]
  i, j, inside = grid_cells(cloud[..., :2], grid)
  flat = torch.where((cloud[..., 3] > 0.5) & inside, i * w + j, h * w)
  counts = torch.zeros(b, h * w + 1, device=cloud.device)
  counts.scatter_add_(1, flat, torch.ones_like(flat, dtype=counts.dtype))
  return (counts[:, : h * w] >= min_points).view(b, h, w)


def perception_state(model: StudentPolicy) -> dict[str, torch.Tensor]:
  """The pretrained parameters, by ``StudentPolicy`` name."""
  return {
    k: v for k, v in model.state_dict().items() if k.startswith(PERCEPTION_PREFIXES)
  }


def load_perception(model: StudentPolicy, state: dict[str, torch.Tensor]) -> list[str]:
  """Copy pretrained perception parameters into a student (of any variant that has
  them); returns the names loaded. A parameter of another shape is an error naming it
  (another grid, width or waypoint count)."""
  own = model.state_dict()
  loaded = []
  for name, value in state.items():
    if name not in own:
      continue
    if own[name].shape != value.shape:
      raise ValueError(
        f"pretrained {name} has shape {tuple(value.shape)}, the student's is "
        f"{tuple(own[name].shape)} (another width, waypoint count or S_p size?)"
      )
    own[name] = value
    loaded.append(name)
  if not loaded:
    raise ValueError("the checkpoint holds no perception parameter of this student")
  model.load_state_dict(own)
  return loaded


def model_cfg_for(manifest: dict, method: str, **overrides) -> StudentModelCfg:
  """A student config that fits a dataset: its grid, S_p size and waypoint count."""
  from focusnav.grid import BevGridCfg

  g = manifest["grid"]
  grid = BevGridCfg(
    x_range=tuple(g["x_range"]),
    y_range=tuple(g["y_range"]),
    z_range=tuple(g["z_range"]),
    xy_resolution=g["xy_resolution"],
    z_resolution=g["z_resolution"],
  )
  layout = manifest["layout"]
  return StudentModelCfg(
    method=method,
    grid=grid,
    proprio_dim=layout["proprio_dim"],
    num_waypoints=layout["num_waypoints"],
    **overrides,
  )


def pretrained_form(path: str | Path) -> dict:
  """``StudentModelCfg`` overrides (``PERCEPTION_FORM``: the channels and the
  decoder's skip) of the perception a ``focusnav pretrain`` checkpoint holds."""
  from focusnav.models.config import PERCEPTION_FORM

  model_cfg = load_pretrained(path)[0].cfg
  return {k: getattr(model_cfg, k) for k in PERCEPTION_FORM}


def load_pretrained(path: str | Path, device: str = "cpu"):
  """(StudentPolicy with the checkpoint's weights, its pretrain config dict)."""
  from focusnav.io import CheckpointMismatchError, read_checkpoint_file
  from focusnav.models.checkpoint import load_student

  ckpt = read_checkpoint_file(path)
  if not isinstance(ckpt, dict) or "perception" not in ckpt:
    raise CheckpointMismatchError(f"{path} is not a focusnav pretrain checkpoint")
  model = load_student(path).to(device)
  model.eval()
  return model, ckpt["config"]
