"""DAgger throughput on the student task: roll-out env-steps/s and update samples/s
(JSON), against the same env stepped with zero actions in the same process.

The roll-out step is what ``focusnav distill`` does per env step: the student and the
frozen teacher act, the env steps, the transition is stored. The update is eq. 15's
truncated-BPTT pass over the stored roll-out. The teacher's weights are its initial
ones (timing does not depend on them).
"""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass

from focusnav.bench.common import finish


@dataclass
class DistillBenchConfig:
  """DAgger roll-out and update throughput at the CPU preset's size."""

  num_envs: int = 16
  """Parallel envs (the CPU preset's)."""
  num_steps_per_env: int = 24
  """Roll-out length per iteration."""
  iterations: int = 4
  """Timed iterations (median reported), after one untimed; the update alternates
  between batched and step-by-step windows."""
  method: str = "focusnav"
  head: str = "mlp"
  """The student's action head: ``mlp`` or ``prior`` (the locomotion prior, held
  fixed, driven by a latent command: ``focusnav distill --head prior``)."""
  freeze_perception: bool = False
  """Time the update of a frozen perception instead: the roll-out's F_bev and Î_t
  kept for the update, alternating with the stored clouds encoded again (both with
  ``WINDOW_STEPS`` steps per batch)."""
  freeze_waypoints: bool = False
  """With ``freeze_perception``: time the update of a frozen token projection and
  waypoint predictor too (their outputs kept from the roll-out), alternating with
  the kept perception and a learning waypoint predictor."""
  backend: str | None = None
  """Physics backend; default mujoco-c on a CPU, warp on a GPU."""
  terrain_rows: int = 2
  device: str | None = None
  json: str | None = None
  """Write the result to this file."""


@dataclass(frozen=True)
class _Ways:
  """The two ways an update alternates between, and where their rates go."""

  labels: tuple[str, str]
  """Progress words of the first (timed as ``update``) and the second way."""
  first: str | None
  """Result key of the first way's samples/s (None: ``update_samples_per_s`` only)."""
  second: str
  """Result key of the second way's samples/s."""
  ratio: str
  """Result key of first / second."""
  window: str
  """Key of the second way's windows."""


_WAYS = {
  "waypoints": _Ways(
    ("frozen waypoints", "learning waypoints"),
    "update_frozen_waypoints_samples_per_s",
    "update_learning_waypoints_samples_per_s",
    "update_frozen_over_learning_waypoints",
    "update_learning_waypoints",
  ),
  "perception": _Ways(
    ("kept", "encoded again"),
    "update_kept_perception_samples_per_s",
    "update_encoded_again_samples_per_s",
    "update_kept_over_encoded_again",
    "update_encoded_again",
  ),
  "batching": _Ways(
    ("batched", "step by step"),
    None,
    "update_stepwise_samples_per_s",
    "update_batched_over_stepwise",
    "update_stepwise",
  ),
}


