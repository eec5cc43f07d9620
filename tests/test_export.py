"""ONNX export of the student's inference step and student checkpoints."""

import numpy as np
import onnxruntime as ort
import pytest
import torch

from focusnav.cli import main
from focusnav.deploy.onnx_export import (
  InferenceStep,
  check_onnx,
  example_inputs,
  export_onnx,
)
from focusnav.io import CheckpointMismatchError
from focusnav.models import METHODS, StudentModelCfg, StudentPolicy
from focusnav.models.checkpoint import load_student, save_student


@pytest.mark.slow  # runs the ONNX exporter for each variant
@pytest.mark.parametrize("method", METHODS)
def test_onnx_matches_torch_and_survives_an_empty_cloud(method, tmp_path, request):
  if method == "focusnav":  # the session's export (seed 0, 512 points)
    policy, _, path = request.getfixturevalue("focusnav_onnx")
  else:
    torch.manual_seed(0)
    policy = StudentPolicy(StudentModelCfg(method=method))
    path = export_onnx(policy, tmp_path / f"{method}.onnx", num_points=512)
  assert policy.training  # export leaves the caller's mode alone
  assert check_onnx(policy, path, num_points=300) <= 1e-4  # another P than exported
  session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
  args = list(example_inputs(policy, 3, 256))
  args[1] = torch.zeros_like(args[1])  # fully masked cloud
  args[5] = torch.randn_like(args[5])  # a running GRU state
  outs = session.run(
    None, {i.name: a.numpy() for i, a in zip(session.get_inputs(), args, strict=True)}
  )
  assert all(np.isfinite(o).all() for o in outs)
  with torch.no_grad():
    ref = InferenceStep(policy.eval())(*args)
  for o, r in zip(outs, ref, strict=True):
    np.testing.assert_allclose(o, r.numpy(), atol=1e-4)
  assert outs[0].shape == (3, 29) and outs[1].shape == (3, 128)


def test_checkpoint_of_another_variant_or_size_is_refused(tmp_path):
  path = tmp_path / "student.pt"
  save_student(StudentPolicy(StudentModelCfg(method="gallant")), path)
  with pytest.raises(
    CheckpointMismatchError, match="'gallant' student, not 'focusnav'"
  ):
    load_student(path, StudentModelCfg(method="focusnav"))
  with pytest.raises(
    CheckpointMismatchError, match="d_model: checkpoint 64, asked 128"
  ):
    load_student(path, StudentModelCfg(method="gallant", d_model=128))
  assert load_student(path).cfg.method == "gallant"
  # A state dict edited behind the config's back is caught tensor by tensor.
  data = torch.load(path, weights_only=False)
  data["model_state_dict"]["policy.head.2.weight"] = torch.zeros(12, 128)
  torch.save(data, path)
  with pytest.raises(
    CheckpointMismatchError, match=r"policy.head.2.weight.*\(12, 128\)"
  ):
    load_student(path, StudentModelCfg(method="gallant"))
  with pytest.raises(FileNotFoundError):
    load_student(tmp_path / "missing.pt")


def test_export_takes_the_checkpoints_own_sizes_and_checks_those_asked(tmp_path):
  """A student built away from the defaults (a distilled one's traversability skip)
  exports with its own config; a size asked for that it lacks is refused."""
  from focusnav.io import read_checkpoint_file
  from focusnav.workflows.export import _asked_cfg

  path = tmp_path / "skip.pt"
  save_student(
    StudentPolicy(StudentModelCfg(method="gallant", traversability_skip=True)), path
  )
  data = read_checkpoint_file(path)

  def load(asked):
    return load_student(path, _asked_cfg(data, asked))

  policy = load(StudentModelCfg(method="gallant"))
  assert policy.cfg.traversability_skip
  with pytest.raises(CheckpointMismatchError, match="d_model: checkpoint 64, asked 32"):
    load(StudentModelCfg(method="gallant", d_model=32))
  with pytest.raises(CheckpointMismatchError, match="'gallant' student, not 'pgca'"):
    load(StudentModelCfg(method="pgca"))


@pytest.mark.slow  # runs the ONNX exporter
def test_export_cli(tmp_path, capsys):
  path = tmp_path / "gallant.pt"
  policy = StudentPolicy(StudentModelCfg(method="gallant"))  # the quickest export
  save_student(policy, path)
  main(["export", "--method", "gallant", "--checkpoint", str(path), "--task", ""])
  out = capsys.readouterr().out
  assert "wrote" in out and (tmp_path / "gallant.onnx").is_file()
  diff = float(out.rsplit("diff", 1)[1])
  assert diff <= 1e-4
  with pytest.raises(SystemExit) as exc:
    main(["export", "--method", "pgca", "--checkpoint", str(path)])
  assert exc.value.code == 1
  assert "'gallant' student, not 'pgca'" in capsys.readouterr().out


@pytest.mark.slow  # builds the student's world once for its metadata
def test_export_carries_the_deploy_metadata(tmp_path):
  from focusnav.deploy.metadata import read_metadata
  from focusnav.workflows.export import ExportConfig, run_export

  path = tmp_path / "g.pt"
  save_student(StudentPolicy(StudentModelCfg(method="gallant")), path)
  out, diff = run_export(
    ExportConfig(checkpoint=str(path), method="gallant", num_points=256)
  )
  assert diff <= 1e-4
  meta = read_metadata(out)
  assert meta.task == "FocusNav-Student-Rough-Unitree-G1" and meta.policy == "student"
  assert len(meta.joint_names) == 29 and meta.lidar and meta.depth
  with pytest.raises(ValueError, match="unknown task"):
    run_export(ExportConfig(checkpoint=str(path), method="gallant", task="Nope"))
