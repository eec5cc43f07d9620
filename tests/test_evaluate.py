"""``focusnav evaluate``: episode plans, the harness with scripted policies of known
outcome, records, resume and the table writers."""

import json
import math

import numpy as np
import pytest
import torch

from focusnav.evaluation.episodes import EpisodePlan
from focusnav.evaluation.harness import num_tiles, run_episodes
from focusnav.evaluation.policies import (
  FallAtStep,
  OnnxStudentPolicy,
  StandStill,
  StudentTorchPolicy,
  TeleportToGoal,
  load_policy,
)
from focusnav.evaluation.records import RecordWriter, read_records
from focusnav.evaluation.table import (
  summarize,
  table_csv,
  table_latex,
  table_markdown,
  with_paper_reference,
)
from focusnav.io import CheckpointMismatchError
from focusnav.workflows.evaluate import (
  EvaluateConfig,
  evaluate_in_env,
  parse_policies,
  run_evaluate,
  scenario_cfg,
)

# --- episode plans (pure) -------------------------------------------------------------


def test_each_env_runs_its_own_quota_and_episodes_do_not_depend_on_the_env_count():
  a = EpisodePlan(seed=3, num_episodes=10, num_envs=4, num_tiles=6)
  b = EpisodePlan(seed=3, num_episodes=10, num_envs=2, num_tiles=6)
  assert a.quota == 3 and b.quota == 5
  assert [a.env_episodes(e) for e in range(4)] == [[0, 1, 2], [3, 4, 5], [6, 7, 8], [9]]
  assert a.pending == b.pending == list(range(10))
  assert [a.tile(j) for j in range(10)] == [b.tile(j) for j in range(10)]
  assert sorted(a.tile(j) for j in range(6)) == list(range(6))  # tiles evenly covered
  assert a.episode_seed(7) == b.episode_seed(7) != a.episode_seed(8)
  assert EpisodePlan(seed=4, num_episodes=10, num_envs=4, num_tiles=6).episode_seed(
    7
  ) != (a.episode_seed(7))
  # Env 3's one episode, then spares whose seeds are never a counted episode's.
  assert a.next_episode(3)[0] == 9
  spares = [a.next_episode(3) for _ in range(3)]
  assert all(j is None for j, _, _ in spares)
  counted = {a.episode_seed(j) for j in range(10_000)}
  assert not counted & {s for _, _, s in spares}


class _LengthsEnv:
  """A stand-in env of two envs whose episodes have known lengths: env 0's end
  after 1 step and fail, env 1's after 3 steps and succeed (``rollout``'s
  interface only: ``unwrapped``, ``reset``, ``step``)."""

  from types import SimpleNamespace as _NS

  def __init__(self):
    ns = self._NS
    self.num_envs = 2
    self.steps = [0, 0]
    self.term = ns(
      cfg=ns(obstacle_names=(), record_episodes=False),
      episode_log=[],
      start_w=torch.zeros(2, 3),
      goal_w=torch.ones(2, 3),
      robot=ns(data=ns(root_link_pos_w=torch.zeros(2, 3))),
    )
    manager = ns(get_term=lambda name: self.term)
    self.unwrapped = ns(num_envs=2, command_manager=manager, scene={})

  def reset(self):
    return None, None

  def step(self, actions):
    del actions
    dones = torch.zeros(2, dtype=torch.bool)
    for e, length in ((0, 1), (1, 3)):
      self.steps[e] += 1
      if self.steps[e] == length:
        self.steps[e] = 0
        dones[e] = True
        self.term.episode_log.append({"env": e, "success": float(e == 1)})
    return None, None, dones, None


def test_play_counts_each_envs_first_episodes_not_the_first_to_finish():
  """Keeping the first 4 episodes to finish would take env 0's three short failures
  and one success (25 %); each env's quota of 2 gives the true 50 %."""
  from focusnav.evaluation.rollout import env_quotas, rollout

  assert env_quotas(5, 2) == [3, 2] and env_quotas(4, 8) == [1] * 4 + [0] * 4
  env = _LengthsEnv()
  episodes, _ = rollout(env, lambda obs: torch.zeros(2, 1), 4)
  assert sorted(e["env"] for e in episodes) == [0, 0, 1, 1]
  assert np.mean([e["success"] for e in episodes]) == 0.5


def test_a_resumed_plan_skips_the_recorded_episodes():
  plan = EpisodePlan(
    seed=0, num_episodes=6, num_envs=2, num_tiles=4, skip=frozenset({0, 4})
  )
  assert plan.pending == [1, 2, 3, 5]
  assert plan.next_episode(0)[0] == 1
  assert plan.next_episode(1)[0] == 3
  with pytest.raises(ValueError, match="positive"):
    EpisodePlan(seed=0, num_episodes=0, num_envs=2, num_tiles=4)


# --- records ---------------------------------------------------------------------------


def test_records_survive_an_interrupted_write(tmp_path):
  path = tmp_path / "episodes.jsonl"
  with RecordWriter(path) as w:
    w.write({"episode": 0})
    w.write({"episode": 1})
  with path.open("a") as f:
    f.write('{"episode": 2, "succ')  # killed mid-line
  assert [r["episode"] for r in read_records(path, repair=True)] == [0, 1]
  with RecordWriter(path) as w:
    w.write({"episode": 2})
  assert [r["episode"] for r in read_records(path)] == [0, 1, 2]
  path.write_text('{"episode": 0}\nnot json\n{"episode": 1}\n')
  with pytest.raises(ValueError, match=r"episodes.jsonl:2"):
    read_records(path)


# --- summaries and tables (pure) -----------------------------------------------------


def _rec(method, scenario, checkpoint, seed, **m):
  base = {"success": 0.0, "success_collision_free": 0.0, "traverse_rate": 0.0}
  base |= {"collision_frequency": 0.0, "stability": 0.5}
  return {
    "method": method,
    "scenario": scenario,
    "checkpoint": checkpoint,
    "seed": seed,
    **(base | m),
  }


