"""Student networks (paper eq. 6-14): references, invariances and losses that fall."""

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from focusnav.models import (
  METHODS,
  BevGridCfg,
  MetricPositionEmbedding,
  StudentInput,
  StudentModelCfg,
  StudentPolicy,
  VoxelFeatureEncoding,
  WaypointGuidedCrossAttention,
  WaypointPredictor,
  gate_loss,
  gumbel_hard_gate,
  hybrid_map_embedding,
  traversability_loss,
  voxel_indices,
  waypoint_loss,
)
from focusnav.sensors.map_pattern import MapGridPatternCfg
from focusnav.stability import stability_metric

GRID = BevGridCfg()


def cloud(b: int, p: int, seed: int = 0, spill: float = 0.2):
  """Random cloud around the grid (some points outside), 80 % valid."""
  g = torch.Generator().manual_seed(seed)
  lo = torch.tensor([-1.0, -2.0, -1.0]) - spill
  hi = torch.tensor([3.0, 2.0, 1.0]) + spill
  points = lo + (hi - lo) * torch.rand(b, p, 3, generator=g)
  mask = torch.rand(b, p, generator=g) > 0.2
  source = (torch.rand(b, p, generator=g) > 0.5).long()
  return points, mask, source


def student_input(b: int, p: int = 512, seed: int = 0, cfg=None) -> StudentInput:
  cfg = cfg or StudentModelCfg()
  g = torch.Generator().manual_seed(seed + 1)
  points, mask, source = cloud(b, p, seed)
  return StudentInput(
    points,
    mask,
    source,
    torch.randn(b, cfg.proprio_dim, generator=g),
    torch.randn(b, cfg.command_dim, generator=g),
  )


def test_one_grid_shapes_the_maps_the_rays_and_the_bev():
  assert GRID.shape == (10, 40, 32) and GRID.map_shape == (40, 32)
  offsets, dirs = MapGridPatternCfg(grid=GRID).generate_rays(None, "cpu")
  centres = GRID.cell_centers()
  assert torch.equal(offsets[:, :2], centres.reshape(-1, 2))
  assert torch.equal(centres[0, 0], torch.tensor([-0.9375, -1.9375]))
  assert (dirs == torch.tensor([0.0, 0.0, -1.0])).all()
  assert StudentModelCfg().bev_shape == (20, 16)
  assert StudentModelCfg().patch_grid == (10, 8)


def test_bad_config_is_refused():
  with pytest.raises(ValueError, match="unknown method"):
    StudentModelCfg(method="transformer")
  with pytest.raises(ValueError, match="heads"):
    StudentModelCfg(d_model=64, num_heads=5)
  with pytest.raises(ValueError, match="whole number"):
    _ = BevGridCfg(xy_resolution=0.3).shape


# --- eq. 6: voxelisation and VFE -----------------------------------------------------


def slow_voxel_index(p, valid):
  """Per-point reference of ``voxel_indices`` (plain Python)."""
  d, h, w = GRID.shape
  if not valid:
    return d * h * w
  ix = math.floor((p[0] - GRID.x_range[0]) / GRID.xy_resolution)
  iy = math.floor((p[1] - GRID.y_range[0]) / GRID.xy_resolution)
  iz = math.floor((p[2] - GRID.z_range[0]) / GRID.z_resolution)
  if not (0 <= ix < h and 0 <= iy < w and 0 <= iz < d):
    return d * h * w
  return (iz * h + ix) * w + iy


