"""Per-step records of chosen envs during an evaluation, saved one file per episode.

What the analysis figures (paper Fig. 6-9, top-down tracks) need, so they can be drawn
from files alone (``focusnav.evaluation.analysis``). Each file is a compressed ``.npz``:

  scenario, method, checkpoint, seed, episode (scalars, as 0-d arrays)
  metrics_json       the episode's record (JSON text)
  t                  [T] step index in the episode
  robot_xyz          [T, 3] base position, world frame [m]
  robot_yaw          [T] base yaw, world frame [rad]
  stability          [T] S_m (eq. 13)
  obstacles_xy       [T, M, 2] moving obstacles, world frame [m]
  start_xy, goal_xy  [2] world frame [m]
  heights, pillars   [n, n] ground height [m] / pillar mask of the episode's tile
  extent             [4] x0, x1, y0, y1 of those maps [m]
  students only:
  traversability     [T, H_t, W_t] float16 sigmoid of Î_t (yaw frame grid)
  waypoints          [T, N, 2] q̂_k, yaw frame [m] (focusnav, wgsca_only)
  attention          [T, Q, P] float16 attention over the BEV patches (WGSCA, PGCA)
  patch_centres      [P, 2] centres of the BEV patches, yaw frame [m]
  gate               [T] g (focusnav)
  cloud              [T, points, 5] float16 P_LC as observed (``with_cloud``)
  traversability_true [T, H_t, W_t] uint8 I_t (1 = traversable)
  waypoints_4dir     [4, N, 2] q̂_k decoded at the first step for goals ahead, left,
                     right and behind (``four_goals``; Fig. 6b)
  grid               [6] x0, x1, y0, y1 of the BEV grid and of the map [m] (x0 x1 y0 y1)
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import torch

from focusnav.stability import stability_metric
from focusnav.tasks.nav.env_cfgs import GOAL


def _np(t: torch.Tensor) -> np.ndarray:
  return t.detach().cpu().numpy().copy()


class RolloutRecorder:
  """Records envs ``env_ids`` for their first ``episodes`` counted episodes each.

  Args:
    out: Folder of the ``.npz`` files.
    tags: ``scenario``, ``method``, ``checkpoint``, ``seed`` of this run.
    env_ids: Envs to record.
    episodes: Counted episodes recorded per env.
    with_cloud: Also store the observed cloud (about 40 kB per step).
  """

  def __init__(
    self,
    out: str | Path,
    tags: dict,
    env_ids: tuple[int, ...] = (0,),
    episodes: int = 1,
    with_cloud: bool = True,
  ) -> None:
    self.out = Path(out)
    self.tags = tags
    self.env_ids = tuple(env_ids)
    self.episodes = episodes
    self.with_cloud = with_cloud
    self._count = {e: 0 for e in self.env_ids}
    self._buf: dict[int, dict] = {}
    self.written: list[Path] = []

  def recording(self, running: list[dict | None]) -> tuple[int, ...]:
    """The envs whose step ``step`` records now (``running``: each env's running
    episode info, None for an env with no counted episode)."""
    return tuple(
      e
      for e in self.env_ids
      if e < len(running) and running[e] is not None and self._count[e] < self.episodes
    )

  def step(self, env, policy, running: list[dict | None], obs) -> None:
    """Before ``env.step``: the state s_t and the policy's output for obs_t."""
    from focusnav.evaluation.topdown import tile_heightmap

    base = env.unwrapped
    term = base.command_manager.get_term(GOAL)
    data = term.robot.data
    for e in self.env_ids:
      info = running[e] if e < len(running) else None
      if info is None or self._count[e] >= self.episodes:
        self._buf.pop(e, None)
        continue
      buf = self._buf.get(e)
      if buf is None or buf["episode"] != info["episode"]:
        heights, pillars, extent = tile_heightmap(base, e, term.cfg.tile_half)
        buf = self._buf[e] = {
          "episode": info["episode"],
          "start_xy": np.asarray(info["start_xy"]),
          "goal_xy": np.asarray(info["goal_xy"]),
          "heights": heights,
          "pillars": pillars,
          "extent": np.asarray(extent),
          "steps": [],
        }
      q = data.root_link_quat_w[e]
      yaw = math.atan2(
        2 * float(q[0] * q[3] + q[1] * q[2]), 1 - 2 * float(q[2] ** 2 + q[3] ** 2)
      )
      s_m = stability_metric(  # with the constants the episode metric uses
        data.projected_gravity_b[e : e + 1],
        data.root_link_ang_vel_b[e : e + 1],
        *(term.cfg.stability_k or ()),
      )
      row = {
        "t": int(base.episode_length_buf[e]),
        "robot_xyz": _np(data.root_link_pos_w[e]),
        "robot_yaw": yaw,
        "stability": float(s_m[0]),
        "obstacles_xy": np.stack(
          [_np(base.scene[n].pos_w[e, :2]) for n in term.cfg.obstacle_names]
        )
        if term.cfg.obstacle_names
        else np.zeros((0, 2)),
      }
      out = getattr(policy, "last_output", None)
      if out is not None:
        row["traversability"] = _np(torch.sigmoid(out.traversability_logits[e])).astype(
          np.float16
        )
        if out.waypoints is not None:
          row["waypoints"] = _np(out.waypoints.waypoints[e])
        if out.attention is not None:
          row["attention"] = _np(out.attention[e]).astype(np.float16)
        if out.gate is not None:
          row["gate"] = float(out.gate[e])
        if self.with_cloud:
          row["cloud"] = _np(obs["student"]["cloud"][e]).astype(np.float16)
        if "ground_truth" in obs.keys():
          truth = obs["ground_truth"]["traversability"][e]
          row["traversability_true"] = _np(truth).astype(np.uint8)
        if "student" not in buf:
          buf["student"] = policy.policy
          if out.waypoints is not None:
            buf["waypoints_4dir"] = _four_directions(policy.policy, obs, e)
      buf["steps"].append(row)

  def finish(self, env_id: int, record: dict) -> Path | None:
    """An episode of ``env_id`` ended with ``record``: write its file if recorded."""
    buf = self._buf.get(env_id)
    if buf is None or buf["episode"] != record["episode"] or not buf["steps"]:
      return None
    self._count[env_id] += 1
    self._buf.pop(env_id)
    steps = buf.pop("steps")
    arrays = {
      k: np.stack([np.asarray(s[k]) for s in steps])
      for k in steps[0]
      if all(k in s for s in steps)
    }
    student = buf.pop("student", None)
    if student is not None:
      g = student.cfg.grid
      arrays["patch_centres"] = _np(student.centres)
      arrays["grid"] = np.asarray([*g.x_range, *g.y_range], dtype=np.float32)
    meta = {k: np.asarray(v) for k, v in self.tags.items()}
    name = (
      f"{self.tags['method']}_{self.tags['checkpoint']}_{self.tags['scenario']}"
      f"_s{self.tags['seed']}_e{record['episode']:04d}.npz"
    )
    self.out.mkdir(parents=True, exist_ok=True)
    path = self.out / name
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(
      tmp,
      **meta,
      **{k: v for k, v in buf.items() if k != "episode"},
      **arrays,
      episode=np.asarray(record["episode"]),
      metrics_json=np.asarray(json.dumps(record)),
    )
    tmp.replace(path)
    self.written.append(path)
    return path


