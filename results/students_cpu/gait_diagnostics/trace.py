import sys, torch
torch.set_num_threads(1)
from mjlab.tasks.registry import load_env_cfg
import focusnav.tasks
from focusnav.tasks.nav import STUDENT_ROUGH
from focusnav.tasks.nav.env_cfgs import PROPRIO_TERMS
from focusnav.workflows.common import build_env
from focusnav.evaluation.policies import load_policy
from focusnav.models.policy import GruPolicy
B = 16; STEPS = 70
cfg = load_env_cfg(STUDENT_ROUGH, play=True); cfg.scene.num_envs = B; cfg.sim.backend = "mujoco-c"
cfg.scene.sensors = tuple(s for s in cfg.scene.sensors if s.name not in ("lidar", "depth"))
del cfg.observations["student"].terms["cloud"]; cfg.observations.pop("ground_truth")
env = build_env(cfg, "cpu")
pilot = load_policy("pilot", "cpu"); pilot.bind(env)
m = GruPolicy(64 + 93 + 4, 128, 29); m.load_state_dict(torch.load(sys.argv[1]))
obs = env.get_observations(); h = torch.zeros(B, 128)
err = torch.zeros(STEPS); tilt = torch.zeros(STEPS); alive = torch.ones(B, dtype=torch.bool); n = torch.zeros(STEPS)
perj = torch.zeros(STEPS, 29)
with torch.inference_mode():
  for t in range(STEPS):
    g = obs["student"]; x = torch.cat([torch.zeros(B, 64), *[g[k] for k in PROPRIO_TERMS], g["command"]], -1)
    ta = pilot.act(obs)
    a, h = m(x, h)
    pilot.driver.executed(a)
    e2 = ((a - ta) ** 2)
    err[t] = e2[alive].mean(); perj[t] = e2[alive].mean(0); n[t] = alive.sum()
    tilt[t] = (1 + g["projected_gravity"][alive, 2]).mean()
    obs, r, d, e = env.step(a); pilot.reset(d)
    alive &= ~d.bool()
for t in range(0, STEPS, 3):
  top = perj[t].topk(3)
  print(f"t {t:2d} alive {int(n[t]):2d} mse {err[t]:.4f} rel {err[t]/0.149:.3f} tilt {tilt[t]:.3f} worst joints {top.indices.tolist()} {[round(v,3) for v in top.values.tolist()]}")
