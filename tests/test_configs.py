"""Configs are plain data, and the one grid reaches everything that uses it."""

import dataclasses

import pytest
import torch
import yaml
from mjlab.tasks.registry import load_env_cfg

from focusnav.io import plain_data, write_yaml
from focusnav.tasks.nav import STUDENT_ROUGH
from focusnav.tasks.nav.env_cfgs import LIDAR_SENSOR


def test_plain_data_refuses_a_runtime_object_naming_the_field():
  @dataclasses.dataclass
  class Holder:
    table: object

  with pytest.raises(TypeError, match=r"cfg\.table: Tensor"):
    plain_data(Holder(torch.zeros(3)))
  assert plain_data({"a": (1, 2.5, None), "f": len, "s": slice(None)}) == {
    "a": [1, 2.5, None],
    "f": "builtins.len",
    "s": "slice(None, None, None)",
  }


def test_student_task_config_writes_plain_yaml(tmp_path):
  cfg = load_env_cfg(STUDENT_ROUGH)
  text = write_yaml(cfg, tmp_path / "env.yaml").read_text()
  assert "!!" not in text and len(text.encode()) < 100_000
  data = yaml.safe_load(text)
  assert data["grid"]["x_range"] == [-1.0, 4.0]
  lidar = next(s for s in data["scene"]["sensors"] if s["name"] == LIDAR_SENSOR)
  assert lidar["pattern"]["rays_per_frame"] == 20_000


def test_a_grid_flag_reaches_the_maps_the_crop_and_the_lidar():
  from focusnav.cli import _parse_task_config
  from focusnav.workflows.train import TrainConfig

  _, cfg = _parse_task_config(
    [STUDENT_ROUGH, "--env.grid.x-range", "(-1, 5)"], "train", TrainConfig, play=False
  )
  grid = cfg.env.grid
  assert grid.x_range == (-1.0, 5.0) and grid.map_shape == (48, 32)
  lidar = next(s for s in cfg.env.scene.sensors if s.name == LIDAR_SENSOR)
  assert lidar.grid is grid
  assert lidar.cloud_radius == pytest.approx(grid.reach + 1.0)
  assert grid.reach == pytest.approx((5**2 + 2**2) ** 0.5)


def test_atomic_writes_leave_no_temporary_file_and_the_usual_mode(tmp_path):
  import os

  from focusnav.io import atomic_path, write_json

  path = write_json({"a": 1}, tmp_path / "out" / "r.json")
  assert path.read_text() == '{\n  "a": 1\n}\n'
  mask = os.umask(0)
  os.umask(mask)
  assert (path.stat().st_mode & 0o777) == 0o666 & ~mask
  with pytest.raises(RuntimeError):
    with atomic_path(tmp_path / "out" / "r.json") as tmp:
      tmp.write_text("half")
      raise RuntimeError("crash while writing")
  assert path.read_text() == '{\n  "a": 1\n}\n'  # the old file stays whole
  assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["r.json"]


def test_protocol_v2_in_every_task_and_scenario():
  """Foot friction U[0.5, 1.25] and the v2 time budget in training and evaluation
  configs alike; every task's metrics see the terminal state."""
  from mjlab.tasks.registry import list_tasks, load_env_cfg

  import focusnav.tasks  # noqa: F401  (registers the tasks)
  from focusnav.protocol import FOOT_FRICTION_RANGE, SPEED_RANGE, TIME_SLACK
  from focusnav.tasks.nav.env_cfgs import (
    GOAL,
    distillation_env_cfg,
    scenario_env_cfg,
    student_env_cfg,
  )
  from focusnav.terrains.presets import SCENARIOS

  assert FOOT_FRICTION_RANGE == (0.5, 1.25) and SPEED_RANGE == (0.4, 0.6)
  cfgs = {t: load_env_cfg(t) for t in list_tasks() if t.startswith("FocusNav")}
  assert len(cfgs) >= 8
  cfgs.update({f"scenario {n}": scenario_env_cfg(n) for n in SCENARIOS})
  cfgs["student flat"] = student_env_cfg("flat")
  cfgs["distillation"] = distillation_env_cfg(student_env_cfg("flat"), True, True)
  for name, cfg in cfgs.items():
    friction = cfg.events["foot_friction"].params["ranges"]
    assert tuple(friction) == FOOT_FRICTION_RANGE, name
    goal = cfg.commands[GOAL]
    assert tuple(goal.speed_range) == SPEED_RANGE and goal.time_slack == TIME_SLACK
    assert goal.turn_rate == 1.0, name
    assert "goal_terminal_state" in cfg.recorders, name
