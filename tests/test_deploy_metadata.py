"""Deploy metadata: read from a built env, carried inside an ONNX file, read back."""

import math

import onnx
import pytest
import torch
from mjlab.envs import ManagerBasedRlEnv

from focusnav.deploy.metadata import (
  DeployMetadata,
  metadata_from_env,
  pattern_hash,
  read_metadata,
  write_metadata,
)
from focusnav.tasks.nav.env_cfgs import DEPTH_SENSOR, LIDAR_SENSOR

pytestmark = pytest.mark.slow  # builds a simulated world


@pytest.fixture(scope="module")
def student_env():
  from conftest import known_scene_cfg

  cfg = known_scene_cfg(num_envs=1, num_obstacles=1, student=True)
  env = ManagerBasedRlEnv(cfg, device="cpu")
  env.reset()
  yield env
  env.close()


def tiny_onnx(path):
  """A one-node ONNX file to carry metadata."""
  node = onnx.helper.make_node("Identity", ["x"], ["y"])
  value = onnx.helper.make_tensor_value_info("x", onnx.TensorProto.FLOAT, [1])
  out = onnx.helper.make_tensor_value_info("y", onnx.TensorProto.FLOAT, [1])
  graph = onnx.helper.make_graph([node], "g", [value], [out])
  onnx.save(onnx.helper.make_model(graph), str(path))
  return path


def test_student_metadata_holds_what_the_env_runs_with(student_env):
  env = student_env
  meta = metadata_from_env(env, "known", "student")
  assert len(meta.joint_names) == 29 == env.action_manager.total_action_dim
  assert meta.control_dt == pytest.approx(0.02) and meta.physics_dt == pytest.approx(
    0.005
  )
  # The action term's own scale and the actuator's gains, joint by joint.
  term = env.action_manager.get_term("joint_pos")
  assert meta.action_scale == pytest.approx(term.scale[0].tolist())
  assert meta.action_offset == pytest.approx(
    env.scene["robot"].data.default_joint_pos[0, term.target_ids].tolist()
  )
  elbow = meta.joint_names.index("left_elbow_joint")
  assert meta.kp[elbow] == pytest.approx(14.2506, rel=1e-4)
  assert meta.kd[elbow] == pytest.approx(0.907223, rel=1e-4)
  assert meta.effort_limit[elbow] == pytest.approx(25.0)
  names = [t.name for t in meta.observations]
  assert names == list(env.observation_manager.active_terms["student"])
  cloud = next(t for t in meta.observations if t.name == "cloud")
  assert cloud.shape == [1536 + 64 * 40, 5]
  lidar, depth = env.scene[LIDAR_SENSOR], env.scene[DEPTH_SENSOR]
  assert meta.lidar["pattern_sha256"] == pattern_hash(lidar.pattern.directions(0))
  assert meta.lidar["rate_hz"] == 10.0 and meta.depth["rate_hz"] == 30.0
  k = meta.depth["intrinsics"]
  fx = 0.5 * 64 / math.tan(0.5 * math.radians(depth.cfg.pattern.fov_h_deg))
  assert k[0][0] == pytest.approx(fx, rel=1e-5) and k[0][2] == pytest.approx(32.0)
  assert meta.mounts["lidar"].xyz == list(lidar.cfg.mount[0])
  assert meta.grid["xy_resolution"] == env.cfg.grid.xy_resolution


def test_oracle_metadata_lists_proprioception_command_and_maps(student_env):
  meta = metadata_from_env(student_env, "known", "oracle")
  groups = {t.group for t in meta.observations}
  assert groups == {"teacher", "maps"}  # the oracle's actor group in a student task
  assert "command" in [t.name for t in meta.observations if t.group == "teacher"]
  maps = next(t for t in meta.observations if t.group == "maps")
  assert maps.shape == [2, *student_env.cfg.grid.map_shape]


def test_round_trip_through_an_onnx_file(student_env, tmp_path):
  meta = metadata_from_env(student_env, "known", "student")
  path = tiny_onnx(tmp_path / "p.onnx")
  write_metadata(path, meta)
  write_metadata(path, meta)  # replaces, does not duplicate
  keys = [p.key for p in onnx.load(str(path)).metadata_props]
  assert keys == ["focusnav"]
  back = read_metadata(path)
  assert back == meta
  assert isinstance(back, DeployMetadata)


def test_a_file_without_metadata_or_of_another_version_is_refused(tmp_path):
  path = tiny_onnx(tmp_path / "bare.onnx")
  with pytest.raises(ValueError, match="no focusnav deploy metadata"):
    read_metadata(path)
  with pytest.raises(FileNotFoundError):
    read_metadata(tmp_path / "missing.onnx")
  with pytest.raises(ValueError, match="format 99"):
    DeployMetadata.from_json('{"format_version": 99}')
  with pytest.raises(ValueError, match="not JSON"):
    DeployMetadata.from_json("{")
  with pytest.raises(ValueError, match="missing"):
    DeployMetadata.from_json('{"format_version": 2, "task": "t"}')


def test_mismatched_lengths_are_refused(student_env):
  meta = metadata_from_env(student_env, "known", "student")
  meta.kp = meta.kp[:-1]
  with pytest.raises(ValueError, match="kp has 28 entries for 29 joints"):
    DeployMetadata.from_json(meta.to_json())
  assert torch.isfinite(torch.tensor(meta.kd)).all()
