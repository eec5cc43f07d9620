"""Forward speed of the pilot and of a gait checkpoint alone, on the same 16 envs of
the play configuration of the student task without sensors (200 steps, envs that
fell excluded from then on). Usage: python speed.py GAIT_CKPT"""
import sys

import torch

torch.set_num_threads(1)
from mjlab.tasks.registry import load_env_cfg

import focusnav.tasks  # noqa: F401
from focusnav.evaluation.policies import load_policy
from focusnav.learning.gait import gait_input
from focusnav.tasks.nav import STUDENT_ROUGH
from focusnav.tasks.nav.env_cfgs import PROPRIO_TERMS, sensorless_student_env_cfg
from focusnav.workflows.common import build_env
from focusnav.workflows.gait import load_gait

B, STEPS = 16, 200
for who in ("pilot", sys.argv[1]):
  cfg = load_env_cfg(STUDENT_ROUGH, play=True)
  cfg.scene.num_envs, cfg.sim.backend, cfg.seed = B, "mujoco-c", 7
  env = build_env(sensorless_student_env_cfg(cfg, keep_teacher=False), "cpu")
  pilot = load_policy("pilot", "cpu")
  pilot.bind(env)
  gru = None if who == "pilot" else load_gait(who)[0]
  robot = env.unwrapped.scene["robot"]
  obs, h = env.get_observations(), None
  alive = torch.ones(B, dtype=torch.bool)
  speed, goal_speed, n = 0.0, 0.0, 0
  with torch.inference_mode():
    for t in range(STEPS):
      g = obs["student"]
      if gru is None:
        a = pilot.act(obs)
      else:
        x = gait_input(torch.cat([g[k] for k in PROPRIO_TERMS], -1), g["command"], 64)
        a, h = gru(x, h)
      goal = g["command"][:, :2]
      v = robot.data.root_link_lin_vel_b[:, :2]
      toward = (v * goal).sum(-1) / goal.norm(dim=-1).clamp(min=1e-6)
      speed += float(v[alive, 0].sum()); goal_speed += float(toward[alive].sum())
      n += int(alive.sum())
      obs, _, d, _ = env.step(a)
      alive &= ~d.bool()
  print(f"{who}: forward speed {speed / n:.3f} m/s, speed toward the goal {goal_speed / n:.3f} m/s, "
        f"{int(alive.sum())} of {B} envs without an episode end")
  env.close()
