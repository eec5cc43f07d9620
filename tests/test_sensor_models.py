"""Pure sensor models: MID-360 pattern, pinhole, noise, point-cloud fusion (no simulator)."""

import math

import numpy as np
import pytest
import torch

from focusnav.grid import BevGridCfg
from focusnav.sensors import Mid360Pattern
from focusnav.sensors.lidar_pattern import Mid360PatternCfg, PatternFileError
from focusnav.sensors.noise import SensorNoiseCfg, jitter_directions, noisy_ranges
from focusnav.sensors.pinhole import (
  OPTICAL_TO_LINK,
  PinholeCfg,
  backproject,
  intrinsics,
  project,
  ray_directions,
)
from focusnav.sensors.point_cloud import (
  DEPTH,
  LIDAR,
  fuse_point_cloud,
  voxel_downsample,
  yaw_frame,
)


def angles_of(d: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
  d = d.double().numpy()
  return np.arctan2(d[:, 1], d[:, 0]), np.arcsin(np.clip(d[:, 2], -1, 1))


def test_mid360_pattern_statistics():
  pattern = Mid360Pattern()
  d0 = pattern.directions(0)
  assert d0.shape == (20_000, 3)
  torch.testing.assert_close(d0.norm(dim=-1), torch.ones(20_000))
  az, el = angles_of(d0)
  assert math.degrees(el.min()) >= -7.0 - 1e-4 and math.degrees(el.max()) <= 52.0 + 1e-4
  assert math.degrees(el.min()) < -6.9 and math.degrees(el.max()) > 51.9
  # Every 10-degree azimuth sector is covered in a single frame, evenly.
  sectors = np.bincount(((np.degrees(az) % 360) // 10).astype(int), minlength=36)
  assert sectors.min() > 0.9 * 20_000 / 36
  # Non-repetitive: the next frame looks elsewhere ...
  d1 = pattern.directions(1)
  assert (d1 - d0).norm(dim=-1).min() > 1e-4
  # ... and the covered part of the field of view grows frame after frame.
  covered = set()
  sizes = []
  for f in range(10):
    a, e = angles_of(pattern.directions(f))
    cells = (np.floor(np.degrees(a) * 4) * 1000 + np.floor(np.degrees(e) * 4)).astype(
      int
    )
    covered |= set(cells.tolist())
    sizes.append(len(covered))
  assert all(b > a for a, b in zip(sizes, sizes[1:], strict=False))
  assert sizes[-1] > 3 * sizes[0]


def test_recorded_pattern_plays_as_rolling_window(tmp_path):
  rows = np.stack([np.linspace(0, 6, 50), np.linspace(-0.1, 0.9, 50)], axis=1)
  path = tmp_path / "scan.npy"
  np.save(path, rows)
  pattern = Mid360Pattern(Mid360PatternCfg(rays_per_frame=20, pattern_file=str(path)))
  az, el = pattern.angles(3)  # rows 60..79 -> 10..29
  np.testing.assert_allclose(az, rows[10:30, 0])
  np.testing.assert_allclose(el, rows[10:30, 1])
  d = pattern.directions(3)
  np.testing.assert_allclose(d[:, 2].numpy(), np.sin(rows[10:30, 1]), atol=1e-6)
  txt = tmp_path / "scan.csv"
  np.savetxt(txt, rows, delimiter=",")
  az2, _ = Mid360Pattern(
    Mid360PatternCfg(rays_per_frame=20, pattern_file=str(txt))
  ).angles(0)
  np.testing.assert_allclose(az2, rows[:20, 0])


@pytest.mark.parametrize(
  "content, message",
  [
    (np.zeros((10, 3)), "expected an \\[M, 2\\] array"),
    (np.array([[0.0, 0.1], [np.nan, 0.2]]), "non-finite value in row 1"),
    (np.array([[0.0, 0.1], [45.0, 30.0]]), "azimuth 45.000 rad in row 1"),
    (np.array([[0.0, 0.1], [1.0, 30.0]]), "elevation 30.000 rad in row 1"),
  ],
)
def test_malformed_pattern_file_is_rejected_naming_file_and_problem(
  tmp_path, content, message
):
  path = tmp_path / "bad.npy"
  np.save(path, content)
  with pytest.raises(PatternFileError, match=message) as exc:
    Mid360Pattern(Mid360PatternCfg(pattern_file=str(path)))
  assert "bad.npy" in str(exc.value)
  with pytest.raises(PatternFileError, match="not found"):
    Mid360Pattern(Mid360PatternCfg(pattern_file=str(tmp_path / "none.npy")))


def test_pinhole_intrinsics_and_round_trip():
  cfg = PinholeCfg()
  k = intrinsics(cfg)
  assert float(k[0, 0]) == pytest.approx(32.0 / math.tan(math.radians(43.5)))
  assert float(k[1, 1]) == pytest.approx(20.0 / math.tan(math.radians(29.0)))
  assert (float(k[0, 2]), float(k[1, 2])) == (32.0, 20.0)
  depth = 0.3 + 5.0 * torch.rand(2, 40, 64)
  pts = backproject(depth, k)
  uv, z = project(pts, k)
  torch.testing.assert_close(z, depth)
  v, u = torch.meshgrid(torch.arange(40) + 0.5, torch.arange(64) + 0.5, indexing="ij")
  torch.testing.assert_close(uv, torch.stack([u, v], -1).expand(2, 40, 64, 2))
  # Ray directions in the link frame: the image centre looks along +x, the top-left
  # corner up-left; the depth scale is the cosine to the optical axis.
  dirs, scale = ray_directions(cfg)
  corner = dirs[0]
  assert corner[0] > 0 and corner[1] > 0 and corner[2] > 0
  axis = OPTICAL_TO_LINK @ torch.tensor([0.0, 0.0, 1.0])
  torch.testing.assert_close(scale, dirs @ axis)
  edge = torch.tensor(math.tan(math.radians(43.5)) * 63 / 64)
  assert float(dirs[19 * 64 + 63, 1] / dirs[19 * 64 + 63, 0]) == pytest.approx(
    -float(edge), rel=1e-4
  )


def test_noise_statistics_match_config():
  g = torch.Generator().manual_seed(0)
  cfg = SensorNoiseCfg(range_std=0.02, dropout=0.1)
  dist = torch.full((200_000,), 5.0)
  dist[:1000] = -1.0
  out = noisy_ranges(dist, cfg, g)
  assert (out[:1000] == -1).all()
  kept = out[1000:][out[1000:] >= 0]
  assert 1 - kept.numel() / 199_000 == pytest.approx(0.1, abs=0.005)
  assert float(kept.std()) == pytest.approx(0.02, rel=0.02)
  assert float(kept.mean()) == pytest.approx(5.0, abs=1e-3)
  dirs = torch.tensor([1.0, 0.0, 0.0]).expand(100_000, 3)
  jittered = jitter_directions(dirs, 0.5, g)
  torch.testing.assert_close(jittered.norm(dim=-1), torch.ones(100_000))
  # Rotation about y and z tilts +x: its y and z components have sigma = 0.5 deg.
  assert float(jittered[:, 1].std()) == pytest.approx(math.radians(0.5), rel=0.03)
  assert float(jittered[:, 2].std()) == pytest.approx(math.radians(0.5), rel=0.03)
  full = noisy_ranges(dist, SensorNoiseCfg(dropout=1.0), g)
  assert (full == -1).all()


def slow_voxel_downsample(points: np.ndarray, valid: np.ndarray, voxel: float):
  groups: dict[tuple, list] = {}
  for p, ok in zip(points, valid, strict=True):
    if ok:
      key = tuple(np.floor(p / voxel + 0.5 + 1e-4).astype(int))
      groups.setdefault(key, []).append(p)
  return sorted(tuple(np.mean(v, axis=0).round(5)) for v in groups.values())


def test_voxel_downsampling_equals_slow_reference():
  torch.manual_seed(0)
  pts = torch.rand(3, 500, 3) * torch.tensor([1.0, 1.0, 0.5]) - 0.3
  valid = torch.rand(3, 500) > 0.3
  out, mask = voxel_downsample(pts, valid, 0.1, 400)
  for b in range(3):
    got = sorted(tuple(np.round(p, 5)) for p in out[b][mask[b]].double().numpy())
    ref = slow_voxel_downsample(pts[b].double().numpy(), valid[b].numpy(), 0.1)
    assert len(got) == len(ref)
    np.testing.assert_allclose(np.array(got), np.array(ref), atol=2e-5)
  # Over budget: the voxels nearest the centre are kept.
  centre = torch.tensor([[0.2, 0.1, 0.0]]).expand(3, 3)
  near, near_mask = voxel_downsample(pts, valid, 0.1, 10, center=centre)
  for b in range(3):
    all_d = (out[b][mask[b]] - centre[b]).norm(dim=-1).sort().values[:10]
    torch.testing.assert_close((near[b] - centre[b]).norm(dim=-1).sort().values, all_d)
  assert near_mask.all()
  small, small_mask = voxel_downsample(pts, valid, 0.1, 10)
  assert small_mask.sum(-1).tolist() == [10, 10, 10]
  full_d = [out[b][mask[b]].norm(dim=-1).sort().values[:10] for b in range(3)]
  for b in range(3):
    torch.testing.assert_close(small[b].norm(dim=-1).sort().values, full_d[b])


def test_an_envs_voxels_do_not_depend_on_the_other_envs_in_the_batch():
  """Voxels at equal distances from the centre (a symmetric scene) keep one order
  whichever envs share the call: env b's output is the same alone or in a batch."""
  torch.manual_seed(2)
  ring = torch.tensor(
    [[x, y, 0.0] for x in (-0.6, -0.2, 0.2, 0.6) for y in (-0.6, -0.2, 0.2, 0.6)]
  )  # 16 voxel centres in three rings, each of equal distance from the origin
  n_env = 64
  pts = ring.repeat(3, 1).expand(n_env, 48, 3)
  valid = torch.rand(n_env, 48) > 0.3
  whole, whole_mask = voxel_downsample(pts, valid, 0.4, 16)
  for b in range(n_env):
    alone, alone_mask = voxel_downsample(pts[b : b + 1], valid[b : b + 1], 0.4, 16)
    assert torch.equal(alone_mask[0], whole_mask[b])
    assert torch.equal(alone[0], whole[b])


def test_flat_ground_at_zero_is_one_layer_of_voxels_despite_rounding():
  """Hits on z = 0 with float noise of either sign fall in one voxel layer."""
  torch.manual_seed(1)
  xy = torch.rand(1, 2000, 2) * 2.0
  z = (torch.rand(1, 2000, 1) - 0.5) * 1e-6
  pts = torch.cat([xy, z], dim=-1)
  out, mask = voxel_downsample(pts, torch.ones(1, 2000, dtype=torch.bool), 0.1, 4096)
  # Cells centred on multiples of 0.1 m over [0, 2] m: 21 x 21 at most, one layer.
  assert int(mask.sum()) <= 21 * 21
  assert float(out[mask][:, 2].abs().max()) < 1e-6
  # So is a step top at 0.15 m, half way between two voxel centres: float noise of
  # 1e-6 m either way does not split it.
  step = torch.cat([xy, 0.15 + z], dim=-1)
  out, mask = voxel_downsample(step, torch.ones(1, 2000, dtype=torch.bool), 0.1, 4096)
  assert int(mask.sum()) <= 21 * 21


def test_empty_inputs_give_an_empty_fully_masked_cloud():
  grid = BevGridCfg()
  lidar = torch.zeros(2, 100, 3)
  depth = torch.zeros(2, 50, 3)
  cloud = fuse_point_cloud(
    lidar,
    torch.zeros(2, 100, dtype=torch.bool),
    depth,
    torch.zeros(2, 50, dtype=torch.bool),
    torch.zeros(2, 3),
    torch.zeros(2),
    grid,
    64,
  )
  assert cloud.points.shape == (2, 64 + 50, 3)
  assert not cloud.mask.any()
  assert (cloud.points == 0).all()


def test_fusion_expresses_points_in_the_yaw_frame_and_crops():
  grid = BevGridCfg()
  base = torch.tensor([[10.0, 5.0, 0.8]])
  yaw = torch.tensor([math.pi / 2])  # robot faces +y
  # World points: 1 m ahead (+y), 1 m to the robot's right (+x), and far behind.
  lidar = torch.tensor([[[10.0, 6.0, 0.3], [11.0, 5.0, 0.8], [10.0, -5.0, 0.8]]])
  depth = torch.tensor([[[10.02, 5.5, 0.1], [10.0, 5.0, 3.0]]])  # 2nd: too high
  y = yaw_frame(lidar, base, yaw)
  torch.testing.assert_close(
    y, torch.tensor([[[1.0, 0.0, -0.5], [0.0, -1.0, 0.0], [-10.0, 0.0, 0.0]]])
  )
  cloud = fuse_point_cloud(
    lidar,
    torch.ones(1, 3, dtype=torch.bool),
    depth,
    torch.ones(1, 2, dtype=torch.bool),
    base,
    yaw,
    grid,
    4,
  )
  assert cloud.mask.tolist() == [[True, True, False, False, True, False]]
  assert cloud.source.tolist() == [[LIDAR] * 4 + [DEPTH] * 2]
  # LiDAR slots: nearest the base first (1.0 m, then 1.12 m).
  torch.testing.assert_close(
    cloud.points[0, :2], torch.tensor([[0.0, -1.0, 0.0], [1.0, 0.0, -0.5]])
  )
  torch.testing.assert_close(cloud.points[0, 4], torch.tensor([0.5, -0.02, -0.7]))


def test_delay_line_delivers_latency_frames_late_and_holds():
  from focusnav.sensors.delay_line import DelayLine, FrameField

  line = DelayLine(
    1,
    3,
    {"x": FrameField((2,)), "rot": FrameField((2, 2), fill=torch.eye(2))},
    "cpu",
  )
  assert torch.equal(line.read()["rot"], torch.eye(2).expand(3, 2, 2))
  due = torch.tensor([True, False, True])
  for value in (1.0, 2.0):
    line.push(due, x=torch.full((2, 2), value), rot=torch.zeros(2, 2, 2))
  x = line.read()["x"]
  assert x[:, 0].tolist() == [1.0, 0.0, 1.0]  # one frame late; env 1 never captured
  line.push(
    torch.tensor([False, False, True]),
    x=torch.full((1, 2), 3.0),
    rot=torch.zeros(1, 2, 2),
  )
  assert line.read()["x"][:, 0].tolist() == [1.0, 0.0, 2.0]  # env 0 holds its frame
  line.clear(torch.tensor([2]))
  assert line.read()["x"][2].tolist() == [0.0, 0.0]
  assert torch.equal(line.read()["rot"][2], torch.eye(2))
  with pytest.raises(KeyError, match="fields"):
    line.push(due, x=torch.zeros(2, 2))


def test_the_bev_volume_holds_the_ground_going_down_and_reaches_4_m():
  from focusnav.sensors.point_cloud import fuse_point_cloud

  grid = BevGridCfg()
  base = 0.78  # the G1's pelvis above its feet, standing
  slope = [(x, 0.0, -base - x * math.tan(math.radians(22))) for x in (0.5, 1.0, 2.0)]
  stairs = [(0.3 * k + 0.15, 0.0, -base - 0.2 * k) for k in (1, 2, 3)]
  far = [(3.9, 1.5, -base), (3.9, -1.9, 0.5)]
  pts = torch.tensor([slope + stairs + far])
  assert grid.in_bounds(pts).all()
  cloud = fuse_point_cloud(
    pts,
    torch.ones(1, pts.shape[1], dtype=torch.bool),
    torch.zeros(1, 0, 3),
    torch.zeros(1, 0, dtype=torch.bool),
    torch.zeros(1, 3),
    torch.zeros(1),
    grid,
    16,
  )
  assert int(cloud.mask.sum()) == pts.shape[1]  # none cropped away
  assert grid.x_range[1] >= 4.0
