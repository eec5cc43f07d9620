"""Experiment: can the student's GRU alone (m_h = 0) learn the pilot's gait by DAgger
in a sensorless env, and how many env-steps does it take?"""
import sys, time, copy, torch
torch.set_num_threads(1)
from mjlab.tasks.registry import load_env_cfg
import focusnav.tasks
from focusnav.tasks.nav import STUDENT_ROUGH
from focusnav.tasks.nav.env_cfgs import PROPRIO_TERMS
from focusnav.workflows.common import build_env
from focusnav.evaluation.policies import load_policy
from focusnav.models.policy import GruPolicy

B = int(sys.argv[1]); ITERS = int(sys.argv[2]); LR = float(sys.argv[3]); DECAY = float(sys.argv[4])
T = 24
cfg = load_env_cfg(STUDENT_ROUGH); cfg.scene.num_envs = B; cfg.sim.backend = "mujoco-c"
cfg.scene.sensors = tuple(s for s in cfg.scene.sensors if s.name not in ("lidar", "depth") and "lidar" not in s.name and "depth" not in s.name)
del cfg.observations["student"].terms["cloud"]
cfg.observations.pop("ground_truth")
print("sensors", [s.name for s in cfg.scene.sensors])
env = build_env(cfg, "cpu")
pilot = load_policy("pilot", "cpu"); pilot.bind(env)
def sp(obs):
  g = obs["student"]; return torch.cat([torch.zeros(B, 64), *[g[k] for k in PROPRIO_TERMS], g["command"]], -1)
torch.manual_seed(0)
m = GruPolicy(64 + 93 + 4, 128, 29)
opt = torch.optim.Adam(m.parameters(), lr=LR)
obs = env.get_observations(); h = torch.zeros(B, 128)
beta = 1.0; replay = []
t0 = time.time(); steps = 0
lens = torch.zeros(B); ended = []; falls = 0; timeouts = 0
for it in range(ITERS):
  X, A, D, H0 = [], [], [], h.clone()
  with torch.inference_mode():
    for t in range(T):
      x = sp(obs); ta = pilot.act(obs)
      sa, h = m(x, h)
      mix = (torch.rand(B, 1) < beta).float()
      a = mix * ta + (1 - mix) * sa
      if hasattr(pilot, "driver") and getattr(pilot, "driver", None) is not None:
        pilot.driver.executed(a)
      obs, r, d, e = env.step(a); pilot.reset(d)
      X.append(x); A.append(ta); D.append(d.float())
      lens += 1
      for i in d.nonzero().flatten().tolist():
        ended.append(int(lens[i])); lens[i] = 0
        if e.get("time_outs") is not None and bool(e["time_outs"][i]): timeouts += 1
        else: falls += 1
      h = h * (1 - d.float()).unsqueeze(-1)
  steps += B * T
  roll = (torch.stack(X), torch.stack(A), torch.stack(D), H0)
  replay.append(roll); replay = replay[-16:]
  for ep in range(4):
    Xr, Ar, Dr, Hr = roll if ep == 3 else replay[torch.randint(len(replay), ()).item()]
    hh = Hr.clone(); preds = []
    for t in range(T):
      p, hh = m(Xr[t], hh); preds.append(p); hh = hh * (1 - Dr[t]).unsqueeze(-1)
    loss = ((torch.stack(preds) - Ar) ** 2).mean()
    opt.zero_grad(); loss.backward(); torch.nn.utils.clip_grad_norm_(m.parameters(), 1.0); opt.step()
  beta *= DECAY
  if it % 10 == 0:
    el = ended[-64:]
    print(f"it {it} steps {steps} beta {beta:.3f} loss {loss.item():.4f} rel {loss.item()/0.149:.3f} "
          f"falls {falls} timeouts {timeouts} mean_len(last64) {sum(el)/max(len(el),1):.0f} {steps/(time.time()-t0):.0f} sps", flush=True)
    falls = 0; timeouts = 0
  if it % 50 == 49:
    torch.save(m.state_dict(), f"/tmp/exp/gait_{B}_{it+1}.pt")