def four_goals(grid) -> list[tuple[float, float]]:
  """Goals ahead, left, right and behind (yaw frame [m]) inside the BEV grid, for
  Fig. 6b: three quarters of the way to the grid's edge (left and right at half the
  forward reach)."""
  x0, x1 = grid.x_range
  y0, y1 = grid.y_range
  return [
    (0.75 * x1, 0.0),
    (0.5 * x1, 0.75 * y1),
    (0.5 * x1, 0.75 * y0),
    (0.75 * x0, 0.0),
  ]


@torch.no_grad()
def _four_directions(student, obs, e: int) -> np.ndarray:
  """[4, N, 2] waypoints the student decodes from env ``e``'s observation for the goals
  of ``four_goals`` (free-running, zero GRU state)."""
  from focusnav.models.policy import StudentInput
  from focusnav.tasks.nav.env_cfgs import PROPRIO_TERMS

  group = obs["student"]
  one = {k: group[k][e : e + 1].expand(4, *group[k].shape[1:]) for k in group.keys()}
  inp = StudentInput.from_observation(one, PROPRIO_TERMS)
  goals = torch.tensor(four_goals(student.cfg.grid), device=inp.command.device)
  command = inp.command.clone()
  command[:, :2] = goals
  command[:, 2] = torch.atan2(goals[:, 1], goals[:, 0])
  inp.command = command
  out = student(inp, None)
  return _np(out.waypoints.waypoints)
