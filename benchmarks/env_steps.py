"""Benchmark: env-steps/s of the FocusNav oracle vs mjlab's G1 rough task (JSON).

Same as ``focusnav bench env``; run ``python benchmarks/env_steps.py --json out.json``.
"""

import json

import tyro

from focusnav.evaluation.bench import EnvBenchConfig, bench_env

if __name__ == "__main__":
  print(json.dumps(bench_env(tyro.cli(EnvBenchConfig)), indent=2))
