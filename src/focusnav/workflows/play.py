"""``focusnav play``: roll a trained policy out and report the episode metrics."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mjlab.rl import RslRlOnPolicyRunnerCfg

from focusnav.evaluation.rollout import Track, rollout, summarize
from focusnav.io import write_json
from focusnav.progress import CountBar
from focusnav.tasks.nav.env_cfgs import NavEnvCfg
from focusnav.workflows.common import build_env, build_runner, default_device


@dataclass
class PlayConfig:
  """Roll a trained policy out and report the episode metrics."""

  env: NavEnvCfg
  """Environment config of the task (its -Play variant)."""
  agent: RslRlOnPolicyRunnerCfg
  """Runner config the checkpoint was trained with."""
  checkpoint: str = ""
  """Checkpoint written by ``focusnav train`` (required)."""
  episodes: int = 8
  """Finished episodes to collect."""
  num_envs: int = 4
  device: str | None = None
  json: str | None = None
  """Also write the metrics to this JSON file."""


def _is_student(checkpoint: str) -> bool:
  """Whether ``checkpoint`` holds a student (``save_student``'s entries, as distill
  and pretrain checkpoints do) rather than an oracle's PPO actor."""
  from focusnav.io import read_checkpoint_file
  from focusnav.models.checkpoint import FORMAT

  data = read_checkpoint_file(checkpoint)
  return isinstance(data, dict) and data.get("format") == FORMAT


def play(
  task: str, env_cfg, agent_cfg, checkpoint: str, episodes: int, device: str
) -> tuple[list[dict[str, float]], Track, object]:
  """Load ``checkpoint`` on a fresh env and roll it out: a student checkpoint
  (``focusnav distill``) as the student on a student task, with its GRU state reset
  for finished envs; an oracle checkpoint into the task's runner.

  Returns the finished episodes' metrics, env 0's track and the (open) env.
  """
  if not Path(checkpoint).is_file():  # before minutes of building the world
    raise FileNotFoundError(f"checkpoint not found: {checkpoint}")
  student = _is_student(checkpoint)
  env = build_env(env_cfg, device, agent_cfg.clip_actions)
  try:
    if student:  # written by distill or pretrain: the student, its GRU per env
      from focusnav.evaluation.policies import StudentTorchPolicy

      policy = StudentTorchPolicy(checkpoint, device)
      policy.bind(env)
    else:
      runner = build_runner(task, env, agent_cfg, None, device)
      runner.load(checkpoint, map_location=device)
      policy = runner.get_inference_policy(device)
    max_steps = int(episodes * env.unwrapped.max_episode_length) + 10
    with CountBar(episodes, "episodes") as bar:
      episodes_log, track = rollout(
        env, policy, episodes, max_steps=max_steps, progress=bar.update_to
      )
    return episodes_log, track, env
  except BaseException:
    env.close()
    raise


def run_play(task: str, cfg: PlayConfig) -> dict:
  """Play ``cfg.checkpoint`` on ``task``; returns ``{task, summary, episodes}`` (and
  writes it to ``cfg.json`` when given)."""
  if not cfg.checkpoint:
    raise ValueError("--checkpoint PATH is required")
  cfg.env.scene.num_envs = cfg.num_envs
  episodes, _, env = play(
    task,
    cfg.env,
    cfg.agent,
    cfg.checkpoint,
    cfg.episodes,
    cfg.device or default_device(),
  )
  env.close()
  result = {"task": task, "summary": summarize(episodes), "episodes": episodes}
  if cfg.json:
    write_json(result, Path(cfg.json))
  return result
