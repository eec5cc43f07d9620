"""``focusnav reward-audit TASK``: each reward term's return per episode for scripted
behaviours on the same episodes (``focusnav.learning.reward_audit``).

Every behaviour runs in a fresh build of the task's training env with the same seed,
so its B envs start the same first episodes; only those are scored. Behaviours:

- ``pilot``: the privileged pilot (planner + locomotion prior);
- ``pilot-late``: the pilot held to 0.3 m/s, so that it arrives late or not at all;
- ``stand``: the prior standing still (command zero);
- ``away``: the prior walking straight away from the goal;
- ``fall@N``: the scripted fall at step N (held still before).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

BEHAVIOURS = ("pilot", "pilot-late", "stand", "away", "fall@50")
LATE_SPEED = 0.3
"""The late pilot's top speed [m/s]: under the 0.4-0.6 m/s the budgets are set at."""


@dataclass
class RewardAuditConfig:
  """Per-term returns of scripted behaviours on one task's first episodes."""

  task: str = "FocusNav-Oracle-Flat-Unitree-G1"
  """A task with the navigation reward (its training config: noise and pushes on)."""
  behaviours: tuple[str, ...] = BEHAVIOURS
  num_envs: int = 24
  """Envs, each scored on its first episode: the episodes per behaviour."""
  seed: int = 0
  max_steps: int | None = None
  """Stop after this many steps (None: when every env's first episode has ended);
  unfinished episodes are not scored."""
  backend: str | None = None
  """Physics backend; default mujoco-c on a CPU, warp on a GPU."""
  num_rows: int = 2
  """Terrain rows."""
  goal_distance: tuple[float, float] | None = None
  """Draw goals this far from the start [m] (None: the task's range); short goals
  make short episodes (the ordering test)."""
  out: str = "runs/reward_audit"
  """Folder for ``audit.json`` and ``audit.md``."""
  device: str | None = None


def behaviour_policy(name: str):
  """The policy a behaviour name stands for (module docstring).

  Raises:
    ValueError: An unknown behaviour.
  """
  from focusnav.evaluation.policies import FallAtStep
  from focusnav.locomotion.env_pilot import AwayPolicy, LocoCommandPolicy, PilotPolicy
  from focusnav.locomotion.pilot import PilotCfg

  if name == "pilot":
    return PilotPolicy()
  if name == "pilot-late":
    return PilotPolicy(PilotCfg(min_speed=LATE_SPEED, max_speed=LATE_SPEED))
  if name == "stand":
    return LocoCommandPolicy((0.0, 0.0, 0.0))
  if name == "away":
    return AwayPolicy()
  if name.startswith("fall@") and name[5:].isdigit():
    return FallAtStep(int(name[5:]))
  raise ValueError(
    f"unknown behaviour {name!r}; valid: pilot, pilot-late, stand, away, fall@N"
  )


def audit_behaviour(cfg: RewardAuditConfig, name: str, device: str) -> tuple:
  """(``RewardLedger.summary``, the reward terms) of behaviour ``name``."""
  import torch

  from focusnav.learning.reward_audit import RewardLedger
  from focusnav.progress import CountBar
  from focusnav.workflows.common import build_env, choose_backend, sized_task_cfg

  policy = behaviour_policy(name)
  env_cfg = sized_task_cfg(
    cfg.task, cfg.num_envs, choose_backend(cfg.backend, device), cfg.num_rows
  )
  env_cfg.seed = cfg.seed
  if cfg.goal_distance is not None:
    env_cfg.commands["goal"].distance_range = tuple(cfg.goal_distance)
  env = build_env(env_cfg, device)
  try:
    base = env.unwrapped
    manager = base.reward_manager
    terms = list(manager.active_terms)
    ledger = RewardLedger(terms, cfg.num_envs)
    policy.bind(env)
    obs = env.get_observations()
    limit = cfg.max_steps or int(base.max_episode_length) + 1
    with CountBar(cfg.num_envs, "episodes", f"[reward-audit] {name}") as bar:
      for _ in range(limit):
        with torch.no_grad():
          actions = policy.act(obs)
        obs, _, dones, extras = env.step(actions.to(env.device))
        ledger.add(manager._step_reward, base.step_dt, dones, extras.get("time_outs"))
        policy.reset(dones)
        bar.update_to(len(ledger.rows))
        if ledger.done:
          break
  finally:
    env.close()
  return ledger.summary(), terms


def run_reward_audit(cfg: RewardAuditConfig) -> dict:
  """Audit every behaviour; writes ``audit.json`` and ``audit.md`` in ``cfg.out``
  and returns the JSON's content."""
  from focusnav.io import write_json
  from focusnav.learning.reward_audit import audit_table
  from focusnav.workflows.common import default_device

  if cfg.num_envs < 1:
    raise ValueError(f"--num-envs must be >= 1, got {cfg.num_envs}")
  if (
    cfg.goal_distance is not None
    and not 0 < cfg.goal_distance[0] <= cfg.goal_distance[1]
  ):
    raise ValueError(
      f"--goal-distance must be 0 < near <= far, got {cfg.goal_distance}"
    )
  for name in cfg.behaviours:
    behaviour_policy(name)  # an unknown one fails before any env is built
  device = cfg.device or default_device()
  results, terms = {}, []
  for name in cfg.behaviours:
    results[name], terms = audit_behaviour(cfg, name, device)
  out = Path(cfg.out)
  out.mkdir(parents=True, exist_ok=True)
  data = {
    "task": cfg.task,
    "seed": cfg.seed,
    "num_envs": cfg.num_envs,
    "goal_distance": cfg.goal_distance,
    "terms": terms,
    "behaviours": results,
  }
  write_json(data, out / "audit.json")
  (out / "audit.md").write_text(audit_table(results, terms) + "\n")
  return data
