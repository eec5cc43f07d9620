"""The analysis figures of paper §V-B, drawn from recorded episodes only (no simulator).

Input: ``.npz`` files of ``focusnav.evaluation.recorder.RolloutRecorder``. Frames:
maps and attention are in the robot's yaw frame (x forward, y left), drawn with x up
and y to the left, as the robot sees them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from focusnav.evaluation.records import load_rollout


def _plt():
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  return plt


def _yaw_extent(grid) -> tuple[float, float, float, float]:
  """imshow extent of a yaw-frame map [x rows, y cols]: y (left) right-to-left, x up."""
  x0, x1, y0, y1 = (float(v) for v in grid)
  return (y1, y0, x0, x1)


def _save(fig, out: str | Path) -> Path:
  out = Path(out)
  out.parent.mkdir(parents=True, exist_ok=True)
  fig.tight_layout()
  fig.savefig(out, dpi=120)
  _plt().close(fig)
  return out


def load_rollouts(folder: str | Path) -> list[dict]:
  """Every recorded episode under ``folder``, sorted by file name."""
  return [load_rollout(p) for p in sorted(Path(folder).glob("*.npz"))]


def _middle_step(r: dict) -> int:
  return len(r["t"]) // 2


def plot_fig6a(r: dict, out: str | Path, step: int | None = None) -> Path:
  """Fig. 6a from a roll-out: predicted Î_t beside I_t, the cloud over both."""
  if "traversability" not in r:
    raise ValueError(f"{r['path']}: no student outputs recorded (not a student?)")
  k = _middle_step(r) if step is None else step
  plt = _plt()
  fig, axes = plt.subplots(1, 2, figsize=(7, 4.2))
  ext = _yaw_extent(r["grid"])
  panels = [("predicted P(traversable)", r["traversability"][k].astype(float))]
  if "traversability_true" in r:
    panels.append(("ground truth I_t", r["traversability_true"][k].astype(float)))
  for ax, (title, img) in zip(axes, panels, strict=False):
    ax.imshow(img, origin="lower", extent=ext, cmap="RdYlGn", vmin=0, vmax=1)
    if "cloud" in r:
      c = r["cloud"][k].astype(float)
      valid = c[:, 3] > 0.5
      ax.scatter(c[valid, 1], c[valid, 0], s=0.4, c="k", alpha=0.35)
    if "waypoints" in r:
      w = r["waypoints"][k]
      ax.plot(w[:, 1], w[:, 0], "o-", color="tab:blue", ms=3)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("y [m] (left)")
    ax.set_ylabel("x [m] (forward)")
  if len(panels) == 1:
    axes[1].axis("off")
  fig.suptitle(
    f"{r['method']} · {r['scenario']} · episode {r['episode']} · step {int(r['t'][k])}"
  )
  return _save(fig, out)


def plot_fig6b(r: dict, out: str | Path) -> Path:
  """Fig. 6b: the waypoints decoded at the episode's first step for goals ahead, left,
  right and behind (``recorder.four_goals``), over that step's predicted Î_t."""
  if "waypoints_4dir" not in r:
    raise ValueError(f"{r['path']}: no four-direction waypoints (a waypoint student?)")
  plt = _plt()
  fig, ax = plt.subplots(figsize=(4.2, 4.6))
  ax.imshow(
    r["traversability"][0].astype(float),
    origin="lower",
    extent=_yaw_extent(r["grid"]),
    cmap="RdYlGn",
    vmin=0,
    vmax=1,
  )
  for w, name in zip(
    r["waypoints_4dir"], ("ahead", "left", "right", "behind"), strict=True
  ):
    ax.plot(w[:, 1], w[:, 0], "o-", ms=3, label=name)
  ax.plot(0, 0, "k^", ms=8)
  ax.legend(fontsize=7)
  ax.set_title(f"waypoints for four goals · {r['scenario']}", fontsize=9)
  return _save(fig, out)


def _patch_image(centres: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, tuple]:
  """Patch values [P] on their regular grid of centres [P, 2] -> image [X, Y], extent."""
  xs, ys = np.unique(centres[:, 0]), np.unique(centres[:, 1])
  img = np.full((len(xs), len(ys)), np.nan)
  ix = np.searchsorted(xs, centres[:, 0])
  iy = np.searchsorted(ys, centres[:, 1])
  img[ix, iy] = values
  dx = xs[1] - xs[0] if len(xs) > 1 else 1.0
  dy = ys[1] - ys[0] if len(ys) > 1 else 1.0
  ext = (ys[-1] + dy / 2, ys[0] - dy / 2, xs[0] - dx / 2, xs[-1] + dx / 2)
  return img, ext