def test_the_spread_is_over_training_seeds_when_there_are_several():
  records = [
    # checkpoint 0: success 1, 1 -> 100 %; checkpoint 1: 1, 0 -> 50 %.
    _rec("focusnav", "flat-static", 0, 0, success=1.0),
    _rec("focusnav", "flat-static", 0, 0, success=1.0),
    _rec("focusnav", "flat-static", 1, 0, success=1.0),
    _rec("focusnav", "flat-static", 1, 0, success=0.0),
    # One checkpoint, two evaluation seeds: stability 0.2 / 0.6 -> 0.4 +- 0.2.
    _rec("gallant", "flat-static", 0, 0, stability=0.2),
    _rec("gallant", "flat-static", 0, 1, stability=0.6),
  ]
  s = summarize(records)
  ours = s["focusnav"]["flat-static"]
  assert ours["spread_over"] == "training seeds" and ours["checkpoints"] == 2
  # The sample std over seeds (ddof 1): sqrt(((100-75)^2 + (50-75)^2) / 1).
  assert ours["success"]["mean"] == 75.0 and ours["success"]["n"] == 2
  assert ours["success"]["std"] == pytest.approx(25.0 * 2**0.5)
  theirs = s["gallant"]["flat-static"]
  assert theirs["spread_over"] == "evaluation seeds"
  assert theirs["stability"]["mean"] == pytest.approx(0.4)
  assert theirs["stability"]["std"] == pytest.approx(0.2 * 2**0.5)


def test_collision_frequency_is_pooled_over_the_episodes_of_a_seed():
  def ep(seed, collisions, duration):
    return _rec(
      "pgca", "flat-dynamic", 0, seed,
      collisions=collisions, duration_s=duration,
      collision_frequency=100.0 * collisions / duration,
    )  # fmt: skip

  # Seed 0: a 0.5 s episode with one contact and a 9.5 s one with none: 1 onset in
  # 10 s -> 10 per 100 s (the mean of the per-episode rates would say 100).
  # Seed 1: 3 onsets in 20 s -> 15 per 100 s.
  records = [ep(0, 1, 0.5), ep(0, 0, 9.5), ep(1, 2, 10.0), ep(1, 1, 10.0)]
  entry = summarize(records)["pgca"]["flat-dynamic"]["collision_frequency"]
  assert entry["mean"] == pytest.approx(12.5)
  assert entry["std"] == pytest.approx(2.5 * 2**0.5)
  # Records without the count (older files): recovered from the rate and duration.
  legacy = [{k: v for k, v in r.items() if k != "collisions"} for r in records]
  again = summarize(legacy)["pgca"]["flat-dynamic"]["collision_frequency"]
  assert again["mean"] == pytest.approx(12.5)


def test_over_budget_share_counts_each_episode_once():
  from focusnav.evaluation.table import over_budget_share

  def ep(method, seed, episode, geo, t_max):
    return {"method": method, "scenario": "flat-static", "seed": seed,
            "episode": episode, "geodesic0_m": geo, "t_max_s": t_max}  # fmt: skip

  records = [
    ep("pilot", 0, 0, 4.0, 5.0),  # needs 0.8 m/s: over 0.7
    ep("pilot", 0, 1, 3.0, 5.0),  # 0.6: within
    ep("other", 0, 0, 4.0, 5.0),  # the same episode for another method
    ep("pilot", 1, 0, 7.2, 10.0),  # 0.72: over
  ]
  assert over_budget_share(records, 0.7) == {"flat-static": pytest.approx(2 / 3)}
  assert over_budget_share([{"scenario": "x"}], 0.7) == {}


HAND = {
  "focusnav": {
    "flat-static": {
      "success": {"mean": 90.0, "std": 1.0, "n": 3},
      "traverse_rate": {"mean": 95.0, "std": 2.0, "n": 3},
      "collision_frequency": {"mean": 1.5, "std": 0.25, "n": 3},
      "stability": {"mean": 0.8, "std": 0.05, "n": 3},
      "spread_over": "training seeds",
    }
  },
  "gallant": {
    "flat-static": {
      "success": {"mean": 80.0, "std": 3.0, "n": 3},
      "traverse_rate": {"mean": 97.0, "std": 1.0, "n": 3},
      "collision_frequency": {"mean": 2.0, "std": 0.5, "n": 3},
      "stability": {"mean": 0.7, "std": 0.04, "n": 3},
      "spread_over": "training seeds",
    }
  },
}


def test_table_writers_reproduce_a_hand_made_summary():
  md = table_markdown(HAND).splitlines()
  assert md[0].startswith("| Method | Flat E_success (%) | Flat E_traverse (%) |")
  assert md[2] == "| **Static obstacles** | | | | | | | | |"
  assert md[3] == (
    "| Gallant | 80.00 ± 3.00 | **97.00 ± 1.00** | 2.00 ± 0.50 | 0.70 ± 0.04 | - | - | - | - |"
  )
  assert md[4] == (
    "| FocusNav | **90.00 ± 1.00** | 95.00 ± 2.00 | **1.50 ± 0.25** | **0.80 ± 0.05** "
    "| - | - | - | - |"
  )
  assert md[5].startswith("| **Dynamic obstacles** |")
  assert md[-1] == (
    "mean ± sample std (ddof 1) over training seeds; E_collision: contact onsets "
    "per 100 s pooled over each one's episodes."
  )
  csv = table_csv(HAND).splitlines()
  assert csv[0] == "method,scenario,metric,mean,std,n,spread_over"
  assert csv[1] == "Gallant,flat-static,success,80.0000,3.0000,3,training seeds"
  assert len(csv) == 1 + 2 * 4
  tex = table_latex(HAND)
  assert (
    r"FocusNav & $\mathbf{90.00\pm1.00}$ & $95.00\pm2.00$ & $\mathbf{1.50\pm0.25}$"
    in tex
  )
  assert r"\multicolumn{9}{l}{\textbf{Dynamic Obstacle Environment}}\\" in tex
  # The paper's rows are labelled as such and never take the bold.
  ref = table_markdown(with_paper_reference(HAND))
  assert (
    "| FocusNav (paper) | 97.54 ± 0.35 | 98.88 ± 0.52 | 1.42 ± 0.05 | 0.88 ± 0.02 |"
    in ref
  )
  assert "**97.54" not in ref


