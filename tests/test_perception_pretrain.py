"""Perception metrics on hand-built predictions, pretraining losses that fall, and
the checkpoint's hand-over to a student."""

import pytest
import torch

from focusnav.grid import BevGridCfg
from focusnav.perception.metrics import (
  ade_fde,
  average_precision,
  blocked_scores,
  label_ceilings,
  thin_blocked,
  waypoint_scores,
)


def test_blocked_scores_by_hand():
  true = torch.zeros(1, 2, 4, dtype=torch.bool)
  true[0, 0, :2] = True  # two blocked cells
  pred = torch.zeros_like(true)
  pred[0, 0, 1:3] = True  # one right, one wrong
  s = blocked_scores(pred, true)
  assert s["iou"] == pytest.approx(1 / 3)  # TP 1, FP 1, FN 1
  assert s["f1"] == pytest.approx(2 / 4)
  assert s["accuracy"] == pytest.approx(6 / 8)
  assert s["precision"] == pytest.approx(1 / 2) and s["recall"] == pytest.approx(1 / 2)
  where = torch.zeros_like(true)
  where[0, 0, :2] = True  # only the two truly blocked cells count
  s = blocked_scores(pred, true, where)
  assert s["iou"] == pytest.approx(1 / 2) and s["accuracy"] == pytest.approx(1 / 2)
  nothing = torch.zeros_like(true)
  assert blocked_scores(nothing, nothing)["iou"] == 1.0
  none_found = blocked_scores(nothing, true)
  assert none_found["precision"] == 1.0 and none_found["recall"] == 0.0


def test_ade_fde_by_hand():
  true = torch.zeros(2, 3, 2)
  pred = true.clone()
  pred[0, :, 0] = torch.tensor([0.0, 0.3, 0.6])
  pred[1, 2, 1] = 0.4
  ade, fde = ade_fde(pred, true)
  assert ade == pytest.approx((0.3 + 0.6 + 0.4) / 6)
  assert fde == pytest.approx((0.6 + 0.4) / 2)


def test_waypoint_scores_on_a_wall():
  grid = BevGridCfg()  # x in [-1, 4], y in [-2, 2], 0.125 m cells
  h, w = grid.map_shape
  trav = torch.ones(2, h, w)
  row = int((2.0 - grid.x_range[0]) / grid.xy_resolution)
  trav[:, row, :] = 0  # a wall across x = 2.0 .. 2.125 m
  straight = torch.stack([torch.linspace(0.6, 3.0, 5), torch.zeros(5)], -1)
  short = torch.stack([torch.linspace(0.3, 1.5, 5), torch.zeros(5)], -1)
  s = waypoint_scores(torch.stack([straight, short]), trav, grid)
  assert s["collision_free"] == pytest.approx(0.5)  # the long path crosses the wall
  assert s["in_traversable"] == pytest.approx(1.0)  # no waypoint lies on the wall
  on_wall = straight.clone()
  on_wall[2, 0] = 2.05
  s = waypoint_scores(on_wall[None], trav[:1], grid)
  assert s["in_traversable"] == pytest.approx(4 / 5) and s["collision_free"] == 0.0


def test_label_ceilings_by_hand():
  grid = BevGridCfg()
  h, w = grid.map_shape
  trav = torch.ones(1, h, w)
  trav[0, 0, :4] = 0  # four blocked cells in the first row (x in [-1, -0.875])
  r = grid.xy_resolution
  y0 = grid.y_range[0]
  # Points in two of the blocked cells and one free cell; an invalid one in a third.
  xy = [
    (-1 + r / 2, y0 + r / 2),
    (-1 + r / 2, y0 + 1.5 * r),
    (1.0, 0.0),
    (-1 + r / 2, y0 + 2.5 * r),
  ]
  cloud = torch.zeros(1, 4, 5)
  cloud[0, :, :2] = torch.tensor(xy)
  cloud[0, :3, 3] = 1.0
  wp = torch.stack([torch.linspace(0.3, 1.5, 5), torch.zeros(5)], -1)[None]
  c = label_ceilings([{"traversability": trav, "cloud": cloud, "waypoints": wp}], grid)
  assert c["blocked_fraction"] == pytest.approx(4 / (h * w))
  assert c["blocked_cells_observed"] == pytest.approx(2 / 4)
  assert c["cells_observed"] == pytest.approx(3 / (h * w))
  assert c["ground_truth_waypoints_collision_free"] == 1.0


def _batch(cfg, b=8, p=256, seed=0):
  """Synthetic frames with a learnable rule: I_t blocked where x > 2 m; q_k on y = 0."""
  g = torch.Generator().manual_seed(seed)
  (x0, x1), (y0, y1) = cfg.grid.x_range, cfg.grid.y_range
  pts = torch.rand(b, p, 3, generator=g)
  pts[..., 0] = x0 + (x1 - x0) * pts[..., 0]
  pts[..., 1] = y0 + (y1 - y0) * pts[..., 1]
  pts[..., 2] = torch.where(pts[..., 0] > 2.0, 0.5, -0.7)  # a step up at x = 2 m
  cloud = torch.cat(
    [pts, torch.ones(b, p, 1), (torch.rand(b, p, 1, generator=g) > 0.5).float()], -1
  )
  h, w = cfg.grid.map_shape
  xs = x0 + (torch.arange(h) + 0.5) * cfg.grid.xy_resolution
  trav = (xs[:, None] <= 2.0).float().expand(b, h, w).clone()
  wp = torch.stack(
    [torch.linspace(0.3, 1.5, cfg.num_waypoints), torch.zeros(cfg.num_waypoints)], -1
  )
  return {
    "cloud": cloud,
    "proprio": torch.zeros(b, cfg.proprio_dim),
    "command": torch.tensor([[1.8, 0.0, 0.0, 5.0]]).expand(b, 4).clone(),
    "traversability": trav,
    "waypoints": wp.expand(b, -1, -1).clone(),
  }