def test_voxelisation_and_vfe_equal_slow_reference():
  torch.manual_seed(0)
  points, mask, source = cloud(2, 300, spill=0.3)
  # Force several points into one voxel so the centroid and the max matter.
  points[0, :5] = torch.tensor([0.52, 0.33, 0.1]) + 0.01 * torch.rand(5, 3)
  mask[0, :5] = True
  index = voxel_indices(points, mask, GRID)
  pts = points.double().numpy()
  expected = [
    [slow_voxel_index(pts[b, i], bool(mask[b, i])) for i in range(300)]
    for b in range(2)
  ]
  assert index.tolist() == expected
  assert (index[0, :5] == index[0, 0]).all()

  vfe = VoxelFeatureEncoding(GRID, 8)
  dense = vfe(points, mask, source)
  d, h, w = GRID.shape
  assert dense.shape == (2, 8, d, h, w)
  ref = np.zeros((2, d * h * w, 8), dtype=np.float64)
  for b in range(2):
    for v in set(expected[b]) - {d * h * w}:
      members = [i for i in range(300) if expected[b][i] == v]
      centroid = pts[b, members].mean(axis=0)
      for i in members:
        x = np.concatenate([pts[b, i], pts[b, i] - centroid, [float(source[b, i])]])
        with torch.no_grad():
          f = vfe.mlp(torch.tensor(x, dtype=torch.float32)).double().numpy()
        ref[b, v] = np.maximum(ref[b, v], f)
  got = dense.detach().reshape(2, 8, -1).transpose(1, 2).double().numpy()
  np.testing.assert_allclose(got, ref, atol=1e-5)
  assert (got[ref.sum(-1) == 0] == 0).all()  # empty voxels are exactly 0


def test_padded_points_change_nothing():
  torch.manual_seed(0)
  cfg = StudentModelCfg(method="gallant")
  net = StudentPolicy(cfg).eval()
  inp = student_input(2, 256)
  pad = 300
  garbage = torch.randn(2, pad, 3) * 50
  garbage[0, :10] = float("nan")  # whatever a sensor leaves in padded slots
  padded = StudentInput(
    torch.cat([inp.points, garbage], 1),
    torch.cat([inp.mask, torch.zeros(2, pad, dtype=torch.bool)], 1),
    torch.cat([inp.source, torch.ones(2, pad, dtype=torch.long)], 1),
    inp.proprio,
    inp.command,
  )
  with torch.no_grad():
    a, b = net(inp), net(padded)
  assert torch.equal(
    net.bev.vfe(inp.points, inp.mask, inp.source),
    net.bev.vfe(padded.points, padded.mask, padded.source),
  )
  torch.testing.assert_close(a.actions, b.actions, rtol=0, atol=1e-6)


def test_empty_cloud_gives_finite_outputs_for_every_variant():
  for method in METHODS:
    net = StudentPolicy(StudentModelCfg(method=method)).eval()
    inp = student_input(2, 64)
    inp.mask[:] = False
    with torch.no_grad():
      out = net(inp)
    assert torch.isfinite(out.actions).all() and torch.isfinite(out.hidden).all()
    assert torch.isfinite(out.traversability_logits).all()


@pytest.mark.parametrize("skip", [False, True])
def test_traversability_of_some_rows_is_theirs_and_leaves_the_actions(skip):
  """Î_t decoded for a subset of samples (an evaluation's recorded envs) equals
  those rows of the full decoding; the other rows are NaN, the actions and the GRU
  state are the same to the bit."""
  net = StudentPolicy(StudentModelCfg(traversability_skip=skip)).eval()
  inp = student_input(4, 256, seed=3)
  with torch.no_grad():
    full = net(inp)
    some = net(inp, traversability_rows=(2, 0))
    none = net(inp, traversability_rows=())
  assert torch.equal(some.actions, full.actions) and torch.equal(
    none.actions, full.actions
  )
  assert torch.equal(some.hidden, full.hidden)
  t, f = some.traversability_logits, full.traversability_logits
  assert t.shape == f.shape
  torch.testing.assert_close(t[[0, 2]], f[[0, 2]], rtol=1e-5, atol=1e-5)
  assert torch.isnan(t[[1, 3]]).all() and torch.isnan(none.traversability_logits).all()


