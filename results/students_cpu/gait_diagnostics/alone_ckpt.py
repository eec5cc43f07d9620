import sys, torch
torch.set_num_threads(1)
from mjlab.tasks.registry import load_env_cfg
import focusnav.tasks
from focusnav.tasks.nav import STUDENT_ROUGH
from focusnav.tasks.nav.env_cfgs import PROPRIO_TERMS
from focusnav.workflows.common import build_env
from focusnav.models.policy import GruPolicy
B = 16; STEPS = int(sys.argv[2]) if len(sys.argv) > 2 else 300
cfg = load_env_cfg(STUDENT_ROUGH, play=len(sys.argv) < 4); cfg.scene.num_envs = B; cfg.sim.backend = "mujoco-c"
cfg.scene.sensors = tuple(s for s in cfg.scene.sensors if s.name not in ("lidar", "depth"))
del cfg.observations["student"].terms["cloud"]; cfg.observations.pop("ground_truth")
env = build_env(cfg, "cpu")
PIL = sys.argv[1] == "pilot"
if PIL:
  from focusnav.evaluation.policies import load_policy
  pilot = load_policy("pilot", "cpu"); pilot.bind(env)
else:
  from focusnav.workflows.gait import load_gait
  m = load_gait(sys.argv[1])[0]
obs = env.get_observations(); h = torch.zeros(B, 128); lens = torch.zeros(B); ended = []
with torch.inference_mode():
  for t in range(STEPS):
    g = obs["student"]; x = torch.cat([torch.zeros(B, 64), *[g[k] for k in PROPRIO_TERMS], g["command"]], -1)
    if PIL: a = pilot.act(obs)
    else: a, h = m(x, h)
    obs, r, d, e = env.step(a); lens += 1
    for i in d.nonzero().flatten().tolist():
      ended.append((int(lens[i]), bool(e["time_outs"][i]))); lens[i] = 0
    h = h * (1 - d.float()).unsqueeze(-1)
    if PIL: pilot.reset(d)
print("ended (len, timeout):", sorted(ended), "running:", lens.tolist())