def test_scenarios_outside_table_1_get_a_table_of_their_own():
  from focusnav.evaluation.table import other_scenarios

  def entry(success, fall, time_out, traverse_of_time_outs):
    return {
      "success": {"mean": success, "std": 0.0, "n": 1},
      "traverse_rate": {"mean": 70.0, "std": 5.0, "n": 1},
      "collision_frequency": {"mean": 4.0, "std": 0.0, "n": 1},
      "stability": {"mean": 0.8, "std": 0.01, "n": 1},
      "episodes": 30,
      "spread_over": "episodes",
      "outcomes": {"success": success, "fall": fall, "time_out": time_out,
                   "time_out_traverse": traverse_of_time_outs},
    }  # fmt: skip

  scenes = {
    "pilot": {"crowd": entry(0.0, 10.0, 90.0, 21.0), "slope-22": entry(10.0, 90.0, 0.0, None)},
    "focusnav": {"slope-22": entry(20.0, 70.0, 10.0, 44.4)},
  }  # fmt: skip
  assert other_scenarios(scenes) == ["slope-22", "crowd"]  # Fig. 11's order first
  md = table_markdown(with_paper_reference(scenes)).splitlines()
  # No Table 1 scenario ran: no empty Table 1, and never the paper's rows.
  assert md[0].startswith("| Scenario | Method | success (%) | falls (%) |")
  assert md[2] == (
    "| slope-22 | pilot | 10.00 ± 0.00 | 90.0 | 0.0 | **70.00 ± 5.00** "
    "| **4.00 ± 0.00** | **0.80 ± 0.01** | 30 |"
  )
  assert md[3].startswith(
    "| slope-22 | FocusNav | **20.00 ± 0.00** | 70.0 | 10.0 (44) |"
  )
  assert md[4].startswith("| crowd | pilot | **0.00 ± 0.00** | 10.0 | 90.0 (21) |")
  assert len([line for line in md if line.startswith("| ")]) == 1 + 3  # head, 3 rows
  # Beside Table 1's scenarios they follow it.
  both = table_markdown(HAND | {"pilot": scenes["pilot"]})
  assert both.index("| **Static obstacles** |") < both.index("Other scenarios:")
  assert "| crowd | pilot |" in both
  csv = table_csv(scenes).splitlines()
  assert csv[1] == "pilot,slope-22,success,10.0000,0.0000,1,episodes"
  assert len(csv) == 1 + 3 * 4


# --- policies and bad input --------------------------------------------------------------


def test_bad_policy_specs_and_files_are_clear_errors(tmp_path):
  with pytest.raises(ValueError, match="METHOD=PATH"):
    parse_policies(("focusnav",))
  with pytest.raises(ValueError, match="no --policy"):
    parse_policies(())
  with pytest.raises(FileNotFoundError, match="no such file"):
    parse_policies((f"focusnav={tmp_path / 'missing.pt'}",))
  with pytest.raises(ValueError, match="unknown scripted:dance"):
    parse_policies(("x=scripted:dance",))
  # The pilot and the prior are built in: no file; a bad command is named at once.
  specs = parse_policies(("pilot=pilot", "walk=loco:0.5,0,0.2"))
  assert [s.paths for s in specs] == [["pilot"], ["loco:0.5,0,0.2"]]
  with pytest.raises(ValueError, match="loco:VX,VY,WZ"):
    parse_policies(("walk=loco:0.5,0",))
  with pytest.raises(ValueError, match=r"range is \[-1, 1\]"):
    parse_policies(("walk=loco:2,0,0",))
  assert load_policy("loco:0.5,0,0").command == (0.5, 0.0, 0.0)
  assert load_policy("pilot").world == "oracle"
  # pilot:fan is the planner without its space-time layer.
  assert parse_policies(("fan=pilot:fan",))[0].paths == ["pilot:fan"]
  assert load_policy("pilot").cfg.spacetime is not None
  assert load_policy("pilot:fan").cfg.spacetime is None
  # Options combine; unknown or conflicting ones are named before any world.
  both = load_policy("pilot:search+lag").cfg
  assert both.search is not None and both.response_lag == (0.4, 0.1, 0.1)
  assert both.uphill_speed is None and load_policy("pilot").cfg.response_lag is None
  assert both.search.lead_steps == 0
  assert load_policy("pilot:search+lead").cfg.search.lead_steps == 1
  assert load_policy("pilot:back").cfg.speeds[:2] == (-0.3, 0.0)
  for bad in ("pilot:fly", "pilot:fan+search", "pilot:lag+lag", "pilot:", "pilot:lead"):
    with pytest.raises(ValueError, match="pilot:OPT"):
      parse_policies((f"p={bad}",))
  junk = tmp_path / "junk.pt"
  torch.save({"weights": 1}, junk)
  with pytest.raises(CheckpointMismatchError, match="neither"):
    load_policy(str(junk))
  with pytest.raises(ValueError, match="unknown scenario 'moon'"):
    run_evaluate(
      EvaluateConfig(
        policy=("a=scripted:stand",), scenarios=("moon",), out=str(tmp_path)
      )
    )


class _FakeEnv:
  """What a student policy reads of an env: observations, sizes, device."""

  def __init__(self, obs, num_actions=29):
    self.obs, self.num_envs, self.num_actions, self.device = obs, 3, num_actions, "cpu"

  def get_observations(self):
    return self.obs


def _student_obs(gen, cfg, num_points=200):
  from focusnav.cloud_layout import CLOUD_CHANNELS

  g = cfg.grid
  cloud = torch.zeros(3, num_points, len(CLOUD_CHANNELS))
  cloud[..., 0] = torch.empty(3, num_points).uniform_(*g.x_range, generator=gen)
  cloud[..., 1] = torch.empty(3, num_points).uniform_(*g.y_range, generator=gen)
  cloud[..., 2] = torch.empty(3, num_points).uniform_(*g.z_range, generator=gen)
  cloud[..., 3] = 1.0
  cloud[..., 4] = (torch.rand(3, num_points, generator=gen) > 0.5).float()
  sizes = {
    "base_ang_vel": 3,
    "projected_gravity": 3,
    "joint_pos": 29,
    "joint_vel": 29,
    "actions": 29,
  }
  group = {k: torch.randn(3, n, generator=gen) for k, n in sizes.items()}
  group["command"] = torch.randn(3, 4, generator=gen)
  group["cloud"] = cloud
  return {"student": group}


@pytest.mark.slow  # runs the ONNX exporter
def test_onnx_and_torch_students_act_alike_and_reset_the_gru_of_finished_envs(
  focusnav_onnx,
):
  model, pt, onnx_path = focusnav_onnx
  torch_policy = load_policy(str(pt))
  onnx_policy = load_policy(str(onnx_path))
  assert isinstance(torch_policy, StudentTorchPolicy)
  assert isinstance(onnx_policy, OnnxStudentPolicy)
  gen = torch.Generator().manual_seed(1)
  env = _FakeEnv(_student_obs(gen, model.cfg))
  for p in (torch_policy, onnx_policy):
    p.bind(env)
  for step in range(4):
    obs = _student_obs(gen, model.cfg)
    a = torch_policy.act(obs)
    b = onnx_policy.act(obs)
    np.testing.assert_allclose(a.numpy(), b.numpy(), atol=1e-4)
    dones = torch.tensor([step == 1, False, False])
    torch_policy.reset(dones)
    onnx_policy.reset(dones)
    if step == 1:  # env 0 finished: its state is zero, the others' is not
      assert torch_policy.hidden[0].abs().max() == 0
      assert np.abs(onnx_policy.hidden[0]).max() == 0
      assert torch_policy.hidden[1].abs().sum() > 0
  # A student of another proprio size does not fit the task.
  env.obs["student"]["joint_pos"] = torch.zeros(3, 12)
  with pytest.raises(CheckpointMismatchError, match="S_p of"):
    torch_policy.bind(env)