def bench_distill(cfg: DistillBenchConfig, progress=print) -> dict:
  """``{rollout_env_steps_per_s, update_samples_per_s, env_only_env_steps_per_s,
  rollout_over_env_only, bytes_per_env_step, ...}``."""
  import torch

  from focusnav.learning.distill_runner import DistillRunner
  from focusnav.learning.distillation import WINDOW_STEPS, NestedRolloutStorage
  from focusnav.tasks.nav.rl_cfg import student_distillation_cfg
  from focusnav.workflows.common import (
    build_env,
    choose_backend,
    default_device,
    student_task_cfg,
  )

  if cfg.freeze_waypoints and not cfg.freeze_perception:
    raise ValueError("--freeze-waypoints needs --freeze-perception")
  ways = (
    _WAYS["waypoints"]
    if cfg.freeze_waypoints
    else _WAYS["perception"]
    if cfg.freeze_perception
    else _WAYS["batching"]
  )
  device = cfg.device or default_device()
  backend = choose_backend(cfg.backend, device)
  if cfg.head not in ("mlp", "prior"):
    raise ValueError(f"unknown head {cfg.head!r}; use mlp or prior")
  env_cfg = student_task_cfg(cfg.num_envs, backend, cfg.terrain_rows)
  progress(
    f"[bench distill] {cfg.method} ({cfg.head} head), {cfg.num_envs} envs on "
    f"{env_cfg.sim.backend}"
  )
  env = build_env(env_cfg, device)
  try:
    overrides = {"grid": env_cfg.grid, "head": cfg.head}
    if cfg.head == "prior":
      from focusnav.locomotion.env_pilot import prior_action_scale

      overrides["action_scale"] = prior_action_scale(env.unwrapped)
    agent = student_distillation_cfg(
      cfg.method,
      num_steps_per_env=cfg.num_steps_per_env,
      model_overrides=overrides,
      freeze_perception=cfg.freeze_perception,
    )
    agent["device"] = device
    runner = DistillRunner(env, agent, None, device)
    alg = runner.alg
    if cfg.head == "prior":  # held fixed, as distill's default --head-lr 0
      from focusnav.learning.optim import regroup_optimizer

      regroup_optimizer(alg, 0.0)
    alg.teacher_loaded = True
    obs = env.get_observations().to(device)
    zeros = torch.zeros(cfg.num_envs, env.num_actions, device=device)
    rollout, update, stepwise, env_only = [], [], [], []

    def sync():
      if device.startswith("cuda"):
        torch.cuda.synchronize()

    for it in range(cfg.iterations + 1):
      # The update alternates between ``WINDOW_STEPS`` steps encoded per batch
      # (what ``distill`` runs) and step by step (the same losses), on fresh
      # roll-outs; with a frozen perception, between the kept features and the
      # clouds encoded again.
      batched = it % 2 == 1
      if cfg.freeze_waypoints:
        alg.set_freeze_waypoints(batched)
      elif cfg.freeze_perception:
        alg.cache_perception = batched
      else:
        alg.window_steps = WINDOW_STEPS if batched else 1
      t = time.perf_counter()
      with torch.inference_mode():
        for _ in range(cfg.num_steps_per_env):
          actions = alg.act(obs)
          obs, rewards, dones, extras = env.step(actions.to(env.device))
          alg.process_env_step(obs, rewards, dones, extras)
      sync()
      t_roll = time.perf_counter() - t
      t = time.perf_counter()
      alg.update()
      sync()
      t_upd = time.perf_counter() - t
      t = time.perf_counter()
      with torch.inference_mode():  # the baseline window, alternating with the others
        for _ in range(cfg.num_steps_per_env):
          env.step(zeros)
      sync()
      t_env = time.perf_counter() - t
      obs = env.get_observations().to(device)
      if it == 0:
        continue  # warm-up
      steps = cfg.num_envs * cfg.num_steps_per_env
      rollout.append(steps / t_roll)
      (update if batched else stepwise).append(steps / t_upd)
      env_only.append(steps / t_env)
      progress(
        f"[bench distill] it {it}: roll-out {rollout[-1]:.1f} env-steps/s, "
        f"update ({ways.labels[0] if batched else ways.labels[1]}) "
        f"{steps / t_upd:.1f} samples/s, env alone {env_only[-1]:.1f}"
      )
    sizes = NestedRolloutStorage.bytes_per_env_step(obs)
  finally:
    env.close()
  r, u, e = (statistics.median(x) for x in (rollout, update, env_only))
  u_step = statistics.median(stepwise) if stepwise else float("nan")
  total = sum(sizes.values())
  rates = {
    **({ways.first: round(u, 1)} if ways.first else {}),
    ways.second: round(u_step, 1),
    ways.ratio: round(u / u_step, 3),
  }
  return finish(
    {
      "method": cfg.method,
      "head": cfg.head,
      "freeze_perception": cfg.freeze_perception,
      "freeze_waypoints": cfg.freeze_waypoints,
      "num_envs": cfg.num_envs,
      "num_steps_per_env": cfg.num_steps_per_env,
      "backend": env_cfg.sim.backend,
      "device": device,
      "rollout_env_steps_per_s": round(r, 1),
      "update_samples_per_s": round(u, 1),
      **rates,
      "iteration_env_steps_per_s": round(1.0 / (1.0 / r + 1.0 / u), 1),
      "env_only_env_steps_per_s": round(e, 1),
      "rollout_over_env_only": round(r / e, 3),
      "windows": {
        "rollout": rollout,
        "update": update,
        ways.window: stepwise,
        "env_only": env_only,
      },  # fmt: skip
      "bytes_per_env_step": sizes,
      "storage_gb_at_4096x24": round(total * 4096 * 24 / 1e9, 2),
    },
    cfg.json,
  )