def plot_fig7(r: dict, out: str | Path, step: int | None = None) -> Path:
  """Fig. 7: WGSCA attention over the BEV patches for the proximal (q̂_1) and the
  distal (q̂_N) waypoint's query, with the predicted waypoints."""
  if "attention" not in r or "waypoints" not in r:
    raise ValueError(f"{r['path']}: no WGSCA attention recorded")
  k = _middle_step(r) if step is None else step
  att = r["attention"][k].astype(float)  # [N, P]
  plt = _plt()
  fig, axes = plt.subplots(1, 2, figsize=(7, 4.2))
  w = r["waypoints"][k]
  for ax, q, name in (
    (axes[0], 0, "proximal q̂_1"),
    (axes[1], len(att) - 1, "distal q̂_N"),
  ):
    img, ext = _patch_image(r["patch_centres"], att[q])
    im = ax.imshow(img, origin="lower", extent=ext, cmap="magma")
    ax.plot(w[:, 1], w[:, 0], "o-", color="cyan", ms=3)
    ax.plot(w[q, 1], w[q, 0], "*", color="white", mec="k", ms=14)
    ax.set_title(f"attention of {name}", fontsize=9)
    ax.set_xlabel("y [m] (left)")
    ax.set_ylabel("x [m] (forward)")
    fig.colorbar(im, ax=ax, fraction=0.046)
  fig.suptitle(f"{r['method']} · {r['scenario']} · step {int(r['t'][k])}")
  return _save(fig, out)


def plot_fig8(r: dict, out: str | Path) -> Path:
  """Fig. 8: the gate g and S_m along an episode, and the path coloured by the gate."""
  if "gate" not in r:
    raise ValueError(f"{r['path']}: no gate recorded (not a FocusNav student)")
  plt = _plt()
  fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(9, 3.8), width_ratios=(1.4, 1))
  t = r["t"] * 0.02
  ax0.step(t, r["gate"], where="post", label="gate g (1 = distal waypoints used)")
  ax0.plot(t, r["stability"], label="S_m (eq. 13)")
  travelled = np.concatenate(
    [[0.0], np.cumsum(np.linalg.norm(np.diff(r["robot_xyz"][:, :2], axis=0), axis=1))]
  )
  ax0b = ax0.twinx()
  ax0b.plot(t, travelled, color="0.5", ls="--", label="distance travelled")
  ax0b.set_ylabel("distance travelled [m]")
  ax0.set_xlabel("time [s]")
  ax0.set_ylim(-0.05, 1.1)
  ax0.legend(loc="lower left", fontsize=7)
  ground = np.where(r["pillars"], np.nan, r["heights"])
  ax1.imshow(ground, origin="lower", extent=tuple(r["extent"]), cmap="terrain")
  xy = r["robot_xyz"][:, :2]
  sc = ax1.scatter(
    xy[:, 0], xy[:, 1], c=r["gate"], cmap="coolwarm_r", vmin=0, vmax=1, s=6
  )
  ax1.plot(*r["goal_xy"], "*", color="gold", mec="k", ms=12)
  fig.colorbar(sc, ax=ax1, fraction=0.046, label="gate")
  ax1.set_title("path, coloured by the gate", fontsize=9)
  fig.suptitle(f"{r['method']} · {r['scenario']} · episode {r['episode']}")
  return _save(fig, out)


def truncation_map(
  rollouts: list[dict], cell: float = 0.5, half: float | None = None
) -> tuple[np.ndarray, np.ndarray, tuple]:
  """Truncation rate (fraction of steps with g = 0) per cell of tile-local position.

  Returns (rate [n, n] with NaN where never visited, visits [n, n], extent)."""
  gated = [r for r in rollouts if "gate" in r]
  if not gated:
    raise ValueError("no recorded episode has a gate (FocusNav student)")
  if half is None:
    e = gated[0]["extent"]
    half = float(e[1] - e[0]) / 2
  n = int(np.ceil(2 * half / cell))
  closed = np.zeros((n, n))
  visits = np.zeros((n, n))
  for r in gated:
    e = r["extent"]
    centre = np.array([(e[0] + e[1]) / 2, (e[2] + e[3]) / 2])
    local = r["robot_xyz"][:, :2] - centre
    ij = np.floor((local + half) / cell).astype(int)
    ok = (ij >= 0).all(1) & (ij < n).all(1)
    np.add.at(visits, (ij[ok, 1], ij[ok, 0]), 1)
    np.add.at(closed, (ij[ok, 1], ij[ok, 0]), (r["gate"][ok] < 0.5).astype(float))
  with np.errstate(invalid="ignore", divide="ignore"):
    rate = np.where(visits > 0, closed / visits, np.nan)
  return rate, visits, (-half, half, -half, half)


def plot_fig9a(rollouts: list[dict], out: str | Path, cell: float = 0.5) -> Path:
  """Fig. 9a: truncation rate of the gate as a map over the tile (tile-local x, y)."""
  rate, visits, ext = truncation_map(rollouts, cell)
  plt = _plt()
  fig, ax = plt.subplots(figsize=(4.8, 4.2))
  first = next(r for r in rollouts if "gate" in r)
  h = first["heights"]
  ax.contour(
    np.linspace(ext[0], ext[1], h.shape[1]),
    np.linspace(ext[2], ext[3], h.shape[0]),
    np.nan_to_num(h),
    levels=8,
    colors="0.6",
    linewidths=0.5,
  )
  im = ax.imshow(
    rate, origin="lower", extent=ext, cmap="viridis", vmin=0, vmax=1, alpha=0.85
  )
  fig.colorbar(im, ax=ax, fraction=0.046, label="truncation rate (g = 0)")
  ax.set_title(f"gate truncation over {int(visits.sum())} steps", fontsize=9)
  ax.set_xlabel("x [m] (tile)")
  ax.set_ylabel("y [m] (tile)")
  return _save(fig, out)