def test_a_student_is_evaluated_in_an_env_of_only_what_it_and_the_recorder_read():
  """The oracle's maps and critic inputs and the planner's waypoint labels are left
  out of a student's scenario (a seventh of a step); an oracle's keeps its maps."""
  cfg = EvaluateConfig(num_envs=2, num_rows=2, goal_distance=GOALS)
  student = scenario_cfg(cfg, "flat-dynamic", True, "mujoco-c")
  assert set(student.observations) == {"student", "teacher", "ground_truth"}
  assert set(student.observations["ground_truth"].terms) == {
    "traversability",
    "stability",
  }
  assert set(student.observations["student"].terms) >= {"cloud", "command"}
  assert student.scene.num_envs == 2 and student.sim.backend == "mujoco-c"
  oracle = scenario_cfg(cfg, "flat-dynamic", False, "mujoco-c")
  assert "maps" in oracle.observations and "ground_truth" not in oracle.observations


# --- the harness in a simulated world -----------------------------------------------------

pytest_sim = pytest.mark.slow


GOALS = (1.0, 1.2)
"""Short goals: short episodes."""


def _env(num_envs: int):
  from focusnav.workflows.common import build_env

  cfg = EvaluateConfig(num_envs=num_envs, num_rows=2, goal_distance=GOALS)
  return build_env(scenario_cfg(cfg, "flat-static", False, "mujoco-c"), "cpu")


@pytest.fixture(scope="module")
def env2():
  env = _env(2)
  yield env
  env.close()


def _run(env, policy, episodes=4, seed=0):
  plan = EpisodePlan(
    seed=seed, num_episodes=episodes, num_envs=env.num_envs, num_tiles=num_tiles(env)
  )
  out = []
  run_episodes(env, policy, plan, out.append)
  return sorted(out, key=lambda r: r["episode"])


@pytest_sim
def test_scripted_policies_give_their_known_metrics_on_identical_episodes(env2):
  stand = _run(env2, StandStill(), episodes=2)
  tele = _run(env2, TeleportToGoal(), episodes=2)
  fall = _run(env2, FallAtStep(5), episodes=2)
  step_dt = env2.unwrapped.step_dt
  for records in (stand, tele, fall):
    assert [r["episode"] for r in records] == [0, 1]
  for s, t, f in zip(stand, tele, fall, strict=True):
    # The same episode for every policy: start, goal, tile.
    assert s["start_xy"] == t["start_xy"] == f["start_xy"]
    assert s["goal_xy"] == t["goal_xy"] == f["goal_xy"]
    assert s["tile"] == t["tile"] == f["tile"]
    assert 0.3 < math.dist(s["start_xy"], s["goal_xy"]) <= GOALS[1] + 1e-3
    # Held still: times out at T_max, never reaches the goal, upright and unmoving.
    assert s["success"] == 0.0 and s["failed"] == 0.0
    assert s["traverse_rate"] == pytest.approx(0.0, abs=1e-6)
    assert s["stability"] > 0.999 and s["collision_frequency"] == 0.0
    # Moved onto the goal at step 1: success, traverse 1, over at arrival (two
    # steps seen: the reset's and the first).
    assert t["success"] == 1.0 and t["success_collision_free"] == 1.0
    assert t["traverse_rate"] == 1.0
    assert t["duration_s"] == pytest.approx(2 * step_dt)
    assert s["duration_s"] > 10 * step_dt
    # Laid down at step 5: the episode ends on the next step as a fall.
    assert f["failed"] == 1.0 and f["success"] == 0.0
    assert f["duration_s"] == pytest.approx(6 * step_dt)
  # Different episodes for different seeds.
  other = _run(env2, FallAtStep(1), episodes=1, seed=1)
  assert other[0]["start_xy"] != stand[0]["start_xy"]


class _TeleportHalfway(TeleportToGoal):
  """Held over the midpoint of its start and goal from step 1 (flat ground)."""

  def script(self, step: torch.Tensor) -> None:
    from focusnav.tasks.nav.env_cfgs import GOAL

    now = step == self.at_step
    if bool(now.any()):
      term = self.base.command_manager.get_term(GOAL)
      self.pose[now, :2] = 0.5 * (term.goal_w[now, :2] + term.start_w[now, :2])


@pytest_sim
def test_half_way_is_half_the_traverse_on_every_tile(env2):
  """Each episode's remaining distance is read on its own tile, also after the env
  has moved on to the next episode's tile (two episodes per env, different tiles)."""
  records = _run(env2, _TeleportHalfway(), episodes=4)
  assert len({tuple(r["tile"]) for r in records}) > 1
  for r in records:
    # A straight line on open ground; around a pillar the planned path is longer
    # than the straight one, and half of the line is less than half of the path.
    assert 0.3 < r["traverse_rate"] <= 0.55, r


@pytest_sim
def test_the_result_does_not_depend_on_how_many_envs_run(env2):
  env4 = _env(4)
  try:
    four = _run(env4, FallAtStep(20), episodes=6)
  finally:
    env4.close()
  two = _run(env2, FallAtStep(20), episodes=6)
  keys = ("success", "traverse_rate", "stability", "duration_s", "geodesic0_m")
  for a, b in zip(two, four, strict=True):
    assert a["start_xy"] == b["start_xy"] and a["goal_xy"] == b["goal_xy"]
    for k in keys:
      assert a[k] == pytest.approx(b[k], rel=1e-6, abs=1e-7), k
  assert summarize(
    [{**r, "method": "m", "scenario": "s", "checkpoint": 0, "seed": 0} for r in two]
  )["m"]["s"]["stability"]["mean"] == pytest.approx(
    summarize(
      [{**r, "method": "m", "scenario": "s", "checkpoint": 0, "seed": 0} for r in four]
    )["m"]["s"]["stability"]["mean"],
    rel=1e-5,
  )


class _CountingStub(FallAtStep):
  """A recurrent stub: its state counts the steps it has seen since its last reset,
  which must equal the env's step in the episode whenever it acts."""

  def bind(self, env):
    super().bind(env)
    self.state = torch.zeros(env.num_envs)
    self.mismatches = 0

  def act(self, obs):
    self.mismatches += int((self.state != self.base.episode_length_buf.float()).sum())
    self.state += 1
    return super().act(obs)

  def reset(self, dones):
    self.state[dones.bool()] = 0


@pytest_sim
def test_the_harness_resets_a_recurrent_policy_of_finished_envs(env2):
  stub = _CountingStub(3)
  _run(env2, stub, episodes=6)
  assert stub.mismatches == 0


