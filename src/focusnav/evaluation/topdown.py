"""Top-down picture of one env tile: terrain heights, pillars, obstacle tracks, path."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from focusnav.geom_groups import PILLAR_GROUP, TERRAIN_GROUP  # noqa: E402


def tile_heightmap(
  env, env_id: int, half: float, resolution: float = 0.1
) -> tuple[np.ndarray, np.ndarray, tuple[float, float, float, float]]:
  """Heights [n, n] and pillar mask [n, n] of the tile around env ``env_id``'s origin.

  Returns (heights, pillars, extent=(x0, x1, y0, y1)); row index is y, column x.
  """
  from focusnav.sensors.raycast import BatchRaycaster

  center = env.scene.env_origins[env_id, :2]
  n = int(round(2 * half / resolution))
  c = (torch.arange(n, device=env.device) + 0.5) * resolution - half
  gy, gx = torch.meshgrid(c, c, indexing="ij")
  caster = BatchRaycaster(
    env.sim, n * n, (TERRAIN_GROUP, PILLAR_GROUP), max_distance=50.0
  )
  xy = center + torch.stack([gx.flatten(), gy.flatten()], dim=-1)
  ids = torch.tensor([env_id], device=env.device)
  dist, geomid = caster.cast_down(ids, xy.unsqueeze(0), torch.full((1, 1), 20.0))
  dist, geomid = dist[0], geomid[0]
  heights = torch.where(dist >= 0, 20.0 - dist, torch.full_like(dist, float("nan")))
  groups = torch.as_tensor(env.sim.mj_model.geom_group, device=env.device)
  pillars = (geomid >= 0) & (groups[geomid.clamp(min=0)] == PILLAR_GROUP)
  cx, cy = float(center[0]), float(center[1])
  extent = (cx - half, cx + half, cy - half, cy + half)
  return (
    heights.view(n, n).cpu().numpy(),
    pillars.view(n, n).cpu().numpy(),
    extent,
  )


def plot_topdown(
  path: str | Path,
  heights: np.ndarray,
  pillars: np.ndarray,
  extent,
  track,
  title: str,
  success_radius: float = 0.3,
) -> None:
  """Write a PNG: heights (colour), pillars (black), obstacle tracks, goal and path."""
  fig, ax = plt.subplots(figsize=(6, 6), dpi=110)
  ground = np.where(pillars, np.nan, heights)
  im = ax.imshow(ground, origin="lower", extent=extent, cmap="terrain")
  ax.contourf(
    np.linspace(extent[0], extent[1], pillars.shape[1]),
    np.linspace(extent[2], extent[3], pillars.shape[0]),
    pillars.astype(float),
    levels=[0.5, 1.5],
    colors=["#222222"],
  )
  fig.colorbar(im, ax=ax, fraction=0.046, label="ground height [m]")
  for i, xy in enumerate(track.obstacles_xy.values()):
    if not xy:
      continue
    xy = np.asarray(xy)
    ax.plot(
      xy[:, 0],
      xy[:, 1],
      "-",
      color="tab:red",
      alpha=0.6,
      lw=1.5,
      label="moving obstacles" if i == 0 else None,
    )
    ax.plot(xy[-1, 0], xy[-1, 1], "o", color="tab:red", ms=6)
  if track.robot_xy:
    xy = np.asarray(track.robot_xy)
    ax.plot(xy[:, 0], xy[:, 1], "-", color="tab:blue", lw=2, label="robot path")
  if track.start_xy is not None:
    ax.plot(*track.start_xy, "s", color="tab:blue", ms=8, label="start")
  if track.goal_xy is not None:
    ax.plot(*track.goal_xy, "*", color="gold", mec="k", ms=16, label="goal")
    ax.add_patch(plt.Circle(track.goal_xy, success_radius, fill=False, color="k"))
  ax.set_xlim(extent[0], extent[1])
  ax.set_ylim(extent[2], extent[3])
  ax.set_xlabel("x [m]")
  ax.set_ylabel("y [m]")
  ax.set_title(title)
  ax.legend(loc="upper right", fontsize=7)
  fig.tight_layout()
  fig.savefig(path)
  plt.close(fig)