def test_skip_decoder_sees_full_resolution_cells_the_coarse_path_merges():
  """With ``traversability_skip`` the decoder reads features at the map's own
  resolution: a point in one of two map cells that share one F_bev cell lights only
  its own cell, and the logits depend on those features. Without it the decoder is
  the one older checkpoints hold (same parameter names)."""
  torch.manual_seed(0)
  plain = StudentPolicy(StudentModelCfg(method="gallant"))
  assert {n for n, _ in plain.traversability.named_parameters()} == {
    "net.0.weight", "net.0.bias", "net.2.weight", "net.2.bias",
  }  # fmt: skip
  net = StudentPolicy(StudentModelCfg(method="gallant", traversability_skip=True))
  net.eval()
  res = GRID.xy_resolution
  # Cells (16, 16) and (17, 16) share F_bev cell (8, 8) after the stride-2 step.
  a = torch.tensor(
    [[[GRID.x_range[0] + 16.5 * res, GRID.y_range[0] + 16.5 * res, 0.1]]]
  )
  b = a.clone()
  b[..., 0] += res
  mask, source = torch.ones(1, 1, dtype=torch.bool), torch.zeros(1, 1, dtype=torch.long)
  with torch.no_grad():
    fa = net.bev.features(a, mask, source)
    fb = net.bev.features(b, mask, source)
    assert fa[1].shape[-2:] == GRID.map_shape
    logits = net.traversability(*fa)
    blind = net.traversability(fa[0], torch.zeros_like(fa[1]))
  for (mine, other), f in (((16, 17), fa[1]), ((17, 16), fb[1])):
    assert f[0, :, mine, 16].abs().sum() > 0 and f[0, :, other, 16].abs().sum() == 0
  assert logits.shape == (1, *GRID.map_shape)
  assert not torch.allclose(logits, blind)
  with pytest.raises(ValueError, match="full-resolution"):
    net.traversability(fa[0])


# --- eq. 7 -------------------------------------------------------------------


def test_eq7_traversability_bce_equals_torch_bce_on_probabilities():
  torch.manual_seed(0)
  logits = torch.randn(3, 40, 32)
  target = (torch.rand(3, 40, 32) > 0.4).float()
  ref = F.binary_cross_entropy(torch.sigmoid(logits), target)
  assert float(traversability_loss(logits, target)) == pytest.approx(
    float(ref), rel=1e-5
  )
  # Hand value: one cell, p = sigmoid(0) = 0.5 -> -log 0.5.
  one = traversability_loss(torch.zeros(1, 1, 1), torch.ones(1, 1, 1))
  assert float(one) == pytest.approx(math.log(2.0))


# --- eq. 8-9: backward waypoint decoder ---------------------------------------------


@pytest.fixture
def predictor():
  torch.manual_seed(0)
  cfg = StudentModelCfg()
  pe = MetricPositionEmbedding(cfg.d_model, cfg.pe_wavelengths)
  net = WaypointPredictor(cfg, pe).eval()
  memory = torch.randn(2, 11, cfg.d_model)
  goal = torch.tensor([[4.0, 1.0], [2.0, -1.5]])
  return net, memory, goal


def test_decoder_is_causal(predictor):
  net, memory, _ = predictor
  inputs = torch.randn(2, 5, 64)
  base = net.decode(memory, inputs)
  later = inputs.clone()
  later[:, 3] += 10.0
  out = net.decode(memory, later)
  torch.testing.assert_close(out[:, :3], base[:, :3], rtol=0, atol=1e-6)
  assert (out[:, 3] - base[:, 3]).abs().max() > 1e-3


def test_first_emitted_waypoint_conditions_on_goal_last_is_proximal(predictor):
  net, memory, goal = predictor
  with torch.no_grad():
    pred = net(memory, goal)
    teacher = pred.waypoints.clone()
    # Changing q_1 (index 0, emitted last) as a decoder input changes nothing: no step
    # consumes it. Changing q_N (index -1, emitted first) changes everything after it.
    moved_near, moved_far = teacher.clone(), teacher.clone()
    moved_near[:, 0] += 1.0
    moved_far[:, -1] += 1.0
    near = net(memory, goal, teacher=moved_near)
    far = net(memory, goal, teacher=moved_far)
    base = net(memory, goal, teacher=teacher)
    other_goal = net(memory, goal + 1.0)
  torch.testing.assert_close(near.waypoints, base.waypoints)
  assert torch.equal(far.waypoints[:, -1], base.waypoints[:, -1])  # q̂_N: goal only
  assert (far.waypoints[:, :-1] - base.waypoints[:, :-1]).abs().amin() > 0
  # Every waypoint, the first emitted included, depends on the goal.
  assert (other_goal.waypoints - pred.waypoints).norm(dim=-1).amin() > 0