@pytest_sim
def test_an_interrupted_evaluation_resumes_without_duplicates(env2, tmp_path):
  path = tmp_path / "episodes.jsonl"

  class Interrupt(Exception):
    pass

  class Dying(RecordWriter):
    def write(self, record):
      super().write(record)
      if len(read_records(self.path)) == 2:
        raise Interrupt

  kw = dict(
    method="stand",
    checkpoint=0,
    checkpoint_path="scripted:fall@4",
    scenario="flat-static",
    seed=0,
    episodes=5,
  )
  with Dying(path) as w, pytest.raises(Interrupt):
    evaluate_in_env(env2, FallAtStep(4), done=set(), writer=w, **kw)
  done = {r["episode"] for r in read_records(path)}
  assert len(done) == 2
  with RecordWriter(path) as w:
    evaluate_in_env(env2, FallAtStep(4), done=done, writer=w, **kw)
  episodes = [r["episode"] for r in read_records(path)]
  assert sorted(episodes) == [0, 1, 2, 3, 4]


@pytest_sim
def test_evaluate_writes_records_summary_and_tables_and_resumes(tmp_path):
  cfg = EvaluateConfig(
    policy=("early=scripted:fall@3", "late=scripted:fall@9"),
    scenarios=("flat-static",),
    episodes=3,
    num_envs=2,
    num_rows=2,
    goal_distance=GOALS,
    out=str(tmp_path / "ev"),
    reference="paper",
  )
  first = run_evaluate(cfg)
  assert first["episodes"] == 2 * 3
  s = first["summary"]
  assert s["early"]["flat-static"]["success"]["mean"] == 0.0
  assert s["late"]["flat-static"]["episodes"] == 3
  out = tmp_path / "ev"
  assert "FocusNav (paper)" in (out / "table.md").read_text()
  assert (out / "table.tex").is_file() and (out / "table.csv").is_file()
  again = run_evaluate(cfg)  # everything recorded: nothing reruns, same numbers
  assert len(read_records(out / "episodes.jsonl")) == 6
  assert again["summary"] == s
  stored = json.loads((out / "summary.json").read_text())
  assert stored["summary"] == json.loads(json.dumps(s))
  cfg.policy = ("early=scripted:fall@4", "late=scripted:fall@9")
  with pytest.raises(ValueError, match="not scripted:fall@4"):
    run_evaluate(cfg)  # the same name for another checkpoint is refused
  cfg.num_rows = 3  # another world under the same folder is refused
  with pytest.raises(ValueError, match="another world setting"):
    run_evaluate(cfg)
  # Why the episodes ended: every "early" one fell; protocol v2 in the footnotes.
  o = s["early"]["flat-static"]["outcomes"]
  assert (o["success"], o["fall"], o["time_out"]) == (0.0, 100.0, 0.0)
  assert o["time_out_traverse"] is None and 0.0 < o["required_speed"] <= 0.6
  assert "Episodes of protocol v2" in (out / "table.md").read_text()
  assert 'id="why"' in (out / "report.html").read_text()
  assert stored["protocol"] == "v2"
  # A folder of protocol v1 (its identity has no protocol) is refused.
  ident = json.loads((out / "evaluate.json").read_text())
  del ident["identity"]["protocol"]
  (out / "evaluate.json").write_text(json.dumps(ident))
  cfg.num_rows = 2
  with pytest.raises(ValueError, match="protocol v1"):
    run_evaluate(cfg)


def test_outcomes_by_hand():
  from focusnav.evaluation.table import outcomes

  rows = [
    {"success": 1.0, "failed": 0.0, "traverse_rate": 1.0},
    {"success": 0.0, "failed": 1.0, "traverse_rate": 0.2},
    {"success": 0.0, "failed": 0.0, "traverse_rate": 0.5},
    {"success": 0.0, "failed": 0.0, "traverse_rate": 0.7},
  ]
  o = outcomes(rows)
  assert (o["success"], o["fall"], o["time_out"]) == (25.0, 25.0, 50.0)
  assert o["time_out_traverse"] == pytest.approx(60.0)
  assert o["required_speed"] is None
  assert o["walk_speed"] is None and o["time_out_waiting"] is None
  # With the motion diagnostics: the time-outs' time shares and the walked speed.
  motion = [
    {"duration_s": 10.0, "path_m": 5.0, "turning_s": 0.0, "waiting_s": 0.0},
    {"duration_s": 10.0, "path_m": 1.0, "turning_s": 0.0, "waiting_s": 0.0},
    {"duration_s": 8.0, "path_m": 2.0, "turning_s": 2.0, "waiting_s": 4.0},
    {"duration_s": 12.0, "path_m": 3.0, "turning_s": 0.0, "waiting_s": 3.0},
  ]
  for r, m in zip(rows, motion, strict=True):
    r.update(m, stalled_s=1.0)
  o = outcomes(rows)
  assert o["walk_speed"] == pytest.approx((0.5 + 0.1 + 0.25 + 0.25) / 4)
  assert o["time_out_turning"] == pytest.approx(100 * 2 / 20)
  assert o["time_out_waiting"] == pytest.approx(100 * 7 / 20)
  assert o["time_out_stalled"] == pytest.approx(100 * 2 / 20)
  assert o["by_terrain"] is None  # the records do not name their ground
  # Per sub-terrain: a success and a fall on stairs, two time-outs on rough ground.
  for r, kind in zip(rows, ("stairs", "stairs", "rough", "rough"), strict=True):
    r["terrain"] = kind
  o = outcomes(rows)
  assert o["by_terrain"] == {
    "rough": {"episodes": 2, "success": 0.0, "fall": 0.0, "time_out": 100.0},
    "stairs": {"episodes": 2, "success": 50.0, "fall": 50.0, "time_out": 0.0},
  }
  from focusnav.evaluation.report import terrain_outcomes_html

  page = terrain_outcomes_html({"pilot": {"unstructured-static": {"outcomes": o}}})
  assert page.count("<tr>") == 3 and "<td>stairs</td><td>2</td><td>50.0</td>" in page
  assert outcomes([{**r, "terrain": "rough"} for r in rows])["by_terrain"] is None


def test_records_written_before_the_terrain_was_named_get_it_from_their_tile():
  """``with_terrain`` names an unstructured record's ground from its scenario's
  layout, keeps a named one, and leaves a world of one kind alone."""
  from focusnav.terrains.layout import tile_names
  from focusnav.terrains.presets import scenario_terrain_cfg
  from focusnav.workflows.evaluate import EvaluateConfig, with_terrain

  names = tile_names(scenario_terrain_cfg("unstructured-static"))
  records = [
    {"scenario": "unstructured-static", "tile": [3, 2]},
    {"scenario": "unstructured-static", "tile": [0, 0], "terrain": "as recorded"},
    {"scenario": "crowd", "tile": [1, 0]},
  ]
  got = with_terrain(records, EvaluateConfig(policy=("pilot=pilot",)))
  assert got[0]["terrain"] == names[3][2] and "terrain" not in records[0]
  assert got[1]["terrain"] == "as recorded" and "terrain" not in got[2]


