"""The perception dataset: deterministic from its seed, resumable, splits from
different terrain, labels consistent with the frame, clear errors on bad input."""

import json
import shutil

import numpy as np
import pytest
import torch

from focusnav.perception.dataset import (
  DatasetError,
  check_compatible,
  load_split,
  read_manifest,
  read_shard,
)


def _make(out, **kw):
  from focusnav.workflows.dataset import DatasetConfig, make_dataset

  args = dict(
    scenario="flat-dynamic",
    train_frames=4,
    val_frames=2,
    test_frames=4,
    num_envs=2,
    shard_frames=2,
    num_rows=1,
  )
  cfg = DatasetConfig(out=str(out), **{**args, **kw})
  return make_dataset(cfg)


def _hashes(root):
  m = read_manifest(root)
  return {s: [e["sha256"] for e in m["splits"][s]["shards"]] for s in m["splits"]}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
  return _make(tmp_path_factory.mktemp("ds") / "a")


@pytest.mark.slow
def test_same_seed_same_frames_and_resume_adds_no_duplicates(dataset, tmp_path):
  other = _make(tmp_path / "b")
  assert _hashes(other) == _hashes(dataset)
  assert [len(v) for v in _hashes(dataset).values()] == [2, 1, 2]
  # Interrupt: the last test shard never got written; resuming writes just that one.
  manifest = read_manifest(other)
  last = manifest["splits"]["test"]["shards"].pop()
  (other / "test" / last["file"]).unlink()
  (other / "manifest.json").write_text(json.dumps(manifest))
  _make(tmp_path / "b")
  assert _hashes(other) == _hashes(dataset)
  assert len(load_split(other, "test")) == 4
  different = _make(tmp_path / "c", seed=1, val_frames=0, test_frames=0)
  assert _hashes(different)["train"] != _hashes(dataset)["train"]


@pytest.mark.slow
def test_splits_come_from_different_terrain_and_labels_fit_the_frame(dataset):
  manifest = read_manifest(dataset)
  seeds = [manifest["splits"][s]["terrain_seed"] for s in ("train", "val", "test")]
  assert len(set(seeds)) == 3
  train = load_split(dataset, "train")
  assert len(train) == 4
  frames = train.batch(torch.arange(4))
  layout = manifest["layout"]
  assert frames["cloud"].shape == (4, layout["cloud_points"], 5)
  assert frames["proprio"].shape == (4, layout["proprio_dim"])
  h, w = layout["map_shape"]
  assert frames["traversability"].shape == (4, h, w)
  grid = manifest["grid"]
  (x0, x1), (y0, y1) = grid["x_range"], grid["y_range"]
  wp = frames["waypoints"]
  assert ((wp[..., 0] >= x0) & (wp[..., 0] <= x1)).all()
  assert ((wp[..., 1] >= y0) & (wp[..., 1] <= y1)).all()
  # The waypoints run on traversable cells of the frame's own I_t.
  res = grid["xy_resolution"]
  i = ((wp[..., 0] - x0) / res).long().clamp(0, h - 1)
  j = ((wp[..., 1] - y0) / res).long().clamp(0, w - 1)
  rows = torch.arange(4)[:, None]
  assert frames["traversability"][rows, i, j].mean() > 0.9
  # Valid points lie in the grid; S_m of a perturbed stance is below 1.
  pts = frames["cloud"][..., :3][frames["cloud"][..., 3] > 0.5]
  assert len(pts) > 1000
  assert ((pts[:, 0] >= x0 - 1e-3) & (pts[:, 0] <= x1 + 1e-3)).all()
  assert (frames["stability"] < 1).all() and (frames["stability"] > 0).all()
  # The goal in c_t is 1.5-6 m away (or at the tile edge).
  dist = frames["command"][:, :2].norm(dim=-1)
  assert (dist > 0.3).all() and (dist < 6.01).all()