def test_teacher_forcing_with_perfect_predictions_gives_zero_reconstruction(predictor):
  net, memory, goal = predictor
  with torch.no_grad():
    free = net(memory, goal)
    forced = net(memory, goal, teacher=free.waypoints)
  # Fed its own predictions, teacher forcing reproduces free decoding exactly ...
  torch.testing.assert_close(forced.waypoints, free.waypoints, rtol=0, atol=1e-5)
  torch.testing.assert_close(forced.latents, free.latents, rtol=0, atol=1e-5)
  # ... so with q = q̂ the reconstruction term is 0 and L_p is lambda_reg * L_reg.
  assert float(waypoint_loss(forced, free.waypoints, 0.0)) == pytest.approx(0, abs=1e-9)
  reg = (forced.latents - forced.target_latents).square().sum(dim=(1, 2)).mean()
  assert float(waypoint_loss(forced, free.waypoints, 0.5)) == pytest.approx(
    0.5 * float(reg), rel=1e-5
  )


def test_eq9_hand_value():
  from focusnav.models.waypoint_predictor import WaypointPrediction

  pred = WaypointPrediction(
    waypoints=torch.tensor([[[1.0, 0.0], [0.0, 2.0]]]),
    latents=torch.tensor([[[1.0, 1.0], [0.0, 0.0]]]),
    target_latents=torch.tensor([[[0.0, 1.0], [0.0, 3.0]]]),
  )
  target = torch.tensor([[[0.0, 0.0], [0.0, 0.0]]])
  # rec = 1 + 4, reg = 1 + 9, lambda 0.1 -> 6.0
  assert float(waypoint_loss(pred, target, 0.1)) == pytest.approx(6.0)


def test_latent_target_carries_a_stop_gradient(predictor):
  net, memory, goal = predictor
  q = torch.randn(2, 5, 2, requires_grad=True)
  pred = net(memory, goal, teacher=q)
  reg = (pred.latents - pred.target_latents).square().sum()
  reg.backward()
  # q_1 is only ever a target (no decoding step consumes it): no gradient reaches it,
  # so L_reg cannot pull f_enc anywhere through its targets.
  assert torch.equal(q.grad[:, 0], torch.zeros(2, 2))
  assert q.grad[:, 1:].abs().amax() > 0  # the decoder inputs do get gradients


# --- eq. 10: WGSCA ---------------------------------------------------------------


def test_wgsca_attention_sits_at_the_waypoint():
  torch.manual_seed(0)
  cfg = StudentModelCfg()
  net = StudentPolicy(cfg)
  wgsca: WaypointGuidedCrossAttention = net.wgsca
  centres = net.centres
  waypoints = torch.tensor(
    [[[0.2, 0.2], [1.4, -0.9], [2.6, 1.4], [-0.6, -1.8], [1.1, 0.9]]]
  )
  # BEV values carrying only position: zero features, so keys are PE(centre) alone.
  tokens = torch.zeros(1, centres.shape[0], cfg.d_model)
  latents = torch.zeros(1, 5, cfg.d_model)
  _, weights = wgsca(latents, waypoints, tokens, centres)
  assert weights.shape == (1, 5, cfg.patch_grid[0] * cfg.patch_grid[1])
  torch.testing.assert_close(weights.sum(-1), torch.ones(1, 5))
  dist = (centres[None, None] - waypoints[:, :, None]).norm(dim=-1)  # [1, 5, T]
  near = (weights * (dist < 1.1 * cfg.patch_size_m)).sum(-1)
  assert near.min() > 0.5, near
  assert torch.equal(weights.argmax(-1), dist.argmin(-1))
  # Anywhere in the grid, the most attended patch is the one under the waypoint.
  anywhere = torch.rand(1, 200, 2) * 4.0 + torch.tensor([-1.0, -2.0])
  _, weights = wgsca(torch.zeros(1, 200, cfg.d_model), anywhere, tokens, centres)
  dist = (centres[None, None] - anywhere[:, :, None]).norm(dim=-1)
  assert torch.equal(weights.argmax(-1), dist.argmin(-1))