def test_fig11_draws_a_bar_group_per_scene(tmp_path):
  from focusnav.evaluation.fig11 import plot_fig11

  entry = {"success_collision_free": {"mean": 60.0, "std": 0.0, "n": 1}, "episodes": 15}
  summary = {
    "focusnav": {"slope-22": entry, "stairs-boxes": entry},
    "gallant": {"slope-22": entry},
  }
  assert plot_fig11(summary, tmp_path / "f.png").stat().st_size > 5000
  with pytest.raises(ValueError, match="no Fig. 11 scene"):
    plot_fig11({"focusnav": {"flat-static": entry}}, tmp_path / "g.png")


# --- recorded episodes, analysis figures and the report ----------------------------------


@pytest_sim
def test_recorded_episodes_hold_every_step_of_the_counted_episodes(env2, tmp_path):
  from focusnav.evaluation.recorder import RolloutRecorder
  from focusnav.evaluation.records import load_rollout

  tags = {"scenario": "flat-static", "method": "fall", "checkpoint": 0, "seed": 0}
  rec = RolloutRecorder(tmp_path, tags, env_ids=(0, 1), episodes=1)
  plan = EpisodePlan(seed=0, num_episodes=4, num_envs=2, num_tiles=num_tiles(env2))
  records = {}
  run_episodes(
    env2, FallAtStep(5), plan, lambda r: records.update({r["episode"]: r}), recorder=rec
  )
  # Env 0 runs episodes 0, 1 and env 1 runs 2, 3: the first of each is recorded.
  assert sorted(p.name for p in rec.written) == [
    "fall_0_flat-static_s0_e0000.npz",
    "fall_0_flat-static_s0_e0002.npz",
  ]
  r = load_rollout(tmp_path / "fall_0_flat-static_s0_e0002.npz")
  assert r["episode"] == 2 and r["metrics"]["failed"] == 1.0
  # Each record names its tile's ground (the flat world mixes open ground and forest).
  from focusnav.terrains.layout import tile_names

  names = tile_names(env2.unwrapped.cfg.scene.terrain.terrain_generator)
  for rec_ in records.values():
    row, col = rec_["tile"]
    assert rec_["terrain"] == names[row][col] in ("flat", "forest")
  assert list(r["t"]) == [0, 1, 2, 3, 4, 5]  # six actions, the sixth step ends it
  np.testing.assert_allclose(r["robot_xyz"][0, :2], records[2]["start_xy"], atol=1e-4)
  np.testing.assert_allclose(r["goal_xy"], records[2]["goal_xy"])
  assert r["stability"].shape == (6,) and r["stability"].max() <= 1.0
  assert r["heights"].shape == r["pillars"].shape and r["extent"].shape == (4,)


def _synthetic_rollout(path, method, gate, stability, scenario="stairs-16cm"):
  """A recorded episode written by hand: the robot walks along x over a 10 m tile."""
  t = len(stability)
  x = np.linspace(-4.0, 4.0, t)
  grid = np.array([-1.0, 4.0, -2.0, 2.0], dtype=np.float32)
  arrays = dict(
    scenario=np.asarray(scenario),
    method=np.asarray(method),
    checkpoint=np.asarray(0),
    seed=np.asarray(0),
    episode=np.asarray(0),
    metrics_json=np.asarray(json.dumps({"success": 1.0, "traverse_rate": 1.0})),
    t=np.arange(t),
    robot_xyz=np.stack([x, np.zeros(t), np.full(t, 0.8)], axis=1),
    robot_yaw=np.zeros(t),
    stability=np.asarray(stability, dtype=float),
    obstacles_xy=np.zeros((t, 1, 2)),
    start_xy=np.array([-4.0, 0.0]),
    goal_xy=np.array([4.0, 0.0]),
    heights=np.zeros((20, 20)),
    pillars=np.zeros((20, 20), dtype=bool),
    extent=np.array([-5.0, 5.0, -5.0, 5.0]),
    traversability=np.ones((t, 8, 8), dtype=np.float16),
    waypoints=np.tile(np.array([[0.5, 0.0], [1.0, 0.0], [1.5, 0.0]]), (t, 1, 1)),
    attention=np.full((t, 3, 4), 0.25, dtype=np.float16),
    patch_centres=np.array([[0.0, -1.0], [0.0, 1.0], [2.0, -1.0], [2.0, 1.0]]),
    grid=grid,
  )
  if gate is not None:
    arrays["gate"] = np.asarray(gate, dtype=float)
  np.savez_compressed(path, **arrays)


def test_analysis_figures_and_numbers_from_hand_written_rollouts(tmp_path):
  from focusnav.evaluation.analysis import (
    draw_all,
    load_rollouts,
    stability_vs_gate,
    truncation_map,
  )

  folder = tmp_path / "rollouts"
  folder.mkdir()
  # FocusNav: gate open on the first half of the path (x < 0), closed on the second.
  gate = [1.0] * 10 + [0.0] * 10
  _synthetic_rollout(folder / "a.npz", "focusnav", gate, [0.8] * 20)
  _synthetic_rollout(folder / "b.npz", "wgsca_only", None, [0.6] * 20)
  rollouts = load_rollouts(folder)
  rate, visits, ext = truncation_map(rollouts, cell=5.0)
  assert ext == (-5.0, 5.0, -5.0, 5.0) and visits.sum() == 20
  # Row = y cell (all at y = 0 -> the upper one), column = x cell.
  assert rate[1, 0] == 0.0 and rate[1, 1] == 1.0 and np.isnan(rate[0]).all()
  v = stability_vs_gate(rollouts)["stairs-16cm"]
  assert v["improvement_pct"] == pytest.approx(100 * (0.8 - 0.6) / 0.6)
  assert v["truncation_rate"] == 0.5
  made = draw_all(folder, tmp_path / "figures")
  assert set(made) == {"tracks", "fig6a", "fig7", "fig8", "fig9a", "fig9b"}
  for files in made.values():
    for f in files:
      assert (tmp_path / "figures" / f.split("/")[-1]).stat().st_size > 5000


