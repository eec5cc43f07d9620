"""Student latency and throughput for the four variants, in one run (JSON).

Latency is one whole student step at batch 1 on one CPU thread, from the padded point
cloud to the action (voxelisation included), in torch eager and in onnxruntime.
Throughput is one torch forward at a large batch on all threads.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from focusnav.bench.common import finish, median_seconds


@dataclass
class PolicyBenchConfig:
  """Per-step latency, parameters and batch throughput of each student variant."""

  num_points: int = 4096
  """Points per cloud P (padded; 90 % valid)."""
  repeats: int = 200
  """Timed batch-1 steps per variant and runtime (median reported)."""
  batch: int = 4096
  """Batch of the throughput measurement."""
  methods: tuple[str, ...] = ("focusnav", "wgsca_only", "pgca", "gallant")
  init: str | None = None
  """A ``focusnav pretrain`` checkpoint: every variant takes its perception's form
  (channels, skip: ``PERCEPTION_FORM``), as a student started from it does; Gallant
  at the default form is timed too, as the baseline the budget names."""
  json: str | None = None
  """Write the result to this file."""


def _median_ms(fn, repeats: int) -> float:
  return 1e3 * median_seconds(fn, repeats, warmup=max(5, repeats // 10))


def _bench_one(
  method: str, cfg: PolicyBenchConfig, tmp: Path, form: dict | None = None
) -> dict:
  import onnxruntime as ort
  import torch

  from focusnav.deploy.onnx_export import InferenceStep, example_inputs, export_onnx
  from focusnav.models import StudentModelCfg, StudentPolicy
  from focusnav.models.config import num_parameters

  torch.manual_seed(0)
  policy = StudentPolicy(StudentModelCfg(method=method, **(form or {}))).eval()
  step = InferenceStep(policy)
  args = example_inputs(policy, 1, cfg.num_points)

  threads = torch.get_num_threads()
  torch.set_num_threads(1)
  try:
    with torch.inference_mode():
      torch_ms = _median_ms(lambda: step(*args), cfg.repeats)
  finally:
    torch.set_num_threads(threads)

  name = f"{method}_at_form" if form else method
  path = export_onnx(policy, tmp / f"{name}.onnx", cfg.num_points)
  options = ort.SessionOptions()
  options.intra_op_num_threads = 1
  options.inter_op_num_threads = 1
  session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
  feeds = {i.name: a.numpy() for i, a in zip(session.get_inputs(), args, strict=True)}
  onnx_ms = _median_ms(lambda: session.run(None, feeds), cfg.repeats)

  big = example_inputs(policy, cfg.batch, cfg.num_points)
  with torch.inference_mode():
    step(*example_inputs(policy, 8, cfg.num_points))
    t = time.perf_counter()
    step(*big)
    rate = cfg.batch / (time.perf_counter() - t)
  return {
    "params": num_parameters(policy),
    "torch_ms": round(torch_ms, 3),
    "onnx_ms": round(onnx_ms, 3),
    f"batch{cfg.batch}_samples_per_s": round(rate, 1),
  }


def bench_policy(cfg: PolicyBenchConfig, progress=print) -> dict:
  """``{method: {params, torch_ms, onnx_ms, batch4096_samples_per_s}}`` plus context
  (with ``init``: ``gallant_default`` and FocusNav's ratio to it)."""
  import onnxruntime
  import torch

  from focusnav.perception.pretrain import pretrained_form

  form = pretrained_form(cfg.init) if cfg.init else {}
  result: dict = {}
  with tempfile.TemporaryDirectory() as tmp:
    for method in cfg.methods:
      progress(f"[bench policy] {method} ...")
      result[method] = _bench_one(method, cfg, Path(tmp), form)
    if form and "focusnav" in result:
      progress("[bench policy] gallant at the default perception ...")
      result["gallant_default"] = _bench_one("gallant", cfg, Path(tmp))
  if "focusnav" in result and "gallant" in result:
    result["focusnav_over_gallant_onnx"] = round(
      result["focusnav"]["onnx_ms"] / result["gallant"]["onnx_ms"], 3
    )
  if "gallant_default" in result:
    result["focusnav_over_default_gallant_onnx"] = round(
      result["focusnav"]["onnx_ms"] / result["gallant_default"]["onnx_ms"], 3
    )
  result["perception_form"] = form or "default"
  result["num_points"] = cfg.num_points
  result["torch"] = torch.__version__
  result["onnxruntime"] = onnxruntime.__version__
  return finish(result, cfg.json)