# --- eq. 11-14: SASG -----------------------------------------------------------------


def test_gate_is_exactly_binary_in_training_and_gradients_reach_logits():
  torch.manual_seed(0)
  logits = torch.randn(256, 2, requires_grad=True)
  g = gumbel_hard_gate(logits, tau=1.0)
  assert set(g.unique().tolist()) == {0.0, 1.0}
  assert ((g == 0) | (g == 1)).all()
  (g * torch.arange(256.0)).sum().backward()
  assert logits.grad.abs().sum() > 0
  # The sample follows the logits: strongly open logits give g = 1.
  assert gumbel_hard_gate(torch.tensor([[-20.0, 20.0]] * 64), 1.0).eq(1).all()


def test_gate_is_deterministic_at_inference():
  cfg = StudentModelCfg()
  net = StudentPolicy(cfg).eval()
  proprio = torch.randn(16, cfg.proprio_dim)
  g1, logits = net.gate(proprio)
  g2, _ = net.gate(proprio)
  assert torch.equal(g1, g2)
  assert torch.equal(g1, (logits.softmax(-1)[:, 1] > 0.5).float())


def test_eq12_hybrid_embedding():
  m = torch.arange(2 * 5 * 3, dtype=torch.float32).reshape(2, 5, 3)
  g = torch.tensor([0.0, 1.0])
  out = hybrid_map_embedding(m, g)
  assert torch.equal(out[0], m[0, 0])  # g = 0 -> m_1 exactly
  assert torch.equal(out[1], m[1].sum(0))


def test_eq14_gate_loss_hand_value():
  # p_1 = 0.8, p_0 = 0.2, S_m = 0.75 -> -(0.75 log 0.8 + 0.25 log 0.2)
  logits = torch.tensor([[math.log(0.2), math.log(0.8)]])
  expected = -(0.75 * math.log(0.8) + 0.25 * math.log(0.2))
  assert float(gate_loss(logits, torch.tensor([0.75]))) == pytest.approx(expected)
  # The label is eq. 13 itself: 15 deg tilt, no rotation -> S_m = 0.5.
  tilt = math.radians(15.0)
  gravity = torch.tensor([[math.sin(tilt), 0.0, -math.cos(tilt)]])
  s_m = stability_metric(gravity, torch.zeros(1, 3))
  assert float(s_m) == pytest.approx(0.5, abs=1e-4)


# --- policy ----------------------------------------------------------------------


def test_gru_reset_zeroes_only_done_envs():
  net = StudentPolicy(StudentModelCfg(method="gallant")).eval()
  inp = student_input(3, 64)
  net.act(inp)
  net.act(inp)
  before = net.policy.state.clone()
  assert (before.abs().sum(-1) > 0).all()
  net.reset(torch.tensor([False, True, False]))
  after = net.policy.state
  assert torch.equal(after[1], torch.zeros_like(after[1]))
  assert torch.equal(after[[0, 2]], before[[0, 2]])