@pytest.mark.slow
def test_bad_input_is_a_clear_error(dataset, tmp_path):
  bad = tmp_path / "bad"
  shutil.copytree(dataset, bad)
  manifest = read_manifest(bad)
  entry = manifest["splits"]["train"]["shards"][0]
  path = bad / "train" / entry["file"]
  path.write_bytes(path.read_bytes()[:1000])  # truncated
  with pytest.raises(DatasetError, match="shard_00000.npz.*unreadable"):
    load_split(bad, "train")
  path.unlink()
  with pytest.raises(DatasetError, match="shard missing"):
    read_shard(path, entry)
  with pytest.raises(DatasetError, match="another config"):
    _make(bad, test_frames=6)
  grid = dict(manifest["grid"], xy_resolution=0.1)
  with pytest.raises(DatasetError, match="grid"):
    check_compatible(manifest, grid, {}, "model")
  with pytest.raises(DatasetError, match="cloud_points"):
    check_compatible(manifest, manifest["grid"], {"cloud_points": 7}, "model")
  (bad / "manifest.json").write_text("{not json")
  with pytest.raises(DatasetError, match="malformed"):
    load_split(bad, "train")
  with pytest.raises(DatasetError, match="no manifest"):
    load_split(tmp_path / "nothing", "train")
  empty = tmp_path / "empty"
  shutil.copytree(dataset, empty)
  m = read_manifest(empty)
  m["splits"]["val"]["shards"] = []
  (empty / "manifest.json").write_text(json.dumps(m))
  with pytest.raises(DatasetError, match="'val' has no frames"):
    load_split(empty, "val")


def test_stored_dtypes_are_compact():
  from focusnav.perception.dataset import FIELDS, pack_frames, unpack_frames

  b, p = 3, 10
  frames = {
    "cloud": torch.cat(
      [torch.randn(b, p, 3), torch.ones(b, p, 1), torch.zeros(b, p, 1)], -1
    ),
    "proprio": torch.randn(b, 5),
    "command": torch.randn(b, 4),
    "traversability": (torch.rand(b, 4, 4) > 0.5).float(),
    "waypoints": torch.randn(b, 5, 2),
    "stability": torch.rand(b),
    "pose": torch.randn(b, 7),
    "terrain": torch.randint(0, 5, (b, 2)),
  }
  arrays = pack_frames(frames)
  assert {k: v.dtype for k, v in arrays.items()} == {
    k: np.dtype(t) for k, t in FIELDS.items()
  }
  back = unpack_frames(arrays)
  assert torch.equal(back["traversability"], frames["traversability"])
  assert torch.allclose(back["cloud"], frames["cloud"], atol=2e-3 * 4)


def test_a_subset_of_the_training_split_is_its_first_frames(dataset):
  whole = load_split(dataset, "train")
  for n in (1, 2, 3, 4):
    part = load_split(dataset, "train", max_frames=n)
    assert len(part) == n
    for key, value in part.tensors.items():
      assert torch.equal(value, whole.tensors[key][:n]), key
  for bad in (0, 5):
    with pytest.raises(DatasetError, match="the split holds 4"):
      load_split(dataset, "train", max_frames=bad)


