import sys, torch
from mjlab.tasks.registry import load_env_cfg
import focusnav.tasks
from focusnav.tasks.nav import STUDENT_ROUGH
from focusnav.workflows.common import build_env
from focusnav.evaluation.policies import load_policy
ckpt = sys.argv[1]; play = sys.argv[2] == "play"
cfg = load_env_cfg(STUDENT_ROUGH, play=play)
cfg.scene.num_envs = 8; cfg.sim.backend = "mujoco-c"
env = build_env(cfg, "cpu")
pol = load_policy(ckpt, "cpu"); pol.bind(env)
obs = env.get_observations()
steps = torch.zeros(8); lengths = []
with torch.inference_mode():
  for t in range(250):
    obs, r, d, e = env.step(pol.act(obs)); pol.reset(d)
    steps += 1
    for i in torch.nonzero(d).flatten().tolist():
      lengths.append(int(steps[i])); steps[i] = 0
print("play" if play else "train", "episodes ended:", len(lengths), "lengths:", sorted(lengths)[:30], "still running:", steps.tolist())
env.close()