@pytest.mark.parametrize("method", METHODS)
def test_a_few_steps_on_a_fixed_batch_drive_each_loss_down(method):
  torch.manual_seed(0)
  cfg = StudentModelCfg(method=method)
  net = StudentPolicy(cfg)
  inp = student_input(8, 256)
  g = torch.Generator().manual_seed(3)
  trav = (torch.rand(8, *GRID.map_shape, generator=g) > 0.5).float()
  waypoints = torch.randn(8, cfg.num_waypoints, 2, generator=g)
  stability = torch.rand(8, generator=g)
  actions = torch.randn(8, cfg.num_actions, generator=g)
  opt = torch.optim.Adam(net.parameters(), lr=3e-3)

  def losses():
    out = net(inp, teacher_waypoints=waypoints)
    aux = net.auxiliary_losses(out, trav, waypoints, stability)
    return aux, F.mse_loss(out.actions, actions)

  with torch.no_grad():
    first, bc0 = losses()
  for _ in range(40):
    aux, bc = losses()
    opt.zero_grad()
    (bc + aux.total).backward()
    opt.step()
  with torch.no_grad():
    last, bc1 = losses()
  assert float(bc1) < 0.5 * float(bc0)
  assert float(last.traversability) < float(first.traversability)
  if cfg.uses_waypoints:
    assert float(last.waypoints) < 0.5 * float(first.waypoints)
  else:
    assert float(last.waypoints) == 0.0
  if cfg.uses_gate:
    assert float(last.gate) < float(first.gate)
  else:
    assert float(last.gate) == 0.0


def test_patch_centres_follow_a_one_hot_voxel_through_the_encoders_strides():
  """A voxel pushed through the 3D convolution with a centre-tap kernel lights the
  BEV cell centred on it; the cell's centre (and each patch's mean of its cells) is
  where ``patch_centres`` puts it, half a voxel short of the old formula."""
  from focusnav.models.bev_encoder import BEVEncoder
  from focusnav.models.checkpoint import cfg_from_dict, cfg_to_dict
  from focusnav.models.policy import patch_centres

  cfg = StudentModelCfg()
  enc = BEVEncoder(cfg)
  conv = enc.conv3d
  with torch.no_grad():
    conv.weight.zero_()
    conv.bias.zero_()
    conv.weight[0, 0, 1, 1, 1] = 1.0  # the kernel's centre tap
  d, h, w = cfg.grid.shape
  r = cfg.grid.xy_resolution
  x0, y0 = cfg.grid.x_range[0], cfg.grid.y_range[0]
  bh, bw = cfg.bev_shape
  cell_x = torch.full((bh,), float("nan"))
  cell_y = torch.full((bw,), float("nan"))
  for i in range(h):  # voxel row i -> the BEV row it lights, if any
    vox = torch.zeros(1, cfg.vfe_channels, d, h, w)
    vox[0, 0, 2, i, 4] = 1.0
    out = conv(vox)[0, 0].amax(dim=0)  # P_z
    lit = (out > 0.5).nonzero()
    if len(lit):
      ((o, _),) = lit.tolist()
      cell_x[o] = x0 + (i + 0.5) * r
  for j in range(w):
    vox = torch.zeros(1, cfg.vfe_channels, d, h, w)
    vox[0, 0, 2, 4, j] = 1.0
    lit = (conv(vox)[0, 0].amax(dim=0) > 0.5).nonzero()
    if len(lit):
      ((_, o),) = lit.tolist()
      cell_y[o] = y0 + (j + 0.5) * r
  assert torch.isfinite(cell_x).all() and torch.isfinite(cell_y).all()
  p = cfg.patch
  want_x = cell_x.reshape(-1, p).mean(dim=1)
  want_y = cell_y.reshape(-1, p).mean(dim=1)
  gx, gy = torch.meshgrid(want_x, want_y, indexing="ij")
  got = patch_centres(cfg)
  torch.testing.assert_close(got, torch.stack([gx, gy], -1).reshape(-1, 2))
  # The default grid: the first patch at x0 + 1.5 voxels, not 2.
  assert float(got[0, 0]) == pytest.approx(x0 + 1.5 * r)
  # An old checkpoint's config keeps its (legacy) centres, half a voxel further.
  old = cfg_to_dict(cfg)
  del old["patch_centres"]
  legacy = patch_centres(cfg_from_dict(old))
  torch.testing.assert_close(legacy - got, torch.full_like(got, 0.5 * r))


