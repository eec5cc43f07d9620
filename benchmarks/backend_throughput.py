"""Benchmark: oracle env-steps/s on MuJoCo Warp and MuJoCo C, and C physics alone (JSON).

Same as ``focusnav bench backend``; run ``python benchmarks/backend_throughput.py``.
"""

import json

import tyro

from focusnav.evaluation.bench_backend import BackendBenchConfig, bench_backend

if __name__ == "__main__":
  print(json.dumps(bench_backend(tyro.cli(BackendBenchConfig)), indent=2))