@pytest.mark.slow
def test_pretrain_writes_a_checkpoint_and_resumes(dataset, tmp_path):
  from focusnav.io import read_checkpoint_file
  from focusnav.workflows.pretrain import PretrainConfig, run_pretrain

  cfg = PretrainConfig(
    dataset=str(dataset), out=str(tmp_path / "run"), steps=2, batch_size=2, eval_every=2
  )
  metrics = run_pretrain(cfg)
  assert metrics["step"] == 2 and metrics["frames"] == 2
  assert 0.0 <= metrics["traversability_all"]["iou"] <= 1.0
  assert metrics["waypoints"]["ade"] > 0
  cfg.steps, cfg.resume = 4, True
  assert run_pretrain(cfg)["step"] == 4
  ckpt = read_checkpoint_file(tmp_path / "run" / "checkpoint.pt")
  assert [h["step"] for h in ckpt["history"]] == [2, 4]
  assert all(
    k.startswith(
      ("bev.", "traversability.", "patch_embed.", "pe.", "waypoint_predictor.")
    )
    for k in ckpt["perception"]
  )
  with pytest.raises(FileNotFoundError):
    run_pretrain(
      PretrainConfig(dataset=str(dataset), out=str(tmp_path / "none"), resume=True)
    )
  # A resumed run keeps its data: another subset or source set is refused.
  cfg.steps, cfg.train_frames = 6, 2
  with pytest.raises(ValueError, match="train_frames"):
    run_pretrain(cfg)
  # The rare-class recipe runs end to end: focal loss, rotations, dropout, jitter.
  recipe = PretrainConfig(
    dataset=str(dataset), out=str(tmp_path / "focal"), steps=2, batch_size=2,
    eval_every=2, loss="focal", augment_yaw_deg=15.0, drop_source=0.5, jitter_m=0.01,
    lr_schedule="cosine",
  )  # fmt: skip
  assert run_pretrain(recipe)["step"] == 2
  saved = read_checkpoint_file(tmp_path / "focal" / "checkpoint.pt")["config"]
  # A wider perception with the full-resolution skip: a student started from it
  # (--init) or continuing a run of it (--resume) gets the same widths and decoder.
  from dataclasses import replace

  from focusnav.models.policy import StudentPolicy
  from focusnav.perception.pretrain import load_perception, load_pretrained
  from focusnav.workflows.distill import perception_form_of

  skip = PretrainConfig(
    dataset=str(dataset), out=str(tmp_path / "skip"), steps=1, batch_size=2,
    eval_every=1, traversability_skip=True, vfe_channels=12, bev_channels=48,
  )  # fmt: skip
  assert run_pretrain(skip)["step"] == 1
  skip_ckpt = str(tmp_path / "skip" / "checkpoint.pt")
  wide = {
    "vfe_channels": 12, "conv3d_channels": 16, "bev_channels": 48,
    "traversability_skip": True,
  }  # fmt: skip
  assert perception_form_of(None, skip_ckpt) == wide
  narrow = perception_form_of(None, str(tmp_path / "run" / "checkpoint.pt"))
  assert narrow["traversability_skip"] is False and narrow["bev_channels"] == 32
  assert perception_form_of(skip_ckpt, None) == wide  # it keeps its model_cfg
  assert perception_form_of(None, None) == {}
  fitted = load_pretrained(skip_ckpt)[0].cfg  # the dataset's grid and S_p, wide
  state = read_checkpoint_file(skip_ckpt)["perception"]
  assert load_perception(StudentPolicy(fitted), state)  # the widths fit
  with pytest.raises(ValueError, match="shape"):  # a default-width student does not
    load_perception(StudentPolicy(replace(fitted, bev_channels=32)), state)
  skip.steps, skip.resume, skip.bev_channels = 2, True, 32
  with pytest.raises(ValueError, match="bev_channels"):
    run_pretrain(skip)
  assert saved["loss"] == "focal" and saved["augment_yaw_deg"] == 15.0
  assert saved["lr_schedule"] == "cosine"
  with pytest.raises(ValueError, match="unknown lr schedule"):
    run_pretrain(PretrainConfig(dataset=str(dataset), lr_schedule="step"))


@pytest.mark.slow
def test_a_rollout_recorder_writes_the_same_frame_format(tmp_path):
  """Frames read after env steps of any policy (here: zero actions) go into a split
  of the same format, shard by shard."""
  from mjlab.envs import ManagerBasedRlEnv

  from focusnav.io import plain_data
  from focusnav.perception.capture import read_frames
  from focusnav.perception.dataset import FrameWriter
  from focusnav.tasks.nav.env_cfgs import scenario_env_cfg

  cfg = scenario_env_cfg("flat-dynamic", num_envs=2, num_rows=1, student=True)
  cfg.sim.backend = "mujoco-c"
  env = ManagerBasedRlEnv(cfg, device="cpu")
  try:
    env.reset()
    writer = FrameWriter(
      tmp_path / "roll", plain_data(env.cfg.grid), {"policy": "zero"}, shard_frames=4
    )
    action = torch.zeros(env.num_envs, env.action_manager.total_action_dim)
    for _ in range(3):
      env.step(action)
      writer.add(read_frames(env))
    writer.close()
  finally:
    env.close()
  frames = load_split(tmp_path / "roll", "train")
  assert len(frames) == 6
  assert [
    e["frames"] for e in read_manifest(tmp_path / "roll")["splits"]["train"]["shards"]
  ] == [4, 2]
  assert frames.tensors["cloud"].shape[-1] == 5