@pytest.mark.parametrize("method", ["focusnav", "gallant"])
def test_pretraining_losses_fall_on_a_fixed_batch(method):
  from focusnav.models.config import StudentModelCfg
  from focusnav.models.policy import StudentPolicy
  from focusnav.perception.pretrain import perception_losses, perception_state

  torch.manual_seed(0)
  cfg = StudentModelCfg(method=method)
  model = StudentPolicy(cfg)
  batch = _batch(cfg, b=4, p=128)
  params = [p for n, p in model.named_parameters() if n in perception_state(model)]
  opt = torch.optim.Adam(params, lr=3e-3)
  first = perception_losses(model, batch)
  for _ in range(40):
    loss = perception_losses(model, batch)
    opt.zero_grad()
    loss.total.backward()
    opt.step()
  last = perception_losses(model, batch)
  assert float(last.traversability) < float(first.traversability)
  if method == "focusnav":
    assert float(last.waypoints) < 0.5 * float(first.waypoints)
  else:
    assert float(last.waypoints) == 0.0
  assert not any(
    n.startswith(("policy.", "wgsca.", "gate.")) for n in perception_state(model)
  )


def test_pretrained_perception_loads_into_a_student_by_name():
  from focusnav.models.config import StudentModelCfg
  from focusnav.models.policy import StudentPolicy
  from focusnav.perception.pretrain import load_perception, perception_state

  torch.manual_seed(0)
  src = StudentPolicy(StudentModelCfg(method="focusnav"))
  dst = StudentPolicy(StudentModelCfg(method="wgsca_only"))
  policy_before = {k: v.clone() for k, v in dst.policy.state_dict().items()}
  names = load_perception(dst, perception_state(src))
  assert any(n.startswith("bev.") for n in names)
  assert any(n.startswith("waypoint_predictor.") for n in names)
  for n in names:
    assert torch.equal(dst.state_dict()[n], src.state_dict()[n])
  for k, v in dst.policy.state_dict().items():  # the GRU head stays fresh
    assert torch.equal(v, policy_before[k])
  other = StudentPolicy(StudentModelCfg(method="focusnav", num_waypoints=4))
  with pytest.raises(ValueError, match="step_embedding"):
    load_perception(other, perception_state(src))


def test_cosine_learning_rate_by_hand():
  from focusnav.perception.pretrain import learning_rate_factor

  assert learning_rate_factor("constant", 700, 1000) == 1.0
  assert learning_rate_factor("cosine", 0, 1000) == pytest.approx(1.0)
  # Half way: final + (1 - final) / 2.
  assert learning_rate_factor("cosine", 500, 1000) == pytest.approx(0.05 + 0.95 / 2)
  # A quarter: final + (1 - final) (1 + cos(pi / 4)) / 2.
  quarter = 0.05 + 0.95 * (1 + 2**-0.5) / 2
  assert learning_rate_factor("cosine", 250, 1000) == pytest.approx(quarter)
  assert learning_rate_factor("cosine", 1000, 1000) == pytest.approx(0.05)
  assert learning_rate_factor("cosine", 1500, 1000) == pytest.approx(0.05)
  with pytest.raises(ValueError, match="unknown lr schedule 'linear'"):
    learning_rate_factor("linear", 0, 10)


def test_average_precision_by_hand():
  scores = torch.tensor([0.9, 0.8, 0.7, 0.6])
  # Thresholds: (P, R) = (1, 1/2), (1/2, 1/2), (2/3, 1), (1/2, 1).
  ap = average_precision(scores, torch.tensor([True, False, True, False]))
  assert ap == pytest.approx(0.5 * 1 + 0.5 * 2 / 3)
  # The order of the input does not matter, only the ranking.
  perm = torch.tensor([2, 0, 3, 1])
  again = average_precision(scores[perm], torch.tensor([True, True, False, False]))
  assert again == pytest.approx(ap)
  # Ties are one threshold: both cells at once, P = 1/2 at R = 1.
  tied = average_precision(torch.tensor([0.5, 0.5]), torch.tensor([True, False]))
  assert tied == pytest.approx(0.5)
  assert average_precision(scores, torch.tensor([True, True, False, False])) == 1.0
  assert average_precision(scores, torch.zeros(4, dtype=torch.bool)) == 1.0


def test_thin_blocked_cells_by_hand():
  t = torch.zeros(1, 5, 6, dtype=torch.bool)
  t[0, 1:3, 1:3] = True  # a 2x2 block: each cell has two blocked neighbours
  t[0, 4, 0] = True  # a dot in the corner
  t[0, 0, 4:6] = True  # a two-cell dash: one neighbour each
  t[0, 2:5, 5] = True  # a three-cell line down the last column, apart from the dash
  thin = thin_blocked(t)
  assert not thin[0, 1:3, 1:3].any()
  assert thin[0, 4, 0] and thin[0, 0, 4] and thin[0, 0, 5]
  # The three-cell line: its middle has two neighbours, its ends one.
  assert thin[0, 2, 5] and not thin[0, 3, 5] and thin[0, 4, 5]
  assert int(thin.sum()) == 5
