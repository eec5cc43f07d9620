"""Roll a policy out in a navigation env and collect per-episode metrics and tracks."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch

from focusnav.tasks.nav.env_cfgs import GOAL
from focusnav.tasks.nav.mdp.commands import METRIC_KEYS

PERCENT = ("success", "success_collision_free", "traverse_rate")
"""Metrics reported in %."""


@dataclass
class Track:
  """What env 0 did during its first episode (world frame, metres)."""

  robot_xy: list[np.ndarray] = field(default_factory=list)
  obstacles_xy: dict[str, list[np.ndarray]] = field(default_factory=dict)
  start_xy: np.ndarray | None = None
  goal_xy: np.ndarray | None = None


def _snapshot(t: torch.Tensor) -> np.ndarray:
  """A copy: ``.numpy()`` of a CPU tensor shares memory that the env overwrites."""
  return t.detach().cpu().numpy().copy()


def env_quotas(num_episodes: int, num_envs: int) -> list[int]:
  """Episodes each env contributes: ``num_episodes`` spread as evenly as the envs
  allow (the first ones take one more)."""
  base, extra = divmod(num_episodes, num_envs)
  return [base + (e < extra) for e in range(num_envs)]


def rollout(
  env,
  policy: Callable[[object], torch.Tensor],
  num_episodes: int,
  max_steps: int = 100_000,
  progress: Callable[[int, int], None] | None = None,
  on_step: Callable[[], None] | None = None,
) -> tuple[list[dict[str, float]], Track]:
  """Step ``env`` (an ``RslRlVecEnvWrapper``) until each env finished its quota of
  the ``num_episodes`` episodes (``env_quotas``; ``on_step`` is called after every
  step: video frames, a viewer).

  Each env counts its first episodes only, as ``focusnav evaluate`` does: keeping
  the first episodes to *finish* over-samples the short ones (early falls, near
  goals), which biases success.

  Returns the counted episodes' metrics (from the goal command's episode log, which
  it empties as it goes, in the order they finished) and the track of env 0's first
  episode.
  """
  base = env.unwrapped
  term = base.command_manager.get_term(GOAL)
  obstacle_names = list(term.cfg.obstacle_names)
  quota = env_quotas(num_episodes, base.num_envs)
  counted = [0] * base.num_envs
  episodes: list[dict[str, float]] = []
  track = Track(obstacles_xy={n: [] for n in obstacle_names})
  term.cfg.record_episodes = True
  with torch.inference_mode():
    obs, _ = env.reset()
  term.episode_log.clear()  # taken step by step below
  track.start_xy = _snapshot(term.start_w[0, :2])
  track.goal_xy = _snapshot(term.goal_w[0, :2])
  recording = True
  for step in range(max_steps):
    if recording:
      track.robot_xy.append(_snapshot(term.robot.data.root_link_pos_w[0, :2]))
      for n in obstacle_names:
        track.obstacles_xy[n].append(_snapshot(base.scene[n].pos_w[0, :2]))
    with torch.inference_mode():
      obs, _, dones, _ = env.step(policy(obs))
      reset = getattr(policy, "reset", None)
      if callable(reset):  # a recurrent policy (the student) forgets finished envs
        reset(dones)
    if on_step is not None:
      on_step()
    if recording and bool(dones[0]):
      recording = False
    for record in term.episode_log:
      e = int(record["env"])
      if counted[e] < quota[e]:
        counted[e] += 1
        episodes.append(record)
    term.episode_log.clear()
    if progress is not None:
      progress(len(episodes), num_episodes)
    if len(episodes) >= num_episodes:
      break
    del step
  return episodes, track


def summarize(episodes: list[dict[str, float]]) -> dict[str, dict[str, float]]:
  """Mean and std of each metric over episodes (success and traverse in %)."""
  out: dict[str, dict[str, float]] = {}
  for key in METRIC_KEYS:
    vals = np.array([e[key] for e in episodes], dtype=float)
    scale = 100.0 if key in PERCENT else 1.0
    if len(vals) == 0:
      out[key] = {"mean": float("nan"), "std": float("nan"), "n": 0}
    else:
      out[key] = {
        "mean": float(vals.mean() * scale),
        "std": float(vals.std() * scale),
        "n": len(vals),
      }
  return out


def format_table(rows: dict[str, dict[str, dict[str, float]]]) -> str:
  """Plain-text table: one row per scenario, mean +- std of each metric."""
  head = [
    "scenario",
    "success %",
    "collision-free %",
    "traverse %",
    "collision %/s",
    "stability",
    "episodes",
  ]
  first = max([len(head[0]), *(len(name) for name in rows)])
  widths = [first] + [14] * (len(head) - 1)
  lines = [" | ".join(f"{h:>{w}}" for h, w in zip(head, widths, strict=True))]
  for name, s in rows.items():
    cells = (
      [name]
      + [f"{s[k]['mean']:.2f}+-{s[k]['std']:.2f}" for k in METRIC_KEYS]
      + [str(s["success"]["n"])]
    )
    lines.append(" | ".join(f"{c:>{w}}" for c, w in zip(cells, widths, strict=True)))
  return "\n".join(lines)