@pytest.mark.slow  # rolls the pilot out in the flat world, one split
def test_frames_along_pilot_roll_outs_resume_and_refuse_another_config(tmp_path):
  out = tmp_path / "walk"
  kw = dict(driver="pilot", frame_every=3, val_frames=0, test_frames=0,
            train_frames=8, shard_frames=4)  # fmt: skip
  root = _make(out, **kw)
  manifest = read_manifest(root)
  assert manifest["config"]["driver"] == "pilot"
  assert [e["frames"] for e in manifest["splits"]["train"]["shards"]] == [4, 4]
  frames = load_split(root, "train").batch(torch.arange(8))
  # Frames of a walking robot: upright (S_m near 1), sensors returning, moving on.
  pts = frames["cloud"][..., 3] > 0.5
  assert int(pts.sum(-1).min()) > 100
  pose = frames["pose"]
  assert (pose[:, 2] > 0.5).all()  # the base stands
  before = _hashes(root)
  # Interrupt after the first shard: resuming writes the second one again.
  manifest["splits"]["train"]["shards"].pop()
  (root / "manifest.json").write_text(json.dumps(manifest))
  _make(out, **kw)
  assert _hashes(root) == before
  with pytest.raises(DatasetError, match="another config"):
    _make(out, **{**kw, "frame_every": 5})
  with pytest.raises(ValueError, match="unknown driver 'teleport'"):
    _make(tmp_path / "x", driver="teleport")


@pytest.mark.slow  # a 2-step pretraining, then held-out frames along pilot roll-outs
def test_evaluate_perception_on_held_out_frames_from_walking(dataset, tmp_path):
  from focusnav.workflows.evaluate_perception import (
    EvaluatePerceptionConfig,
    evaluate_perception,
  )
  from focusnav.workflows.pretrain import PretrainConfig, run_pretrain

  run = tmp_path / "run"
  run_pretrain(
    PretrainConfig(dataset=str(dataset), out=str(run), steps=2, batch_size=2)
  )
  cfg = EvaluatePerceptionConfig(
    checkpoint=str(run / "checkpoint.pt"),
    scenarios=("flat-dynamic",),
    samples=4,
    num_envs=2,
    driver="pilot",
  )
  report = evaluate_perception(cfg)
  assert report["driver"] == "pilot"
  metrics = report["scenarios"]["flat-dynamic"]
  assert metrics["frames"] == 4
  assert metrics["terrain_seed"] == 1002  # seed 1's test world, never trained on
  frames = run / "heldout" / "flat-dynamic_pilot_seed1_4"
  assert read_manifest(frames)["config"]["driver"] == "pilot"
  assert json.loads((run / "perception_eval.json").read_text())["driver"] == "pilot"
  # A split of an existing dataset instead: here its first 3 training frames.
  own = evaluate_perception(
    EvaluatePerceptionConfig(
      checkpoint=str(run / "checkpoint.pt"), dataset=str(dataset), max_frames=3
    )
  )
  assert own["split"] == "train" and own["scenarios"]["flat-dynamic"]["frames"] == 3
  assert (run / "perception_eval_train.json").is_file()


def test_pilot_frames_are_recorded_at_the_phase_asked_and_a_bad_phase_is_refused(
  monkeypatch, tmp_path
):
  """Steps k = phase, phase + every, ...: a scripted env counts its steps and the
  frames carry that count; an env that ends on a step is left out of it."""
  import focusnav.perception.capture as capture
  from focusnav.workflows import dataset

  class Env:
    num_envs = 2
    k = 0

    def step(self, actions):
      self.k += 1
      done = torch.tensor([False, self.k == 7])
      return None, None, done, torch.zeros(2, dtype=torch.bool), {}

  class Pilot:
    def act(self, obs):
      return None

    def reset(self, done):
      pass

  env = Env()
  monkeypatch.setattr(capture, "read_frames", lambda e: {"step": torch.full((2,), e.k)})
  parts = dataset._pilot_frames(env, Pilot(), 6, 5, lambda n: None, phase=2)
  assert [p["step"].tolist() for p in parts] == [[2, 2], [7], [12, 12], [17, 17]]
  parts = dataset._pilot_frames(Env(), Pilot(), 4, 5, lambda n: None)
  assert [p["step"].tolist() for p in parts] == [[5, 5], [10, 10]]
  with pytest.raises(ValueError, match="frame-phase must be in"):
    _make(tmp_path / "x", driver="pilot", frame_phase=5)