@pytest.mark.parametrize("kind", ["fastsac", "ppo"])
def test_the_prior_network_in_torch_equals_its_onnx(kind):
  """The prior's MLP rebuilt from its ONNX weights gives onnxruntime's output (1e-5)
  on observations spread like a walking robot's, and it can be trained."""
  import onnxruntime as ort

  from focusnav.locomotion.prior import load_prior_network, locate_prior

  net = load_prior_network(kind)
  gen = torch.Generator().manual_seed(0)
  obs = torch.randn(64, 100, generator=gen) * 0.5
  session = ort.InferenceSession(
    str(locate_prior(kind)), providers=["CPUExecutionProvider"]
  )
  name = session.get_inputs()[0].name
  want = np.concatenate([session.run(None, {name: o[None].numpy()})[0] for o in obs])
  with torch.no_grad():
    got = net(obs).numpy()
  # Joint targets (default + 0.25 x output) within 1e-5 rad; the output itself
  # within float32's precision of its magnitude (up to about 13 for fastsac).
  np.testing.assert_allclose(0.25 * got, 0.25 * want, atol=1e-5, rtol=0)
  np.testing.assert_allclose(got, want, atol=1e-5, rtol=1e-5)
  assert all(p.requires_grad for p in net.parameters())
  assert sum(p.numel() for p in net.parameters()) > 180_000


def test_a_graph_of_another_kind_is_refused():
  from focusnav.locomotion.prior import locate_prior
  from focusnav.models.prior_net import PriorGraphError, PriorNetwork

  with pytest.raises(PriorGraphError, match="not the ppo prior"):
    PriorNetwork.from_onnx(locate_prior("fastsac"), "ppo")
  with pytest.raises(ValueError, match="unknown prior kind"):
    PriorNetwork("sac")


def test_bench_policy_times_every_variant_at_a_pretrained_perceptions_form(tmp_path):
  """``focusnav bench policy --init CKPT``: the variants take the checkpoint's
  widths (more parameters than the default form), Gallant at the default form is
  timed beside them, and the ratios are those of the timed values."""
  import json

  from focusnav.bench.policy import PolicyBenchConfig, bench_policy
  from focusnav.models import StudentModelCfg, StudentPolicy
  from focusnav.models.checkpoint import save_student
  from focusnav.models.config import num_parameters

  torch.manual_seed(0)
  model = StudentPolicy(StudentModelCfg(method="gallant", vfe_channels=16)).eval()
  ckpt = tmp_path / "wide.pt"  # as `focusnav pretrain` writes one
  save_student(model, ckpt, perception={}, config={})
  from focusnav.perception.pretrain import pretrained_form
  from focusnav.workflows.distill import perception_form_of

  assert pretrained_form(str(ckpt))["vfe_channels"] == 16
  assert perception_form_of(None, str(ckpt)) == pretrained_form(str(ckpt))
  assert perception_form_of(None, None) == {}
  out = tmp_path / "policy.json"
  result = bench_policy(
    PolicyBenchConfig(
      num_points=64,
      repeats=2,
      batch=4,
      methods=("focusnav",),
      init=str(ckpt),
      json=str(out),
    ),
    progress=lambda _: None,
  )
  default = num_parameters(StudentPolicy(StudentModelCfg(method="focusnav")))
  assert result["focusnav"]["params"] > default
  assert result["gallant_default"]["params"] == num_parameters(
    StudentPolicy(StudentModelCfg(method="gallant"))
  )
  assert result["perception_form"]["vfe_channels"] == 16
  assert result["focusnav_over_default_gallant_onnx"] == pytest.approx(
    result["focusnav"]["onnx_ms"] / result["gallant_default"]["onnx_ms"], abs=1e-3
  )
  assert json.loads(out.read_text())["focusnav"] == result["focusnav"]
