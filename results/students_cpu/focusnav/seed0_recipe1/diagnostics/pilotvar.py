import torch
from mjlab.tasks.registry import load_env_cfg
import focusnav.tasks
from focusnav.tasks.nav import STUDENT_ROUGH
from focusnav.workflows.common import build_env
from focusnav.evaluation.policies import load_policy
cfg = load_env_cfg(STUDENT_ROUGH); cfg.scene.num_envs = 8; cfg.sim.backend = "mujoco-c"
env = build_env(cfg, "cpu")
pol = load_policy("pilot", "cpu"); pol.bind(env)
obs = env.get_observations(); acts = []
with torch.inference_mode():
  for t in range(150):
    a = pol.act(obs); acts.append(a.clone())
    obs, r, d, e = env.step(a); pol.reset(d)
A = torch.stack(acts[30:])  # [T, B, 29]
flat = A.reshape(-1, A.shape[-1])
print("per-joint var mean", float(flat.var(0, unbiased=False).mean()))
# spread within 24-step windows as the update sees it (16 envs x 24 steps)
w = A[:24].reshape(-1, A.shape[-1]); print("24-step window var mean", float(w.var(0, unbiased=False).mean()))
print("per-joint var", [round(float(v),3) for v in flat.var(0, unbiased=False)])
print("mean |a|", float(flat.abs().mean()))
env.close()
