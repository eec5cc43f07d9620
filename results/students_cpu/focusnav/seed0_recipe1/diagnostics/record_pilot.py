import torch
from mjlab.tasks.registry import load_env_cfg
import focusnav.tasks
from focusnav.tasks.nav import STUDENT_ROUGH
from focusnav.tasks.nav.env_cfgs import PROPRIO_TERMS
from focusnav.workflows.common import build_env
from focusnav.evaluation.policies import load_policy
cfg = load_env_cfg(STUDENT_ROUGH); cfg.scene.num_envs = 16; cfg.sim.backend = "mujoco-c"
env = build_env(cfg, "cpu")
pol = load_policy("pilot", "cpu"); pol.bind(env)
obs = env.get_observations(); S, C, A, D = [], [], [], []
with torch.inference_mode():
  for t in range(500):
    g = obs["student"]
    S.append(torch.cat([g[k] for k in PROPRIO_TERMS], -1).clone()); C.append(g["command"].clone())
    a = pol.act(obs); A.append(a.clone())
    obs, r, d, e = env.step(a); pol.reset(d); D.append(d.clone())
torch.save({"S": torch.stack(S), "C": torch.stack(C), "A": torch.stack(A), "D": torch.stack(D)}, "/tmp/pilot_seq.pt")
print("dones", int(torch.stack(D).sum()))
env.close()
