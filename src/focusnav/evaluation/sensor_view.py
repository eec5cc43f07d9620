"""Picture of the student's fused point cloud (paper Fig. 5b): 3D and top-down."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _box_edges(lo, hi):
  x0, y0, z0 = lo
  x1, y1, z1 = hi
  corners = np.array(
    [[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)], dtype=float
  )
  edges = []
  for i in range(8):
    for j in range(i + 1, 8):
      if np.sum(corners[i] != corners[j]) == 1:
        edges.append((corners[i], corners[j]))
  return edges


def plot_cloud(points, mask, source, grid, path: Path, title: str) -> Path:
  """Write the picture: LiDAR points red, depth points blue, robot, BEV bounds."""
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  from focusnav.cloud_layout import DEPTH, LIDAR

  pts = points[mask]
  src = source[mask]
  lid, dep = pts[src == LIDAR], pts[src == DEPTH]
  fig = plt.figure(figsize=(13, 6))
  ax3 = fig.add_subplot(1, 2, 1, projection="3d")
  ax3.scatter(*lid.T, s=1, c="tab:red", label=f"LiDAR ({len(lid)})")
  ax3.scatter(*dep.T, s=1, c="tab:blue", label=f"depth ({len(dep)})")
  lo = (grid.x_range[0], grid.y_range[0], grid.z_range[0])
  hi = (grid.x_range[1], grid.y_range[1], grid.z_range[1])
  for a, b in _box_edges(lo, hi):
    ax3.plot(*np.stack([a, b]).T, color="0.5", lw=0.8)
  # The robot: a 0.3 x 0.2 m body from the feet (about -0.75 m) to the head.
  for a, b in _box_edges((-0.15, -0.1, -0.75), (0.15, 0.1, 0.55)):
    ax3.plot(*np.stack([a, b]).T, color="k", lw=1.2)
  ax3.set_xlabel("x forward [m]")
  ax3.set_ylabel("y left [m]")
  ax3.set_zlabel("z above base [m]")
  ax3.set_box_aspect((4, 4, 2))
  ax3.legend(loc="upper left", markerscale=8)
  ax3.set_title("P_LC, robot yaw frame")

  ax = fig.add_subplot(1, 2, 2)
  ax.scatter(lid[:, 1], lid[:, 0], s=2, c="tab:red", label="LiDAR")
  ax.scatter(dep[:, 1], dep[:, 0], s=2, c="tab:blue", label="depth")
  ax.add_patch(
    plt.Rectangle(
      (grid.y_range[0], grid.x_range[0]),
      grid.y_range[1] - grid.y_range[0],
      grid.x_range[1] - grid.x_range[0],
      fill=False,
      ec="0.4",
      lw=1.0,
      label="BEV bounds",
    )
  )
  ax.add_patch(plt.Rectangle((-0.1, -0.15), 0.2, 0.3, color="k"))
  ax.annotate("", xy=(0, 0.6), xytext=(0, 0), arrowprops=dict(arrowstyle="->", lw=2))
  ax.set_xlim(grid.y_range[1] + 0.2, grid.y_range[0] - 0.2)  # left is left
  ax.set_ylim(grid.x_range[0] - 0.2, grid.x_range[1] + 0.2)
  ax.set_aspect("equal")
  ax.set_xlabel("y left [m]")
  ax.set_ylabel("x forward [m]")
  ax.legend(loc="lower right", markerscale=4)
  ax.set_title("top-down")
  fig.suptitle(title)
  fig.tight_layout()
  path.parent.mkdir(parents=True, exist_ok=True)
  fig.savefig(path, dpi=110)
  plt.close(fig)
  return path
