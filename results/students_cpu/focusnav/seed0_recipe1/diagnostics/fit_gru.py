import sys, torch, time
torch.set_num_threads(1)
from focusnav.models.policy import GruPolicy
d = torch.load("/tmp/pilot_seq.pt")
S, C, A, D = d["S"], d["C"], d["A"], d["D"].float()
T, B, _ = S.shape
x = torch.cat([torch.zeros(T, B, 64), S, C], -1)
train_T = 400
def run(model, lo, hi, h, grad):
  outs = []
  for t in range(lo, hi):
    a, h = model(x[t], h); outs.append(a)
    h = h * (1 - D[t]).unsqueeze(-1)
  return torch.stack(outs), h
def rel(pred, tgt):
  p = pred.reshape(-1, 29); a = tgt.reshape(-1, 29)
  return float(((p - a) ** 2).mean() / a.var(0, unbiased=False).mean())
for lr in [float(v) for v in sys.argv[1:]]:
  torch.manual_seed(0)
  m = GruPolicy(64 + 93 + 4, 128, 29)
  opt = torch.optim.Adam(m.parameters(), lr=lr)
  steps = 0; t0 = time.time()
  while steps < 1500:
    h = None
    for s in range(0, train_T, 15):
      pred, h = run(m, s, min(s + 15, train_T), h, True)
      loss = ((pred - A[s:s + pred.shape[0]]) ** 2).mean()
      opt.zero_grad(); loss.backward(); torch.nn.utils.clip_grad_norm_(m.parameters(), 1.0); opt.step()
      h = h.detach(); steps += 1
      if steps in (100, 500, 1000, 1500):
        with torch.no_grad():
          p, _ = run(m, 0, T, None, False)
        print(f"lr {lr} step {steps}: train rel {rel(p[:train_T], A[:train_T]):.3f} held-out rel {rel(p[train_T:], A[train_T:]):.3f} mse {float(((p[train_T:]-A[train_T:])**2).mean()):.4f} ({time.time()-t0:.0f} s)", flush=True)
      if steps >= 1500: break
