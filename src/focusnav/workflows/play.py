"""``focusnav play``: roll a trained policy out and report the episode metrics."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from mjlab.rl import RslRlOnPolicyRunnerCfg

from focusnav.evaluation.rollout import Track, rollout, summarize
from focusnav.io import write_json
from focusnav.progress import CountBar
from focusnav.tasks.nav.env_cfgs import GOAL, NavEnvCfg
from focusnav.workflows.common import build_env, default_device, runner_class


@dataclass
class PlayConfig:
  """Roll a trained policy out and report the episode metrics."""

  env: NavEnvCfg
  """Environment config of the task (its -Play variant)."""
  agent: RslRlOnPolicyRunnerCfg
  """Runner config the checkpoint was trained with."""
  checkpoint: str = ""
  """Checkpoint written by ``focusnav train`` or ``focusnav distill``."""
  policy: str | None = None
  """Instead of ``--checkpoint``: ``pilot`` (the privileged pilot on the locomotion
  prior), ``loco:VX,VY,WZ`` (the prior with a constant command), ``scripted:...``,
  or any path ``focusnav evaluate --policy`` takes."""
  video: str | None = None
  """Write an MP4 of env 0 (offscreen, a camera following the robot, the goal in
  green)."""
  video_size: tuple[int, int] = (240, 320)
  """(height, width) of the video [px]."""
  viewer: bool = False
  """Show env 0 in MuJoCo's passive viewer (needs a display)."""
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


class EnvZeroView:
  """A host ``MjData`` mirroring env 0 of an mjlab env (joints, mocap obstacles),
  for the offscreen video and the passive viewer."""

  def __init__(self, base_env) -> None:
    import mujoco

    self.env = base_env
    self.model = base_env.sim.mj_model
    self.data = mujoco.MjData(self.model)
    self.base_body = self.env.scene["robot"].indexing.root_body_id

  def sync(self) -> None:
    import mujoco

    d = self.env.sim.data
    self.data.qpos[:] = d.qpos[0].cpu().numpy()
    self.data.qvel[:] = d.qvel[0].cpu().numpy()
    if self.model.nmocap:
      self.data.mocap_pos[:] = d.mocap_pos[0].cpu().numpy()
      self.data.mocap_quat[:] = d.mocap_quat[0].cpu().numpy()
    mujoco.mj_forward(self.model, self.data)


def _policy_for(spec: str, task: str, env, agent_cfg, device: str):
  """The policy a ``--policy`` spec or a ``--checkpoint`` names, bound to ``env``."""
  if Path(spec).is_file() and not _is_student(spec):
    from focusnav.io import read_checkpoint_file

    data = read_checkpoint_file(spec)
    if isinstance(data, dict) and "actor_state_dict" in data:
      from dataclasses import asdict

      from focusnav.learning.prior_head_ppo import agent_as_saved, saved_head

      # A prior-head oracle (--head prior) rebuilds its actor from the checkpoint.
      agent = agent_as_saved(asdict(agent_cfg), saved_head(data))
      runner = runner_class(task)(env, agent, None, device)
      runner.load(spec, map_location=device)
      return runner.get_inference_policy(device)
  from focusnav.evaluation.policies import load_policy

  policy = load_policy(spec, device)  # student (GRU per env), pilot, loco, scripted
  policy.bind(env)
  return policy


def play(
  task: str,
  env_cfg,
  agent_cfg,
  checkpoint: str,
  episodes: int,
  device: str,
  video: str | None = None,
  video_size: tuple[int, int] = (240, 320),
  viewer: bool = False,
) -> tuple[list[dict[str, float]], Track, object]:
  """Load ``checkpoint`` (a file, or a built-in policy such as ``pilot``) on a
  fresh env and roll it out: a student checkpoint (``focusnav distill``) as the
  student on a student task, with its GRU state reset for finished envs; an oracle
  checkpoint into the task's runner; the pilot and ``loco:`` on the locomotion prior.

  Returns the finished episodes' metrics, env 0's track and the (open) env.
  """
  from focusnav.evaluation.policies import is_builtin

  if not is_builtin(checkpoint) and not Path(checkpoint).is_file():
    raise FileNotFoundError(f"checkpoint not found: {checkpoint}")  # before the world
  if viewer and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
    raise RuntimeError("--viewer needs a display; use --video on a headless machine")
  if not is_builtin(checkpoint):
    env_cfg = _as_trained(env_cfg, checkpoint)
  env = build_env(env_cfg, device, agent_cfg.clip_actions)
  try:
    policy = _policy_for(checkpoint, task, env, agent_cfg, device)
    view = EnvZeroView(env.unwrapped) if (video or viewer) else None
    frames = passive = None
    if video:
      from focusnav.evaluation.video import OffscreenVideo

      frames = OffscreenVideo(view.model, video_size, view.base_body)
    if viewer:
      import mujoco.viewer

      passive = mujoco.viewer.launch_passive(view.model, view.data)
    goal = env.unwrapped.command_manager.get_term(GOAL)

    def on_step() -> None:
      view.sync()
      if frames is not None:
        frames.add(view.data, goal.goal_w[0].cpu().numpy())
      if passive is not None:
        passive.sync()

    max_steps = int(episodes * env.unwrapped.max_episode_length) + 10
    with CountBar(episodes, "episodes") as bar:
      episodes_log, track = rollout(
        env,
        policy,
        episodes,
        max_steps=max_steps,
        progress=bar.update_to,
        on_step=on_step if view is not None else None,
      )
    if frames is not None:
      out = frames.write(video, 1.0 / (frames.every * env.unwrapped.step_dt))
      frames.close()
      print(f"[focusnav] wrote {out}")
    if passive is not None:
      passive.close()
    return episodes_log, track, env
  except BaseException:
    env.close()
    raise


def _as_trained(env_cfg, checkpoint: str):
  """``env_cfg`` with the actor's observation history an oracle checkpoint was
  trained with, on the group its actor reads (``actor``, or ``teacher`` in a student
  task); unchanged for other files."""
  from focusnav.io import read_checkpoint_file
  from focusnav.learning.checkpoint import actor_history_of
  from focusnav.tasks.nav.env_cfgs import with_observation_history

  group = next((g for g in ("actor", "teacher") if g in env_cfg.observations), None)
  if Path(checkpoint).suffix == ".onnx" or group is None:
    return env_cfg
  data = read_checkpoint_file(checkpoint)
  if not isinstance(data, dict) or "actor_state_dict" not in data:
    return env_cfg
  return with_observation_history(env_cfg, group, actor_history_of(data))


def run_play(task: str, cfg: PlayConfig) -> dict:
  """Play ``cfg.checkpoint`` on ``task``; returns ``{task, summary, episodes}`` (and
  writes it to ``cfg.json`` when given)."""
  if bool(cfg.checkpoint) == bool(cfg.policy):
    raise ValueError("give one of --checkpoint PATH or --policy SPEC")
  cfg.env.scene.num_envs = cfg.num_envs
  episodes, _, env = play(
    task,
    cfg.env,
    cfg.agent,
    cfg.checkpoint or cfg.policy,
    cfg.episodes,
    cfg.device or default_device(),
    cfg.video,
    tuple(cfg.video_size),
    cfg.viewer,
  )
  env.close()
  result = {"task": task, "summary": summarize(episodes), "episodes": episodes}
  if cfg.json:
    write_json(result, Path(cfg.json))
  return result
