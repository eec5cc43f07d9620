"""``focusnav bench``: measured figures as JSON, each against a baseline run in the
same process (ratios, not absolute times). Benchmarks are not tests: they time, and
report; ``docs/benchmarks.md`` says what each column means."""

BENCHES: dict[str, tuple[str, str, str, str]] = {
  "env": (
    "focusnav.bench.env",
    "EnvBenchConfig",
    "bench_env",
    "env-steps/s of the oracle task next to mjlab's G1 rough task",
  ),
  "sensors": (
    "focusnav.bench.sensors",
    "SensorBenchConfig",
    "bench_sensors",
    "LiDAR + depth rays/s next to mj_multiRay; student vs oracle env-steps/s",
  ),
  "backend": (
    "focusnav.bench.backend",
    "BackendBenchConfig",
    "bench_backend",
    "oracle env-steps/s on MuJoCo Warp and MuJoCo C, and C physics alone",
  ),
  "policy": (
    "focusnav.bench.policy",
    "PolicyBenchConfig",
    "bench_policy",
    "student latency, parameters and batch throughput of the four variants",
  ),
  "planner": (
    "focusnav.bench.planner",
    "PlannerBenchConfig",
    "bench_planner",
    "planned envs/s of the waypoint planner; its share of the student step",
  ),
  "distill": (
    "focusnav.bench.distill",
    "DistillBenchConfig",
    "bench_distill",
    "DAgger roll-out env-steps/s and update samples/s next to the env alone",
  ),
  "distill-env": (
    "focusnav.bench.distill_env",
    "DistillEnvBenchConfig",
    "bench_distill_env",
    "the student env with all its groups next to what a distillation reads",
  ),
  "pilot": (
    "focusnav.bench.pilot",
    "PilotBenchConfig",
    "bench_pilot",
    "the pilot's share of the oracle env step (C backend); the prior's top speed",
  ),
  "sim2sim": (
    "focusnav.bench.sim2sim",
    "Sim2SimBenchConfig",
    "bench_sim2sim",
    "real-time factors of the plain-MuJoCo runtime: mj_multiRay sensors, loop",
  ),
}
"""Name -> (module, config class, function, what it measures); imported when run."""
