"""Every registered task builds and steps on each physics backend."""

import pytest
import torch
from mjlab.envs import ManagerBasedRlEnv
from mjlab.tasks.registry import load_env_cfg

from focusnav.tasks.nav import ORACLE_CROWD, ORACLE_FLAT, ORACLE_ROUGH, STUDENT_ROUGH

_EVERY_TASK = [
  (task, play, backend)
  for task in (ORACLE_FLAT, ORACLE_ROUGH, STUDENT_ROUGH)
  for play in (False, True)
  for backend in ("warp", "mujoco-c")
] + [(ORACLE_CROWD, False, "mujoco-c")]  # the rough world's code plus crowd tiles


@pytest.mark.slow
@pytest.mark.parametrize(("task", "play", "backend"), _EVERY_TASK)
def test_every_task_steps_without_nan(task, play, backend):
  cfg = load_env_cfg(task, play=play)
  cfg.scene.num_envs = 2
  cfg.scene.terrain.terrain_generator.num_rows = 1
  cfg.scene.terrain.max_init_terrain_level = 0
  cfg.sim.backend = backend
  env = ManagerBasedRlEnv(cfg, device="cpu")
  try:
    obs, _ = env.reset()
    h, w = cfg.grid.map_shape
    assert obs["maps"].shape == (2, 2, h, w)
    for _ in range(5):
      obs, rew, *_ = env.step(
        torch.zeros(env.num_envs, env.action_manager.total_action_dim)
      )
      flat = [v for v in obs.values() if isinstance(v, torch.Tensor)]
      flat += [t for v in obs.values() if isinstance(v, dict) for t in v.values()]
      assert all(torch.isfinite(t).all() for t in flat) and torch.isfinite(rew).all()
    for group, dims in env.observation_manager.group_obs_dim.items():
      if isinstance(obs[group], torch.Tensor):
        assert obs[group].shape[1:] == torch.Size(dims)
  finally:
    env.close()


def _scenarios():
  from focusnav.terrains.presets import SCENARIOS

  return list(SCENARIOS)


@pytest.mark.slow
@pytest.mark.parametrize("name", _scenarios())
def test_every_scenario_builds_steps_and_draws(name, tmp_path):
  import matplotlib.image as mpimg

  from focusnav.tasks.nav.env_cfgs import scenario_env_cfg
  from focusnav.terrains.presets import SCENARIOS
  from focusnav.workflows.view_scenario import ViewScenarioConfig, view_scenario

  cfg = scenario_env_cfg(name)
  sc = SCENARIOS[name]
  moving = [k for k in cfg.scene.entities if k.startswith("obstacle_")]
  assert len(moving) == sc.moving_obstacles
  people = [k for k in cfg.scene.entities if k.startswith("person_")]
  assert len(people) == (12 if name == "crowd" else 0)
  assert all(cfg.scene.entities[k].shape == "cylinder" for k in people)
  png = view_scenario(
    name,
    ViewScenarioConfig(seconds=0.1, out=str(tmp_path / "s.png"), backend="mujoco-c"),
  )
  image = mpimg.imread(png)
  assert image.shape[0] > 400 and image.shape[1] > 400


@pytest.mark.slow
def test_crowd_tiles_wake_their_people_and_park_the_rest():
  """A training world with crowd tiles (``crowd=True``): envs on a crowd tile have as
  many people walking as the tile holds (8-16 over the difficulty) and the other
  moving obstacles parked; envs elsewhere have the people parked and the obstacles
  out."""
  from mjlab.envs import ManagerBasedRlEnv

  from focusnav.obstacles.moving import PARK_Z
  from focusnav.tasks.nav.env_cfgs import GOAL, oracle_env_cfg

  # Training layout: one column per sub-terrain, so a tile's column names its kind.
  cfg = oracle_env_cfg("flat", num_obstacles=2, num_rows=2, crowd=True)
  cfg.scene.num_envs = 6
  cfg.sim.backend = "mujoco-c"
  people = [k for k in cfg.scene.entities if k.startswith("person_")]
  assert len(people) == 16
  env = ManagerBasedRlEnv(cfg, device="cpu")
  try:
    env.reset()
    command = env.command_manager.get_term(GOAL)
    size = command.crowd_size(torch.arange(env.num_envs))
    names = list(cfg.scene.terrain.terrain_generator.sub_terrains)
    on_crowd = torch.tensor(
      [names[int(t)] == "crowd" for t in env.scene.terrain.terrain_types]
    )
    assert on_crowd.any() and (~on_crowd).any()
    assert ((size >= 8) & (size <= 16))[on_crowd].all()
    assert (size[~on_crowd] == 0).all()
    out = {n: env.scene[n].pos_w[:, 2] > PARK_Z + 1 for n in (*people, "obstacle_0")}
    walking = torch.stack([out[n] for n in people]).sum(0)
    assert torch.equal(walking, size)
    assert torch.equal(out["obstacle_0"], ~on_crowd)
  finally:
    env.close()
