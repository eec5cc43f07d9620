"""Benchmark: student latency (torch, onnxruntime), params and throughput (JSON).

Same as ``focusnav bench policy``; run ``python benchmarks/policy_latency.py --json out.json``.
"""

import json

import tyro

from focusnav.evaluation.bench_policy import PolicyBenchConfig, bench_policy

if __name__ == "__main__":
  print(json.dumps(bench_policy(tyro.cli(PolicyBenchConfig)), indent=2))
