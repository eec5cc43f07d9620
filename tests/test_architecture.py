"""The package's import structure: no circles between modules or folders, the CLI
imported by nothing, pure code free of the simulator layers (read from the source
with ``ast``, imports inside functions included)."""

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "src" / "focusnav"

PURE = (
  "focusnav.grid",
  "focusnav.cloud_layout",
  "focusnav.geom_groups",
  "focusnav.stability",
  "focusnav.io",
  "focusnav.sensors.lidar_pattern",
  "focusnav.sensors.pinhole",
  "focusnav.sensors.noise",
  "focusnav.sensors.point_cloud",
  "focusnav.sensors.map_pattern",
  "focusnav.sensors.delay_line",
  "focusnav.sensors.mount",
  "focusnav.obstacles.trajectories",
  "focusnav.deploy.controller",
  "focusnav.deploy.episode_metrics",
  "focusnav.deploy.safety",
  "focusnav.deploy.robot",
  "focusnav.deploy.unitree",
  "focusnav.deploy.sources",
  "focusnav.deploy.loop",
  "focusnav.deploy.g1",
  "focusnav.deploy.prior_controller",
  "focusnav.models",
  "focusnav.planning",
  "focusnav.perception.dataset",
  "focusnav.perception.metrics",
  "focusnav.perception.pretrain",
  "focusnav.perception.losses",
  "focusnav.perception.augment",
  "focusnav.evaluation.episodes",
  "focusnav.evaluation.table",
  "focusnav.evaluation.records",
  "focusnav.evaluation.analysis",
  "focusnav.evaluation.fig11",
  "focusnav.evaluation.report",
  "focusnav.locomotion.prior",
  "focusnav.locomotion.pilot",
  "focusnav.prior_contract",
)
"""Modules (and packages) that must not import the simulator layers."""

SIMULATOR = ("mjlab", "mujoco", "mujoco_warp", "warp", "focusnav.sim", "focusnav.tasks")


def _modules() -> dict[str, Path]:
  out = {}
  for path in PKG.rglob("*.py"):
    parts = list(path.relative_to(PKG.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
      parts = parts[:-1]
    out[".".join(parts)] = path
  return out


MODULES = _modules()


def _imports(path: Path) -> set[str]:
  """Every absolute module name imported anywhere in the file (``from pkg import
  mod`` counts as importing ``pkg.mod``, ``from mod import name`` as ``mod``)."""
  names = set()
  for node in ast.walk(ast.parse(path.read_text())):
    if isinstance(node, ast.Import):
      names.update(a.name for a in node.names)
    elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
      for a in node.names:
        full = f"{node.module}.{a.name}"
        names.add(full if full in MODULES else node.module)
  return names


def _own(name: str) -> str | None:
  """The focusnav module a dotted import name refers to (None outside the package)."""
  while name and name not in MODULES:
    name = name.rpartition(".")[0]
  return name or None


def _graph() -> dict[str, set[str]]:
  return {
    m: {o for o in map(_own, _imports(p)) if o and o != m} for m, p in MODULES.items()
  }


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
  """Strongly connected components of more than one node (Tarjan)."""
  index, low, stack, on, out = {}, {}, [], set(), []

  def visit(v):
    index[v] = low[v] = len(index)
    stack.append(v)
    on.add(v)
    for w in graph.get(v, ()):
      if w not in index:
        visit(w)
        low[v] = min(low[v], low[w])
      elif w in on:
        low[v] = min(low[v], index[w])
    if low[v] == index[v]:
      comp = []
      while True:
        w = stack.pop()
        on.discard(w)
        comp.append(w)
        if w == v:
          break
      if len(comp) > 1:
        out.append(sorted(comp))

  for v in graph:
    if v not in index:
      visit(v)
  return out


def _folder(module: str) -> str:
  return ".".join(module.split(".")[:2])


def test_cycle_finder_finds_a_cycle():
  assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_circle_between_modules():
  assert _cycles(_graph()) == []


def test_no_circle_between_folders():
  folders: dict[str, set[str]] = {}
  for m, deps in _graph().items():
    folders.setdefault(_folder(m), set()).update(
      _folder(d) for d in deps if _folder(d) != _folder(m)
    )
  assert _cycles(folders) == []


def test_nothing_imports_the_cli():
  users = [m for m, deps in _graph().items() if "focusnav.cli" in deps]
  assert users == []


def test_pure_code_imports_no_simulator_layer():
  bad = []
  for m, path in MODULES.items():
    if any(m == p or m.startswith(p + ".") for p in PURE):
      for name in _imports(path):
        if any(name == s or name.startswith(s + ".") for s in SIMULATOR):
          bad.append((m, name))
  assert bad == []


def test_layers_point_one_way():
  graph = _graph()
  sensors_to_models = [
    (m, d)
    for m, ds in graph.items()
    for d in ds
    if m.startswith("focusnav.sensors") and d.startswith("focusnav.models")
  ]
  models_to_learning = [
    (m, d)
    for m, ds in graph.items()
    for d in ds
    if m.startswith("focusnav.models") and d.startswith("focusnav.learning")
  ]
  assert sensors_to_models == [] and models_to_learning == []


def test_the_deploy_runtime_loads_without_mjlab_or_warp():
  """The sim2sim runtime, the controller, the G1 adapter and the simulated G1 behind
  DDS import mujoco, onnxruntime and the pure modules only: checked in a fresh
  interpreter."""
  import subprocess
  import sys

  code = (
    "import sys\n"
    "import focusnav.deploy.sim2sim, focusnav.deploy.controller\n"
    "import focusnav.deploy.scene, focusnav.deploy.episode_metrics\n"
    "import focusnav.deploy.g1, focusnav.deploy.prior_controller\n"
    "import focusnav.deploy.dds_bridge, focusnav.deploy.loop\n"
    "bad = [m for m in sys.modules if m.split('.')[0] in ('mjlab', 'warp', 'mujoco_warp')"
    " or m.startswith(('focusnav.sim', 'focusnav.tasks', 'focusnav.workflows'))]\n"
    "print(bad)\n"
  )
  out = subprocess.run(
    [sys.executable, "-c", code], capture_output=True, text=True, check=True
  )
  assert out.stdout.strip() == "[]"


def test_results_hold_outputs_only():
  """No code under results/ (outputs, not programs), and nothing in the package
  imports from there."""
  root = PKG.parents[1] / "results"
  scripts = sorted(str(p.relative_to(root)) for p in root.rglob("*.py"))
  assert scripts == []
  users = [
    m
    for m, path in MODULES.items()
    if any(n.startswith("results") for n in _imports(path))
  ]
  assert users == []