def test_the_report_is_one_self_contained_page(tmp_path):
  from html.parser import HTMLParser

  from focusnav.evaluation.fig11 import plot_fig11
  from focusnav.evaluation.report import write_report

  entry = {"success_collision_free": {"mean": 60.0, "std": 0.0, "n": 1}, "episodes": 15}
  fig = plot_fig11({"focusnav": {"slope-22": entry}}, tmp_path / "fig11.png")
  path = write_report(
    tmp_path,
    with_paper_reference(HAND),
    {"fig11": [str(fig)]},
    {"episodes": 15},
    note="CPU",
  )

  class Parser(HTMLParser):
    def __init__(self):
      super().__init__()
      self.images, self.rows, self.cells, self.links = [], 0, [], []
      self._in_td = False

    def handle_starttag(self, tag, attrs):
      a = dict(attrs)
      if tag == "img":
        self.images.append(a["src"])
      if tag == "tr":
        self.rows += 1
      if tag in ("link", "script") or (tag == "a" and "href" in a):
        self.links.append(a)
      self._in_td = tag in ("td", "b")

    def handle_data(self, data):
      if self._in_td and data.strip():
        self.cells.append(data.strip())

  p = Parser()
  p.feed(path.read_text())
  assert len(p.images) == 1 and p.images[0].startswith("data:image/png;base64,")
  assert not p.links  # nothing fetched from elsewhere
  # Table 1: 2 header rows + per block (2) a block row, 2 methods and 4 paper rows;
  # then every scenario of the run: a header row and one per method (not the paper's);
  # then why the episodes ended: a header row (these hand-made entries have no
  # outcomes).
  assert p.rows == 2 + 2 * (1 + 2 + 4) + 1 + 2 + 1
  assert "90.00 ± 1.00" in p.cells and "FocusNav (paper)" in p.cells


@pytest_sim
def test_play_resets_the_recurrent_state_of_finished_envs(env2):
  """``focusnav play``'s roll-out calls the policy's ``reset(dones)`` after each step,
  so a recurrent student starts every episode from a zero state."""
  from focusnav.evaluation.rollout import rollout

  base = env2.unwrapped

  class Recurrent:
    def __init__(self):
      self.state = torch.zeros(env2.num_envs)
      self.mismatches = 0
      self.fall = FallAtStep(2)
      self.fall.bind(env2)

    def __call__(self, obs):
      self.mismatches += int((self.state != base.episode_length_buf.float()).sum())
      self.state += 1
      return self.fall.act(obs)

    def reset(self, dones):
      self.state[dones.bool()] = 0

  stub = Recurrent()
  episodes, _ = rollout(env2, stub, 4, max_steps=200)
  assert len(episodes) == 4 and stub.mismatches == 0


# --- the paper's ordering of the methods ----------------------------------------------


def _ranked(means: dict[str, list[float]]) -> dict:
  """A summary whose methods have these per-training-seed success rates (%)."""
  from focusnav.evaluation.table import TABLE_METRICS

  out = {}
  for m, vals in means.items():
    arr = np.asarray(vals, dtype=float)
    entry = {k: {"mean": 0.0, "std": 0.0, "n": len(arr)} for k in TABLE_METRICS}
    entry["success"] = {
      "mean": float(arr.mean()),
      "std": float(arr.std(ddof=1)),
      "n": len(arr),
    }
    entry.update(episodes=3 * len(arr), checkpoints=len(arr), seeds=[0])
    entry["spread_over"] = "training seeds"
    out[m] = {"unstructured-dynamic": entry}
  return out


def test_the_ordering_pair_by_pair_with_its_standard_errors():
  from focusnav.evaluation.ordering import method_ordering, ordering_text

  held = method_ordering(
    _ranked(
      {
        "focusnav": [40, 50, 60],
        "wgsca_only": [30, 30, 30],
        "pgca": [20, 25, 30],
        "gallant": [10, 10, 10],
      }
    )
  )
  assert held["holds"] and held["observed"] == [
    "focusnav",
    "wgsca_only",
    "pgca",
    "gallant",
  ]
  first = held["pairs"][0]
  # gap 50 - 30 = 20; se = sqrt(10^2 / 3 + 0 / 3) = 5.7735
  assert first["gap"] == pytest.approx(20.0)
  assert first["se"] == pytest.approx(math.sqrt(100 / 3))
  assert first["z"] == pytest.approx(20 / math.sqrt(100 / 3))
  assert held["pairs"][2]["z"] == pytest.approx(15 / math.sqrt(25 / 3))
  broken = method_ordering(
    _ranked(
      {
        "focusnav": [10, 10, 10],
        "wgsca_only": [20, 20, 20],
        "pgca": [5, 5, 5],
        "gallant": [5, 5, 5],
      }
    )
  )
  assert not broken["holds"]
  assert broken["observed"][0] == "wgsca_only"
  assert [p["holds"] for p in broken["pairs"]] == [False, True, False]  # a tie fails
  assert broken["pairs"][0]["z"] is None  # no spread: no standard error
  text = ordering_text(broken, {"focusnav": "FocusNav"})
  assert "does not hold" in text and "FocusNav minus wgsca_only: -10.0 points" in text
  assert method_ordering({"focusnav": {}}) is None  # a method missing: no verdict


def test_an_evaluation_folder_of_the_four_methods_reports_the_ordering(tmp_path):
  from focusnav.workflows.evaluate import write_outputs

  summary = _ranked(
    {
      "focusnav": [40, 50, 60],
      "wgsca_only": [30, 30, 30],
      "pgca": [20, 25, 30],
      "gallant": [10, 10, 10],
    }
  )
  (tmp_path / "summary.json").write_text(json.dumps({"summary": summary, "config": {}}))
  write_outputs(tmp_path)
  ordering = json.loads((tmp_path / "ordering.json").read_text())
  success = ordering["success"]
  assert success["holds"] and success["pairs"][0]["gap"] == pytest.approx(20.0)
  assert set(ordering) == {"success", "traverse_rate"}
  assert not ordering["traverse_rate"]["holds"]  # all 0 here: ties do not hold
  assert (
    "The paper&#x27;s ordering on unstructured-dynamic"
    in (tmp_path / "report.html").read_text()
  )
  del summary["gallant"]  # without every method: no verdict, and no stale file
  (tmp_path / "summary.json").write_text(json.dumps({"summary": summary, "config": {}}))
  write_outputs(tmp_path)
  assert not (tmp_path / "ordering.json").exists()