def stability_vs_gate(rollouts: list[dict]) -> dict[str, dict[str, float]]:
  """Per scenario: mean S_m of the gated (FocusNav) and of the ungated waypoint
  (WGSCA-only) students' recorded steps, the improvement in %, and the gated
  student's truncation rate."""
  out: dict[str, dict[str, float]] = {}
  for sc in sorted({r["scenario"] for r in rollouts}):
    gated = [r for r in rollouts if r["scenario"] == sc and "gate" in r]
    plain = [
      r
      for r in rollouts
      if r["scenario"] == sc and "gate" not in r and "waypoints" in r
    ]
    if not gated or not plain:
      continue
    s_g = float(np.concatenate([r["stability"] for r in gated]).mean())
    s_p = float(np.concatenate([r["stability"] for r in plain]).mean())
    trunc = float((np.concatenate([r["gate"] for r in gated]) < 0.5).mean())
    out[sc] = {
      "stability_focusnav": s_g,
      "stability_wgsca_only": s_p,
      "improvement_pct": 100.0 * (s_g - s_p) / max(s_p, 1e-9),
      "truncation_rate": trunc,
    }
  return out


def plot_fig9b(rollouts: list[dict], out: str | Path) -> Path:
  """Fig. 9b: stability improvement of FocusNav over WGSCA-only per scenario against
  FocusNav's gate truncation rate there."""
  table = stability_vs_gate(rollouts)
  if not table:
    raise ValueError(
      "Fig. 9b needs recorded episodes of a gated and of an ungated waypoint student "
      "in the same scenario"
    )
  plt = _plt()
  fig, ax = plt.subplots(figsize=(4.8, 3.8))
  for sc, v in table.items():
    ax.scatter(v["truncation_rate"], v["improvement_pct"], s=30)
    ax.annotate(sc, (v["truncation_rate"], v["improvement_pct"]), fontsize=7)
  ax.axhline(0, color="0.6", lw=0.8)
  ax.set_xlabel("gate truncation rate (g = 0)")
  ax.set_ylabel("stability improvement over WGSCA-only [%]")
  return _save(fig, out)


def plot_track(r: dict, out: str | Path) -> Path:
  """Top-down picture of a recorded episode: terrain, pillars, obstacle tracks, path."""
  from types import SimpleNamespace

  from focusnav.evaluation.topdown import plot_topdown

  obs = r["obstacles_xy"]
  track = SimpleNamespace(
    robot_xy=list(r["robot_xyz"][:, :2]),
    obstacles_xy={f"o{i}": list(obs[:, i]) for i in range(obs.shape[1])},
    start_xy=r["start_xy"],
    goal_xy=r["goal_xy"],
  )
  m = r["metrics"]
  title = (
    f"{r['method']} · {r['scenario']} · ep {r['episode']}: success {m['success']:.0f}, "
    f"traverse {100 * m['traverse_rate']:.0f} %"
  )
  out = Path(out)
  out.parent.mkdir(parents=True, exist_ok=True)
  plot_topdown(out, r["heights"], r["pillars"], tuple(r["extent"]), track, title)
  return out


def draw_all(folder: str | Path, out: str | Path) -> dict[str, list[str]]:
  """Every figure the recorded episodes under ``folder`` allow, into ``out``; returns
  figure kind -> files. Figures whose inputs are missing are left out."""
  rollouts = load_rollouts(folder)
  out = Path(out)
  made: dict[str, list[str]] = {}

  def add(kind: str, path: Path) -> None:
    made.setdefault(kind, []).append(str(path))

  for r in rollouts:
    stem = Path(r["path"]).stem
    add("tracks", plot_track(r, out / f"track_{stem}.png"))
    if "traversability" in r:
      add("fig6a", plot_fig6a(r, out / f"fig6a_{stem}.png"))
    if "waypoints_4dir" in r:
      add("fig6b", plot_fig6b(r, out / f"fig6b_{stem}.png"))
    if "attention" in r and "waypoints" in r:
      add("fig7", plot_fig7(r, out / f"fig7_{stem}.png"))
    if "gate" in r:
      add("fig8", plot_fig8(r, out / f"fig8_{stem}.png"))
  if any("gate" in r for r in rollouts):
    add("fig9a", plot_fig9a(rollouts, out / "fig9a.png"))
  if stability_vs_gate(rollouts):
    add("fig9b", plot_fig9b(rollouts, out / "fig9b.png"))
  return made
