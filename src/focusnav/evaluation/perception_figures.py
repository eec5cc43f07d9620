"""Pictures of a pretrained perception (paper Fig. 6): Î_t beside I_t with the cloud
over it, and the waypoints decoded for goals in four directions around the robot."""

from __future__ import annotations

from pathlib import Path

import torch


def _extent(grid):
  """imshow extent with y (left) on the horizontal axis, x (forward) up."""
  return (grid.y_range[1], grid.y_range[0], grid.x_range[0], grid.x_range[1])


@torch.no_grad()
def plot_traversability(model, batch: dict, path: Path) -> Path:
  """Fig. 6a: per frame (columns), predicted Î_t over the truth I_t, cloud overlaid."""
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  from focusnav.perception.pretrain import perception_forward

  logits, pred = perception_forward(model, batch, teacher_forcing=False)
  prob = torch.sigmoid(logits).cpu()
  truth = batch["traversability"].cpu()
  cloud = batch["cloud"].cpu()
  grid = model.cfg.grid
  n = len(prob)
  fig, axes = plt.subplots(2, n, figsize=(3.2 * n, 7.5), squeeze=False)
  for k in range(n):
    ok = cloud[k, :, 3] > 0.5
    pts = cloud[k, ok]
    for row, (img, title) in enumerate(((prob[k], "predicted Î_t"), (truth[k], "I_t"))):
      ax = axes[row, k]
      ax.imshow(
        img, origin="lower", extent=_extent(grid), cmap="RdYlGn", vmin=0, vmax=1
      )
      ax.scatter(pts[:, 1], pts[:, 0], s=0.3, c="k", alpha=0.3)
      if pred is not None:
        q = pred.waypoints[k].cpu() if row == 0 else batch["waypoints"][k].cpu()
        ax.plot(q[:, 1], q[:, 0], "o-", color="tab:blue", ms=3)
      ax.plot(0, 0, "^", color="tab:purple", ms=8)
      ax.set_title(f"frame {k}: {title}", fontsize=9)
      ax.set_xlabel("y [m]")
      ax.set_ylabel("x [m]")
  fig.suptitle("Traversability (green: traversable), cloud in black, waypoints in blue")
  fig.tight_layout()
  path.parent.mkdir(parents=True, exist_ok=True)
  fig.savefig(path, dpi=110)
  plt.close(fig)
  return path


@torch.no_grad()
def plot_waypoint_directions(
  model, batch: dict, path: Path, distance: float = 3.0
) -> Path:
  """Fig. 6b: the first frame's predicted Î_t with the waypoints decoded for goals
  ``distance`` m ahead, left, right and behind."""
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  from focusnav.perception.pretrain import perception_forward

  goals = torch.tensor(
    [[distance, 0.0], [0.0, distance], [0.0, -distance], [-0.9, 0.0]],
    device=batch["cloud"].device,
  )
  one = {k: v[:1].expand(len(goals), *v.shape[1:]).clone() for k, v in batch.items()}
  one["command"][:, :2] = goals
  logits, pred = perception_forward(model, one, teacher_forcing=False)
  grid = model.cfg.grid
  fig, ax = plt.subplots(figsize=(5, 6))
  ax.imshow(
    torch.sigmoid(logits[0]).cpu(),
    origin="lower",
    extent=_extent(grid),
    cmap="RdYlGn",
    vmin=0,
    vmax=1,
  )
  if pred is not None:
    for k, c in enumerate(("tab:blue", "tab:orange", "tab:red", "tab:purple")):
      q = pred.waypoints[k].cpu()
      g = goals[k].cpu()
      ax.plot(
        q[:, 1], q[:, 0], "o-", color=c, ms=4, label=f"goal ({g[0]:.1f}, {g[1]:.1f})"
      )
      ax.plot(g[1], g[0], "*", color=c, ms=12)
  ax.plot(0, 0, "^", color="k", ms=9)
  ax.set_xlim(grid.y_range[1], grid.y_range[0])
  ax.set_ylim(grid.x_range[0], grid.x_range[1])
  ax.set_xlabel("y [m]")
  ax.set_ylabel("x [m]")
  ax.legend(fontsize=7, loc="lower left")
  ax.set_title("Waypoints for four goals (free-running decode)")
  fig.tight_layout()
  path.parent.mkdir(parents=True, exist_ok=True)
  fig.savefig(path, dpi=110)
  plt.close(fig)
  return path


def plot_history(runs: dict[str, list[dict]], path: Path) -> Path:
  """Validation curves of pretraining runs (name -> the checkpoint's ``history``):
  non-traversable IoU, ADE and the two losses against the step."""
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  panels = (
    ("non-traversable IoU (all cells)", lambda h: h["traversability_all"]["iou"]),
    (
      "ADE [m] (free-running)",
      lambda h: h.get("waypoints", {}).get("ade", float("nan")),
    ),
    ("L_t (val)", lambda h: h["loss_traversability"]),
    ("L_p (val, teacher-forced)", lambda h: h["loss_waypoints"]),
  )
  fig, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 3.4))
  for ax, (title, get) in zip(axes, panels, strict=True):
    for name, history in runs.items():
      ax.plot([h["step"] for h in history], [get(h) for h in history], "o-", label=name)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("step")
    ax.grid(alpha=0.3)
  axes[0].legend()
  fig.tight_layout()
  path.parent.mkdir(parents=True, exist_ok=True)
  fig.savefig(path, dpi=110)
  plt.close(fig)
  return path
