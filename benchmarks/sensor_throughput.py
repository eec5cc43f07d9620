"""Benchmark: LiDAR + depth rays/s vs mj_multiRay; student vs oracle env-steps/s (JSON).

Same as ``focusnav bench sensors``; run ``python benchmarks/sensor_throughput.py``.
"""

import json

import tyro

from focusnav.evaluation.bench_sensors import SensorBenchConfig, bench_sensors

if __name__ == "__main__":
  print(json.dumps(bench_sensors(tyro.cli(SensorBenchConfig)), indent=2))
