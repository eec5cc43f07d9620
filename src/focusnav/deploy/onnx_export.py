"""ONNX export of the deterministic student step.

Waypoints are decoded for N fixed steps, the gate is thresholded (p_1 > 0.5) and the
GRU state is an explicit input and output, so a deployment loop owns the recurrence.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import onnx
import torch
from torch import nn

from focusnav.models.policy import StudentInput, StudentPolicy

INPUT_NAMES = ("points", "mask", "source", "proprio", "command", "hidden")
"""points [B, P, 3] float32, mask [B, P] bool, source [B, P] int64 (0 LiDAR, 1 depth),
proprio [B, S], command [B, 4], hidden [B, H] float32."""


class InferenceStep(nn.Module):
  """The student's inference path as a plain tensor function, for export."""

  def __init__(self, policy: StudentPolicy) -> None:
    super().__init__()
    self.policy = policy
    self.output_names = ["actions", "hidden_out"]
    if policy.cfg.uses_waypoints:
      self.output_names.append("waypoints")
    if policy.cfg.uses_gate:
      self.output_names.append("gate")

  def forward(
    self,
    points: torch.Tensor,
    mask: torch.Tensor,
    source: torch.Tensor,
    proprio: torch.Tensor,
    command: torch.Tensor,
    hidden: torch.Tensor,
  ) -> tuple[torch.Tensor, ...]:
    out = self.policy(StudentInput(points, mask, source, proprio, command), hidden)
    result = [out.actions, out.hidden]
    if out.waypoints is not None:
      result.append(out.waypoints.waypoints)
    if out.gate is not None:
      result.append(out.gate)
    return tuple(result)


def example_inputs(policy: StudentPolicy, batch: int = 1, num_points: int = 4096):
  """Inputs of the exported graph (a random cloud inside the BEV grid)."""
  cfg = policy.cfg
  g = cfg.grid
  lo = torch.tensor([g.x_range[0], g.y_range[0], g.z_range[0]])
  hi = torch.tensor([g.x_range[1], g.y_range[1], g.z_range[1]])
  gen = torch.Generator().manual_seed(0)
  points = lo + (hi - lo) * torch.rand(batch, num_points, 3, generator=gen)
  return (
    points,
    torch.rand(batch, num_points, generator=gen) > 0.1,
    (torch.rand(batch, num_points, generator=gen) > 0.5).long(),
    torch.randn(batch, cfg.proprio_dim, generator=gen),
    torch.randn(batch, cfg.command_dim, generator=gen),
    torch.zeros(batch, policy.policy.hidden_size),
  )


def export_onnx(
  policy: StudentPolicy, path: str | Path, num_points: int = 4096
) -> Path:
  """Write the inference step to ``path`` (batch and point count are dynamic axes)."""
  step = InferenceStep(policy)
  path = Path(path)
  path.parent.mkdir(parents=True, exist_ok=True)
  # Batch 2: a traced size-1 dimension would become a constant.
  args = example_inputs(policy, 2, num_points)
  dynamic = {name: {0: "batch"} for name in INPUT_NAMES}
  for name in ("points", "mask", "source"):
    dynamic[name] = {0: "batch", 1: "points"}
  tmp = path.with_suffix(path.suffix + ".tmp")
  was_training = policy.training
  step.eval()
  with torch.no_grad(), warnings.catch_warnings():
    # The exporter's own deprecation and axis-naming notices; nothing to act on here.
    warnings.simplefilter("ignore", (FutureWarning, UserWarning, DeprecationWarning))
    # The tracer's notice on the attention's head size (a fixed model dimension).
    warnings.simplefilter("ignore", torch.jit.TracerWarning)
    # The TorchScript exporter: 1.2 s a student on a 2-core CPU against 28 s for the
    # dynamo one, with the same outputs (5e-7 apart, as check_onnx measures).
    torch.onnx.export(
      step,
      args,
      str(tmp),
      input_names=list(INPUT_NAMES),
      output_names=step.output_names,
      dynamic_axes=dynamic,
      opset_version=18,
      dynamo=False,
    )
  # Its intermediate shape annotations (and those of the scatter-max's If branches)
  # name the traced sizes, which onnxruntime warns about at other sizes every step:
  # keep only the graph's inputs' and outputs' own.
  model = onnx.load(str(tmp))
  _drop_inner_shapes(model.graph, top=True)
  if policy.cfg.head == "prior":  # weights derived from holosoma's (Apache-2.0)
    from focusnav.models.prior_head import NOTICE

    onnx.helper.set_model_props(model, {"notice": NOTICE})
  onnx.save(model, str(tmp))
  policy.train(was_training)
  tmp.replace(path)
  return path


def _drop_inner_shapes(graph, top: bool) -> None:
  del graph.value_info[:]
  if not top:
    for out in graph.output:
      out.type.tensor_type.ClearField("shape")
  for node in graph.node:
    for attr in node.attribute:
      if attr.type == onnx.AttributeProto.GRAPH:
        _drop_inner_shapes(attr.g, top=False)


def check_onnx(
  policy: StudentPolicy, path: str | Path, num_points: int = 4096
) -> float:
  """Max abs difference between onnxruntime and torch on example inputs (batch 2)."""
  import onnxruntime as ort

  session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
  args = example_inputs(policy, 2, num_points)
  feeds = {i.name: a.numpy() for i, a in zip(session.get_inputs(), args, strict=True)}
  outs = session.run(None, feeds)
  was_training = policy.training
  with torch.no_grad():
    ref = InferenceStep(policy.eval())(*args)
  policy.train(was_training)
  return max(float(abs(o - r.numpy()).max()) for o, r in zip(outs, ref, strict=True))