def test_records_of_another_pilot_are_refused(tmp_path):
  import torch

  from focusnav.evaluation.policies import pilot_version
  from focusnav.locomotion.teacher import PILOT_VERSION
  from focusnav.workflows.evaluate import refuse_other_policies

  student = tmp_path / "student.pt"
  torch.save({"teacher_kind": "pilot", "pilot_version": PILOT_VERSION}, student)
  legacy = tmp_path / "legacy.pt"
  torch.save({"teacher_kind": "pilot"}, legacy)
  oracle_student = tmp_path / "oracle_student.pt"
  torch.save({"teacher_kind": "oracle"}, oracle_student)
  assert pilot_version("pilot") == pilot_version("pilot:search") == PILOT_VERSION
  assert pilot_version(str(student)) == PILOT_VERSION
  assert pilot_version(str(legacy)) == 1
  assert pilot_version(str(oracle_student)) is None
  assert pilot_version("scripted:stand") is None
  assert pilot_version("loco:0.5,0,0") is None

  paths = {("pilot", 0): "pilot", ("fn", 0): str(student), ("o", 0): "o.pt"}
  versions = {("pilot", 0): PILOT_VERSION, ("fn", 0): PILOT_VERSION, ("o", 0): None}
  now = {"method": "pilot", "checkpoint": 0, "checkpoint_path": "pilot"}
  now["pilot_version"] = PILOT_VERSION
  other = {"method": "o", "checkpoint": 0, "checkpoint_path": "o.pt"}  # an oracle's
  # student: its version is never checked
  refuse_other_policies([now, other], paths, versions, tmp_path / "episodes.jsonl")
  old = {"method": "pilot", "checkpoint": 0, "checkpoint_path": "pilot"}  # pilot 1
  with pytest.raises(ValueError, match="of pilot version 1; pilot is of pilot"):
    refuse_other_policies([now, old], paths, versions, tmp_path / "episodes.jsonl")
  bumped = {"method": "fn", "checkpoint": 0, "checkpoint_path": str(student)}
  bumped["pilot_version"] = PILOT_VERSION + 1
  with pytest.raises(ValueError, match="use another --out"):
    refuse_other_policies([bumped], paths, versions, tmp_path / "episodes.jsonl")


def test_records_of_a_replaced_checkpoint_are_refused(tmp_path):
  """Records carry the policy file's digest; those made by another file at the same
  path are refused, those made before digests were recorded are not checked."""
  import hashlib

  from focusnav.evaluation.policies import checkpoint_digest
  from focusnav.workflows.evaluate import refuse_other_policies

  student = tmp_path / "model_99.pt"
  student.write_bytes(b"the first student")
  first = checkpoint_digest(str(student))
  assert first == hashlib.sha256(b"the first student").hexdigest()[:16]
  assert (
    checkpoint_digest("pilot") is None and checkpoint_digest("scripted:stand") is None
  )
  assert checkpoint_digest(str(tmp_path / "none.pt")) is None
  made = {"method": "fn", "checkpoint": 0, "checkpoint_path": str(student)}
  made["checkpoint_sha256"] = first
  legacy = {"method": "fn", "checkpoint": 0, "checkpoint_path": str(student)}
  paths, versions = {("fn", 0): str(student)}, {("fn", 0): None}
  where = tmp_path / "episodes.jsonl"
  refuse_other_policies([made, legacy], paths, versions, where, {("fn", 0): first})
  student.write_bytes(b"another student, the same path")
  now = {("fn", 0): checkpoint_digest(str(student))}
  assert now[("fn", 0)] != first
  refuse_other_policies([legacy], paths, versions, where, now)
  with pytest.raises(ValueError, match="checkpoint was replaced since"):
    refuse_other_policies([made, legacy], paths, versions, where, now)


def test_a_stopped_evaluation_is_summarised_from_its_complete_seeds(tmp_path, capsys):
  """``focusnav analyze RUN --partial OUT``: the records so far of the configured
  policies, seeds and episodes, in every scenario recorded, and only the
  (policy, scenario, seed) cells whose episodes are all there."""
  from focusnav.workflows.evaluate import IDENTITY, RECORDS, write_partial

  run, out = tmp_path / "run", tmp_path / "partial"
  run.mkdir()
  config = {
    "policy": ["a=pilot", "b=x.pt,y.pt"],
    "scenarios": ["flat-static"],
    "episodes": 2,
    "seeds": [0, 1],
    "reference": "none",
  }
  (run / IDENTITY).write_text(
    json.dumps({"identity": {"protocol": "v2"}, "config": config})
  )
  recs = [
    # a, flat-static: seed 0 complete (1, 0 -> 50 %), seed 1 one episode: dropped.
    _rec("a", "flat-static", 0, 0, episode=0, success=1.0),
    _rec("a", "flat-static", 0, 0, episode=1, success=0.0),
    _rec("a", "flat-static", 0, 1, episode=0, success=1.0),
    # b's two checkpoints on flat-dynamic (another share's scenario): 100 %, 0 %.
    *[
      _rec("b", "flat-dynamic", 0, s, episode=e, success=1.0)
      for s in (0, 1)
      for e in (0, 1)
    ],  # fmt: skip
    *[_rec("b", "flat-dynamic", 1, s, episode=e) for s in (0, 1) for e in (0, 1)],
    # Not asked: an episode beyond --episodes, a seed and a method not configured.
    _rec("a", "flat-static", 0, 0, episode=2, success=1.0),
    _rec("a", "flat-static", 0, 7, episode=0, success=1.0),
    _rec("c", "flat-static", 0, 0, episode=0, success=1.0),
  ]
  (run / RECORDS).write_text("".join(json.dumps(r) + "\n" for r in recs))
  result, _ = write_partial(run, out)
  s = result["summary"]
  assert s["a"]["flat-static"]["episodes"] == 2
  assert s["a"]["flat-static"]["success"]["mean"] == pytest.approx(50.0)
  assert s["b"]["flat-dynamic"]["episodes"] == 8
  assert s["b"]["flat-dynamic"]["success"]["mean"] == pytest.approx(50.0)
  assert "c" not in s and set(s) == {"a", "b"}
  # 3 policies x 2 scenarios recorded x 2 seeds x 2 episodes asked; 10 used.
  assert result["partial"]["episodes"] == 10 and result["partial"]["expected"] == 24
  saved = json.loads((out / "summary.json").read_text())
  assert saved["partial"]["expected"] == 24
  table = (out / "table.md").read_text()
  assert "Partial: 10 of the 24 episodes" in table
  assert "Partial: 10 of the 24" in (out / "report.html").read_text()
  assert not (run / "summary.json").exists()  # the run's folder is left alone
  with pytest.raises(ValueError, match="another folder"):
    write_partial(run, run)
  with pytest.raises(FileNotFoundError, match="not an evaluation folder"):
    write_partial(tmp_path / "nothing", out)
  from focusnav.cli import main

  main(["analyze", str(run), "--partial", str(tmp_path / "again")])
  assert "10 of 24 episodes so far" in capsys.readouterr().out
  with pytest.raises(SystemExit) as exit_:
    main(["analyze", str(run), "--partial"])
  assert exit_.value.code == 2
