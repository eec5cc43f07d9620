"""Label-versus-point agreement: the signed distances and counts by hand, the verb on
a few frames."""

import math

import pytest
import torch

from focusnav.grid import BevGridCfg
from focusnav.perception.agreement import (
  KINDS,
  agreement_counts,
  box_sdf,
  cylinder_sdf,
  merge_counts,
)
from focusnav.perception.metrics import grid_cells


def test_cylinder_sdf_by_hand():
  centre = torch.tensor([[1.0, 0.0, 0.5]])
  r, h = torch.tensor([0.2]), torch.tensor([0.5])
  pts = torch.tensor(
    [
      [1.3, 0.0, 0.5],  # 0.1 outside the side
      [1.0, 0.0, 1.2],  # 0.2 above the top
      [1.0, 0.0, 0.5],  # the centre: 0.2 inside (the side is nearer than the caps)
      [1.5, 0.0, 1.4],  # off the rim: hypot(0.3, 0.4)
    ]
  )
  sdf = cylinder_sdf(pts, centre, r, h)[:, 0]
  torch.testing.assert_close(sdf, torch.tensor([0.1, 0.2, -0.2, 0.5]))


def test_box_sdf_by_hand_rotated():
  yaw = math.pi / 2  # the box's x axis along the world's y
  rot = torch.tensor(
    [
      [math.cos(yaw), -math.sin(yaw), 0.0],
      [math.sin(yaw), math.cos(yaw), 0.0],
      [0, 0, 1],
    ]
  )[None]
  half = torch.tensor([[0.5, 0.1, 0.3]])
  centre = torch.zeros(1, 3)
  pts = torch.tensor([[0.0, 0.6, 0.0], [0.2, 0.0, 0.0], [0.0, 0.0, 0.0]])
  sdf = box_sdf(pts, centre, rot, half)[:, 0]
  # along world y is the box's long axis (0.5): 0.1 out; along world x its 0.1: 0.1
  # out; the centre: 0.1 inside (the thin side)
  torch.testing.assert_close(sdf, torch.tensor([0.1, 0.1, -0.1]), atol=1e-6, rtol=0)


def test_counts_of_points_in_free_and_blocked_cells():
  grid = BevGridCfg(x_range=(0.0, 1.0), y_range=(0.0, 1.0), xy_resolution=0.5)
  trav = torch.ones(1, 2, 2)
  trav[0, 1, 0] = 0.0  # x in [0.5, 1), y in [0, 0.5) blocked
  pts = torch.tensor([[[0.7, 0.2, 0.0], [0.2, 0.2, 0.0], [0.7, 0.7, 0.0], [2.0, 0, 0]]])
  i, j, inside = grid_cells(pts[..., :2], grid)
  assert i.tolist() == [[1, 0, 1, 1]] and j.tolist() == [[0, 0, 1, 0]]
  assert inside.tolist() == [[True, True, True, False]]
  kind = torch.tensor([[0, 0, 2, 0]])  # two pillar points, a person's, one off the map
  valid = torch.ones(1, 4, dtype=torch.bool)
  c = agreement_counts(kind, pts, valid, trav, grid)
  assert c["pillar"] == {"points": 2, "in_free": 1}
  assert c["moving_cylinder"] == {"points": 1, "in_free": 1}
  assert c["static_box"] == {"points": 0, "in_free": 0}
  total = merge_counts({}, c)
  merge_counts(total, c)
  assert total["pillar"] == {"points": 4, "in_free": 2}
  assert set(total) == set(KINDS)


@pytest.mark.slow
def test_the_verb_compares_rules_on_the_same_points(tmp_path):
  from focusnav.workflows.label_agreement import (
    LabelAgreementConfig,
    agreement_table,
    label_agreement,
  )

  report = label_agreement(
    LabelAgreementConfig(
      scenario="flat-dynamic",
      frames=4,
      num_envs=4,
      num_rows=2,
      supersample=(1, 3),
      json=str(tmp_path / "agreement.json"),
    ),
    progress=lambda *_: None,
  )
  centre, fine = report["rules"]["1"], report["rules"]["3"]
  assert centre["all"]["points"] > 0
  for name in KINDS:
    a, b = centre["kinds"][name], fine["kinds"][name]
    # the same placements and clouds; a 3 x 3 lattice holds the centre, so it blocks
    # every cell the centre rule blocks, and more
    assert a["points"] == b["points"]
    assert b["in_free"] <= a["in_free"]
  assert (tmp_path / "agreement.json").is_file()
  assert "3x3 per cell" in agreement_table(report)
  with pytest.raises(ValueError, match="whole numbers"):
    label_agreement(LabelAgreementConfig(supersample=(0,)))


def _cloud(points):
  """[1, P, 5] cloud of yaw-frame points (all valid, LiDAR)."""
  from focusnav.cloud_layout import pack_cloud

  pts = torch.tensor(points, dtype=torch.float32)[None]
  return pack_cloud(
    pts,
    torch.ones(1, len(points), dtype=torch.bool),
    torch.zeros(1, len(points), dtype=torch.long),
  )


def test_geometric_floor_blocks_what_rises_above_the_local_ground():
  from focusnav.perception.geometric import (
    GeometricFloorCfg,
    column_stats,
    geometric_blocked,
    score_geometric,
    tune_geometric,
  )

  grid = BevGridCfg(x_range=(0.0, 1.0), y_range=(0.0, 1.0), xy_resolution=0.25)
  ground = [[0.1 + 0.25 * i, 0.1 + 0.25 * j, -0.8] for i in range(4) for j in range(3)]
  pillar = [[0.6, 0.4, z] for z in (-0.8, -0.5, -0.2)]  # cell (2, 1), rises 0.6 m
  cloud = _cloud(ground + pillar)
  low, high, count = column_stats(cloud, grid)
  assert count[0, 2, 1] == 4 and count[0, 0, 3] == 0  # column j = 3 holds no point
  assert low[0, 2, 1] == pytest.approx(-0.8) and high[0, 2, 1] == pytest.approx(-0.2)
  assert torch.isinf(low[0, 0, 3])
  blocked = geometric_blocked(cloud, grid, GeometricFloorCfg(height=0.3, extent=10.0))
  expect = torch.zeros(1, 4, 4, dtype=torch.bool)
  expect[0, 2, 1] = True
  assert torch.equal(blocked, expect)
  # A 0.7 m rise threshold lets it through.
  assert not geometric_blocked(
    cloud, grid, GeometricFloorCfg(height=0.7, extent=10.0)
  ).any()
  # Tuned on frames whose label is that pillar cell, the rule finds it.
  frames = [{"cloud": cloud, "traversability": (~expect).float()}]
  rule, val_iou = tune_geometric(frames, grid)
  assert val_iou == 1.0 and rule.height < 0.6
  scores = score_geometric(frames, grid, rule)
  assert scores["traversability_observed"]["iou"] == 1.0


def test_a_dataset_of_supersampled_labels_has_its_own_identity():
  """The default labels are 3 x 3 (and say so); a cell-centre dataset keeps the
  identity it was recorded with, so its folders still resume."""
  from focusnav.tasks.nav.env_cfgs import LABEL_SUPERSAMPLE, student_env_cfg
  from focusnav.workflows.dataset import DatasetConfig

  assert LABEL_SUPERSAMPLE == 3
  assert DatasetConfig().identity()["label_supersample"] == 3
  assert "label_supersample" not in DatasetConfig(label_supersample=1).identity()
  terms = student_env_cfg("flat").observations["ground_truth"].terms
  for name in ("traversability", "waypoints"):  # one rule for I_t and q_k
    assert terms[name].params["supersample"] == 3
