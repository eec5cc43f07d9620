"""GuideOracle env configs (paper §III), built on mjlab's G1 rough velocity config.

The velocity-tracking rewards and the twist command are replaced by the goal command,
eq. 2 / eq. 3 rewards and an obstacle-collision penalty. The rest of mjlab's G1
reward is kept with its weights: the regularisers, and the gait terms (``pose``,
``air_time``, ``foot_clearance``, ``foot_swing_height``, ``foot_slip``,
``soft_landing``), which read the ``gait`` command (``focusnav.tasks.nav.mdp.
gait_command``): walking while the goal is farther than the success radius,
standing once it is reached. Everything is a plain override of a fresh config, so
CLI flags are never overwritten.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass, field
from typing import Literal

from mjlab.envs import ManagerBasedRlEnvCfg
from mjlab.envs import mdp as envs_mdp
from mjlab.managers.curriculum_manager import CurriculumTermCfg
from mjlab.managers.observation_manager import ObservationGroupCfg, ObservationTermCfg
from mjlab.managers.recorder_manager import RecorderTermCfg
from mjlab.managers.reward_manager import RewardTermCfg
from mjlab.managers.termination_manager import TerminationTermCfg
from mjlab.sensor import ObjRef
from mjlab.tasks.velocity import mdp as velocity_mdp
from mjlab.tasks.velocity.config.g1.env_cfgs import unitree_g1_rough_env_cfg

from focusnav.geom_groups import OBSTACLE_GROUPS, TERRAIN_GROUP
from focusnav.grid import BevGridCfg
from focusnav.obstacles import make_moving_obstacle_cfgs
from focusnav.protocol import FOOT_FRICTION_RANGE
from focusnav.robots import BASE_BODY
from focusnav.sensors.group_contact import GroupContactSensorCfg
from focusnav.sensors.map_pattern import MapGridPatternCfg
from focusnav.sensors.map_sensor import MapRayCastSensorCfg
from focusnav.sim.config import nav_sim_cfg
from focusnav.tasks.nav import mdp
from focusnav.tasks.nav.mdp.curriculums import terrain_levels_nav
from focusnav.terrains.presets import (
  SCENARIOS,
  TILE_SIZE,
  nav_terrain_cfg,
  scenario_terrain_cfg,
)
from focusnav.terrains.sub_terrains import max_crowd

GOAL = "goal"
MAP_SENSOR = "map_rays"
OBSTACLE_CONTACT = "obstacle_contact"
ILLEGAL_CONTACT = "illegal_contact"
LABEL_SUPERSAMPLE = 3
"""The student's labels I_t and q_k: a cell is blocked when any of a k x k lattice
of points inside it lands on an obstacle. 3 since the labels were measured against
the points (docs/perception.md); 1 is the cell-centre rule of the oracle's maps and
of the older datasets and checkpoints."""


@dataclass(kw_only=True)
class NavEnvCfg(ManagerBasedRlEnvCfg):
  """mjlab's env config plus the one grid of the navigation tasks.

  The privileged maps, the point-cloud crop and (through the student's model config)
  the BEV all read ``grid``; ``--env.grid.x-range '(-1, 5)'`` changes all of them. On
  construction the grid is bound into the configs that need it at build time (the
  map ray pattern, the LiDAR's downsampling radius), so they can never disagree.
  """

  grid: BevGridCfg = field(default_factory=BevGridCfg)
  """Robot-centred, yaw-aligned grid of the maps, the cloud crop and the BEV."""

  def __post_init__(self) -> None:
    self.bind_grid()

  def bind_grid(self) -> None:
    """Point every grid-using sensor config at ``grid`` (call after adding sensors)."""
    for sensor in self.scene.sensors or ():
      pattern = getattr(sensor, "pattern", None)
      if isinstance(pattern, MapGridPatternCfg):
        pattern.grid = self.grid
      if hasattr(sensor, "grid"):
        sensor.grid = self.grid


def _nav_env_cfg(base: ManagerBasedRlEnvCfg, grid: BevGridCfg) -> NavEnvCfg:
  """``NavEnvCfg`` with every field of ``base``."""
  values = {f.name: getattr(base, f.name) for f in dataclasses.fields(base) if f.init}
  return NavEnvCfg(**values, grid=grid)


FALL_WEIGHT = -500.0
"""Reward rate of a failure's step (a fall, illegal contact, NaN or blow-up; not a
time-out, not ``no_moving``); with the env step's dt (0.02 s) a fall costs 10, more
than walking away from the goal for a whole episode loses (``docs/reward.md``)."""

GALLANT_WEIGHTS = {"velocity_direction": 2.0, "reaching_target": 1.0, "stall": -1.0}
"""Gallant's task-shaping weights (its G1 navigation config), per second."""

NO_MOVING = "no_moving"
"""Termination name: under 1 m from the start after ``NO_MOVING_AFTER`` s plus the
budget's turn time (training only)."""

NO_MOVING_AFTER = 6.0
"""[s] Gallant checks 1 m after 4 s. The G1 prior turns on the spot and starts
slowly: on 24 first episodes of the flat oracle task the pilot was still within
1 m of its start in 9 (4 s + turn time), 3 (6 s + turn time) and 1 (8 s + turn
time); 6 s keeps the check close to Gallant's and cuts few of the pilot's episodes."""

_VELOCITY_ONLY_REWARDS = ("track_linear_velocity", "track_angular_velocity")
"""mjlab's G1 rewards that only make sense for a twist command: dropped."""

GAIT = "gait"
GAIT_REWARDS = (
  "pose",
  "air_time",
  "foot_clearance",
  "foot_swing_height",
  "foot_slip",
  "soft_landing",
)
"""mjlab's G1 gait rewards, kept with their weights and rewired to the ``gait``
command (a twist derived from the goal)."""


def _map_sensor(grid: BevGridCfg) -> MapRayCastSensorCfg:
  pattern = MapGridPatternCfg(grid=grid)
  return MapRayCastSensorCfg(
    name=MAP_SENSOR,
    frame=ObjRef(type="body", name=BASE_BODY, entity="robot"),
    ray_alignment="yaw",
    pattern=pattern,
    max_distance=pattern.origin_height + 5.0,
    exclude_parent_body=True,
    include_geom_groups=(TERRAIN_GROUP, *OBSTACLE_GROUPS),
  )


def oracle_env_cfg(
  terrain: Literal["rough", "flat", "unstructured"] = "rough",
  num_obstacles: int = 4,
  play: bool = False,
  num_rows: int = 10,
  map_source: Literal["cache", "rays"] = "cache",
  grid: BevGridCfg | None = None,
  crowd: bool = False,
) -> NavEnvCfg:
  """GuideOracle env config.

  Args:
    terrain: ``rough`` (all sub-terrains, curriculum), ``flat`` or ``unstructured``.
    num_obstacles: Moving obstacles per env (0 for a static world).
    play: Evaluation variant: no observation noise, no pushes, random levels.
    num_rows: Curriculum levels (rows of the terrain grid).
    map_source: How the privileged maps see the static world: ``cache`` (a surface
      grid cast once, sampled per step; moving obstacles added analytically) or
      ``rays`` (one vertical ray per cell per step). See ``privileged_maps``.
    grid: The grid of the maps and the student's view (default ``BevGridCfg()``).
    crowd: Add crowd tiles to the terrain (a column of ``CrowdTerrainCfg``: 8-16
      people per tile, three quarters of them across the robot-goal line; paper:
      crowd-dense scenes); the people are added to the scene (``sync_crowd``).
  """
  grid = grid if grid is not None else BevGridCfg()
  cfg = unitree_g1_rough_env_cfg(play=False)
  gen = nav_terrain_cfg(terrain, num_rows=num_rows, curriculum=not play, crowd=crowd)
  assert cfg.scene.terrain is not None
  cfg.scene.terrain.terrain_generator = gen
  cfg.scene.terrain.max_init_terrain_level = max(0, num_rows // 2 - 1)

  # Scene: robot, moving obstacles, map rays, collision sensors.
  obstacles = make_moving_obstacle_cfgs(num_obstacles)
  cfg.scene.entities.update(obstacles)
  sensors = [s for s in cfg.scene.sensors or () if s.name != "terrain_scan"]
  # With the cache no rays are cast per step (the cache build and the reachability
  # rays use a BatchRaycaster, which brings its own BVH when no sensor has one).
  if map_source == "rays":
    sensors.append(_map_sensor(grid))
  # One pass over the contact list each, instead of a MuJoCo contact sensor per
  # obstacle entity and per body (see focusnav.sensors.group_contact).
  sensors.append(GroupContactSensorCfg(name=OBSTACLE_CONTACT, groups=OBSTACLE_GROUPS))
  contact_names = [OBSTACLE_CONTACT]
  sensors.append(
    GroupContactSensorCfg(
      name=ILLEGAL_CONTACT, body_pattern="pelvis|torso_link", groups=(TERRAIN_GROUP,)
    )
  )
  cfg.scene.sensors = tuple(sensors)
  cfg.sim = nav_sim_cfg(cfg.sim)  # adds --env.sim.backend warp|mujoco-c
  cfg.sim.nconmax = 80
  # Many more static geoms than mjlab's G1 world (pillars, stairs, gap rings):
  # sweep-and-prune beat the default all-pairs broadphase on CPU (docs/benchmarks.md).
  cfg.sim.mujoco.broadphase = "sap_segmented"
  cfg.sim.njmax = 1500

  # Command.
  cfg.commands = {
    GOAL: mdp.GoalCommandCfg(
      tile_half=TILE_SIZE / 2,
      obstacle_names=tuple(obstacles),
      collision_sensor_names=tuple(contact_names),
    ),
    GAIT: mdp.GaitCommandCfg(goal_command_name=GOAL),
  }
  cfg.commands[GAIT].success_radius = cfg.commands[GOAL].success_radius
  # The metrics see each episode's terminal state (an arrival at T_max, a fall).
  cfg.recorders = {
    "goal_terminal_state": RecorderTermCfg(
      func=mdp.GoalTerminalState, params={"command_name": GOAL}
    )
  }
  # Protocol v2: the feet's friction on the range the locomotion prior was trained
  # on (mjlab's default reaches 0.3), in training and evaluation alike.
  cfg.events["foot_friction"].params["ranges"] = FOOT_FRICTION_RANGE

  # Observations: proprioception + c_t (1D) and the two maps (2D, [B, 2, H, W]).
  for group in ("actor", "critic"):
    terms = cfg.observations[group].terms
    terms.pop("height_scan", None)
    terms.pop("command", None)
    terms["command"] = ObservationTermCfg(
      func=envs_mdp.generated_commands, params={"command_name": GOAL}
    )
  cfg.observations["maps"] = ObservationGroupCfg(
    terms={
      "maps": ObservationTermCfg(
        func=mdp.privileged_maps,
        params={
          "sensor_name": MAP_SENSOR,
          "source": map_source,
          "obstacle_names": tuple(obstacles),
        },
      )
    },
    concatenate_terms=True,
    enable_corruption=False,
  )

  # Rewards.
  for name in _VELOCITY_ONLY_REWARDS:
    cfg.rewards.pop(name, None)
  for name in GAIT_REWARDS:
    cfg.rewards[name].params["command_name"] = GAIT
  cfg.rewards["task"] = RewardTermCfg(
    func=mdp.track_target_position,
    weight=10.0,
    params={"command_name": GOAL, "window_fraction": 0.25, "min_window": 1.0},
  )
  cfg.rewards["orientation"] = RewardTermCfg(
    func=mdp.track_target_orientation,
    weight=0.5,
    params={"command_name": GOAL, "delta_yaw": 1.0},
  )
  cfg.rewards["obstacle_collision"] = RewardTermCfg(
    func=mdp.obstacle_collision,
    weight=-2.0,
    params={"sensor_names": tuple(contact_names)},
  )
  # Gallant's task shaping; no survival term (Gallant has none). The velocity
  # direction is Rudin et al.'s exploration bias: its weight decays once eq. 2 pays
  # half its maximum (the ``velocity_bias`` curriculum below).
  cfg.rewards["velocity_direction"] = RewardTermCfg(
    func=mdp.velocity_direction,
    weight=GALLANT_WEIGHTS["velocity_direction"],
    params={"command_name": GOAL},
  )
  cfg.rewards["reaching_target"] = RewardTermCfg(
    func=mdp.reaching_target,
    weight=GALLANT_WEIGHTS["reaching_target"],
    params={"command_name": GOAL, "radius": 0.2, "window": 2.0},
  )
  cfg.rewards["stall"] = RewardTermCfg(
    func=mdp.stall, weight=GALLANT_WEIGHTS["stall"], params={"command_name": GOAL}
  )
  cfg.rewards["fall"] = RewardTermCfg(
    func=mdp.failed, weight=FALL_WEIGHT, params={"exclude": (NO_MOVING,)}
  )

  # Terminations: fall (orientation, illegal contact), NaN or blow-up, time budget.
  cfg.terminations["goal_time_out"] = TerminationTermCfg(
    func=mdp.goal_time_out, params={"command_name": GOAL}, time_out=True
  )
  cfg.terminations["illegal_contact"] = TerminationTermCfg(
    func=velocity_mdp.illegal_contact, params={"sensor_name": ILLEGAL_CONTACT}
  )
  cfg.terminations["nan_detection"] = TerminationTermCfg(func=envs_mdp.nan_detection)
  cfg.terminations["state_blow_up"] = TerminationTermCfg(func=mdp.state_blow_up)
  cfg.terminations[NO_MOVING] = TerminationTermCfg(
    func=mdp.no_moving_termination,
    params={"command_name": GOAL, "min_displacement": 1.0, "after": NO_MOVING_AFTER},
  )
  cfg.terminations["fell_over"].params["limit_angle"] = math.radians(60.0)
  cfg.episode_length_s = 20.0

  # Curricula: terrain level on navigation outcome; the exploration bias's decay.
  cfg.curriculum = {
    "terrain_levels": CurriculumTermCfg(
      func=terrain_levels_nav, params={"command_name": GOAL}
    ),
    "velocity_bias": CurriculumTermCfg(
      func=mdp.VelocityBiasDecay,
      params={
        "bias_name": "velocity_direction",
        "task_name": "task",
        "task_max": 1.0,
        "threshold": 0.5,
        "decay_steps": 2400,
        "horizon": 200.0,
      },
    ),
  }

  if play:
    cfg.commands[GOAL].record_episodes = True
    cfg.commands[GOAL].end_at_arrival = True
    cfg.terminations["goal_reached"] = TerminationTermCfg(
      func=mdp.goal_reached, params={"command_name": GOAL}, time_out=True
    )
    cfg.observations["actor"].enable_corruption = False
    cfg.events.pop("push_robot", None)
    cfg.terminations.pop(NO_MOVING)  # evaluation runs every episode to T_max
    cfg.curriculum = {}
  out = _nav_env_cfg(cfg, grid)
  sync_crowd(out)
  return out


PERSON_PREFIX = "person_"
"""Entity names of the crowd's people: ``person_0``, ``person_1``, ..."""


def sync_crowd(cfg: NavEnvCfg) -> None:
  """Give the scene as many people as the terrain's largest crowd tile holds
  (``focusnav.terrains.sub_terrains.CrowdTerrainCfg``; none without crowd tiles) and
  point the goal command and every map term at them. Call again after replacing the
  terrain generator."""
  gen = cfg.scene.terrain.terrain_generator if cfg.scene.terrain else None
  count = max_crowd(gen.sub_terrains) if gen is not None else 0
  for name in [n for n in cfg.scene.entities if n.startswith(PERSON_PREFIX)]:
    del cfg.scene.entities[name]
  people = {
    f"{PERSON_PREFIX}{i}": v
    for i, v in enumerate(make_moving_obstacle_cfgs(count, people_only=True).values())
  }
  cfg.scene.entities.update(people)
  command = cfg.commands[GOAL]
  others = tuple(n for n in command.obstacle_names if not n.startswith(PERSON_PREFIX))
  command.obstacle_names = (*others, *people)
  command.crowd_names = tuple(people)
  for group in cfg.observations.values():
    for term in group.terms.values():
      if "obstacle_names" in (term.params or {}):
        term.params["obstacle_names"] = command.obstacle_names


def scenario_env_cfg(
  name: str,
  num_envs: int = 1,
  num_rows: int = 5,
  student: bool = False,
  label_supersample: int = LABEL_SUPERSAMPLE,
) -> NavEnvCfg:
  """Evaluation config of scenario ``name`` (``focusnav.terrains.presets.SCENARIOS``):
  its world, its moving obstacles, the -Play settings; ``student`` adds the student's
  sensors and labels (``label_supersample``: ``student_env_cfg``'s)."""
  if name not in SCENARIOS:
    raise ValueError(f"unknown scenario {name!r}; valid: {', '.join(SCENARIOS)}")
  sc = SCENARIOS[name]
  kw = {"label_supersample": label_supersample} if student else {}
  make = student_env_cfg if student else oracle_env_cfg
  cfg = make(
    "flat", num_obstacles=sc.moving_obstacles, play=True, num_rows=num_rows, **kw
  )
  cfg.scene.terrain.terrain_generator = scenario_terrain_cfg(name, num_rows)
  cfg.scene.terrain.max_init_terrain_level = num_rows - 1
  cfg.scene.num_envs = num_envs
  sync_crowd(cfg)
  return cfg


# --- student ------------------------------------------------------------------------

LIDAR_SENSOR = "lidar"
DEPTH_SENSOR = "depth"
PROPRIO_TERMS = (
  "base_ang_vel",
  "projected_gravity",
  "joint_pos",
  "joint_vel",
  "actions",
)
"""Terms of S_p, in order: what the G1's IMU and encoders give (no base velocity)."""


def student_env_cfg(
  terrain: Literal["rough", "flat", "unstructured"] = "rough",
  num_obstacles: int = 4,
  play: bool = False,
  num_rows: int = 10,
  noise: bool | None = None,
  lidar_max_points: int = 1536,
  lidar_voxel: float = 0.1,
  grid: BevGridCfg | None = None,
  num_waypoints: int = 5,
  waypoint_clearance: float = 0.25,
  crowd: bool = False,
  label_supersample: int = LABEL_SUPERSAMPLE,
) -> NavEnvCfg:
  """The oracle's world and rewards seen through the student's sensors (paper §IV-A),
  without the ``no_moving`` termination.

  Observation groups:
    student: dict of S_p terms (``PROPRIO_TERMS``), ``command`` c_t [B, 4] and
      ``cloud`` P_LC [B, P, 5] (``CLOUD_CHANNELS``: x, y, z, valid, source).
    teacher: the oracle's actor observations, unchanged (``maps`` as for the oracle).
    ground_truth: ``traversability`` I_t [B, H, W], ``waypoints`` q_1..q_N [B, N, 2]
      (yaw frame, q_1 nearest the robot; ``focusnav.planning``) and ``stability``
      S_m [B, 1]: the labels of L_t, L_p and L_g, never fed to the student.

  Args:
    terrain, num_obstacles, play, num_rows, crowd: As ``oracle_env_cfg``.
    noise: Sensor noise and randomisation; default on for training, off for play.
    lidar_max_points: LiDAR budget of P_LC after voxel downsampling.
    lidar_voxel: Voxel side of the LiDAR downsampling [m].
    grid: As ``oracle_env_cfg``; the cloud is cropped to it.
    num_waypoints: N of the ground-truth waypoints (the student's N).
    waypoint_clearance: The robot's footprint radius for the waypoint planner [m].
    label_supersample: k: the labels I_t and q_k mark a cell blocked when any of a
      k x k lattice of points inside it lands on an obstacle (1: its centre alone,
      as the oracle's own maps, which stay so).
  """
  from focusnav.sensors.noise import SensorNoiseCfg, exact
  from focusnav.sensors.student_sensors import DepthCameraSensorCfg, LidarSensorCfg

  cfg = oracle_env_cfg(
    terrain,
    num_obstacles=num_obstacles,
    play=play,
    num_rows=num_rows,
    grid=grid,
    crowd=crowd,
  )
  # Distillation learns from the teacher's actions, not from the reward: an episode
  # is not cut for standing still, since the pilot waits for crossing obstacles.
  cfg.terminations.pop(NO_MOVING, None)
  noisy = (not play) if noise is None else noise
  dt = cfg.sim.mujoco.timestep * cfg.decimation
  cfg.scene.sensors = (
    *cfg.scene.sensors,
    LidarSensorCfg(
      name=LIDAR_SENSOR,
      policy_dt=dt,
      noise=SensorNoiseCfg() if noisy else exact(),
      voxel_size=lidar_voxel,
    ),
    DepthCameraSensorCfg(
      name=DEPTH_SENSOR,
      policy_dt=dt,
      noise=SensorNoiseCfg() if noisy else exact(),
      seed=1,
    ),
  )

  actor = cfg.observations.pop("actor")
  cfg.observations["teacher"] = actor
  student_terms = {name: copy.deepcopy(actor.terms[name]) for name in PROPRIO_TERMS}
  student_terms["command"] = copy.deepcopy(actor.terms["command"])
  student_terms["cloud"] = ObservationTermCfg(
    func=mdp.fused_point_cloud,
    params={
      "lidar_name": LIDAR_SENSOR,
      "depth_name": DEPTH_SENSOR,
      "lidar_max_points": lidar_max_points,
    },
  )
  cfg.observations["student"] = ObservationGroupCfg(
    terms=student_terms,
    concatenate_terms=False,
    enable_corruption=actor.enable_corruption,
  )
  maps_params = dict(cfg.observations["maps"].terms["maps"].params)
  maps_params["supersample"] = label_supersample
  cfg.observations["ground_truth"] = ObservationGroupCfg(
    terms={
      "traversability": ObservationTermCfg(
        func=mdp.traversability_map, params=dict(maps_params)
      ),
      "waypoints": ObservationTermCfg(
        func=mdp.ground_truth_waypoints,
        params={
          **maps_params,
          "command_name": GOAL,
          "num_waypoints": num_waypoints,
          "clearance": waypoint_clearance,
        },
      ),
      "stability": ObservationTermCfg(func=mdp.stability),
    },
    concatenate_terms=False,
    enable_corruption=False,
  )
  cfg.bind_grid()
  return cfg


def sensorless_student_env_cfg(cfg: NavEnvCfg, keep_teacher: bool = True) -> NavEnvCfg:
  """A copy of a student task's config without what only the student's perception
  reads: the LiDAR and depth sensors, the ``cloud`` term and the ``ground_truth``
  group (its labels). The ``student`` group keeps S_p and c_t; the world, the
  rewards and the terminations are unchanged. The gait warm start (``focusnav
  gait``) steps it at a fraction of a sensing step's cost.

  Args:
    cfg: A student task's env config (not modified).
    keep_teacher: Keep the oracle's groups (``teacher``, ``maps``, ``critic``); the
      pilot reads none of them (it reads the env's state), and without them a step
      ran 1.24x as fast (32 envs, the C backend).

  Raises:
    ValueError: ``cfg`` is not a student task's (no ``student`` group with a cloud).
  """
  student = cfg.observations.get("student")
  if student is None or "cloud" not in student.terms:
    raise ValueError(
      "not a student task's env config: it has no student group with a cloud "
      f"(groups: {', '.join(cfg.observations)})"
    )
  out = copy.deepcopy(cfg)
  out.scene.sensors = tuple(
    s for s in out.scene.sensors if s.name not in (LIDAR_SENSOR, DEPTH_SENSOR)
  )
  del out.observations["student"].terms["cloud"]
  out.observations.pop("ground_truth", None)
  if not keep_teacher:
    out.observations = {"student": out.observations["student"]}
  return out


PILOT_UNREAD_GROUPS = ("maps", "critic")
"""The oracle's groups in a student task that a distillation from the pilot does not
read: the maps and the critic's inputs (its ``teacher`` group, S_p and c_t, stays
for the runner's placeholder teacher)."""


def distillation_env_cfg(
  cfg: NavEnvCfg,
  pilot_teacher: bool,
  waypoint_labels: bool,
  traversability_labels: bool = True,
) -> NavEnvCfg:
  """A copy of a student task's config with only what a distillation reads.

  Args:
    cfg: A student task's env config (not modified).
    pilot_teacher: The teacher is the pilot, which reads the env's state and none of
      the oracle's groups: ``maps`` and ``critic`` are left out (the ``teacher``
      group, S_p and c_t, stays for the runner's placeholder teacher).
    waypoint_labels: The update reads the ground-truth waypoints (a variant with
      waypoints whose predictor learns); without, the planner's labels are left
      out of ``ground_truth``.
    traversability_labels: The update reads I_t (a traversability decoder that
      learns); without, I_t is left out of ``ground_truth`` too (a frozen
      perception's L_t has no gradient).

  Raises:
    ValueError: ``cfg`` has no ``ground_truth`` group (not a student task's).
  """
  if "ground_truth" not in cfg.observations:
    raise ValueError(
      "not a student task's env config: it has no ground_truth group "
      f"(groups: {', '.join(cfg.observations)})"
    )
  out = copy.deepcopy(cfg)
  if pilot_teacher:
    for name in PILOT_UNREAD_GROUPS:
      out.observations.pop(name, None)
  if not waypoint_labels:
    out.observations["ground_truth"].terms.pop("waypoints", None)
  if not traversability_labels:
    out.observations["ground_truth"].terms.pop("traversability", None)
  return out


def student_evaluation_env_cfg(cfg: NavEnvCfg) -> NavEnvCfg:
  """A copy of a student scenario's config with only what evaluating a student reads:
  the ``student`` group (the policy) and I_t in ``ground_truth`` (the recorder's
  truncation maps). The oracle's maps and critic inputs and the planner's waypoint
  labels are left out, as for a distillation from the pilot with frozen waypoints
  (``distillation_env_cfg``); the episodes stay the same.

  Raises:
    ValueError: ``cfg`` is not a student task's config.
  """
  return distillation_env_cfg(cfg, pilot_teacher=True, waypoint_labels=False)


def _require_group(cfg: NavEnvCfg, group: str) -> None:
  """Raise ``ValueError`` naming the env's groups if ``cfg`` has no observation
  group ``group``."""
  if group not in cfg.observations:
    raise ValueError(
      f"observation group {group!r} not in the env ({sorted(cfg.observations)})"
    )


def with_observation_history(
  cfg: NavEnvCfg, group: str, history: dict[str, int]
) -> NavEnvCfg:
  """A copy of ``cfg`` whose ``group`` keeps the given per-term history (``{term:
  frames}``, flattened oldest to newest, mjlab's layout), as an oracle checkpoint
  trained with ``--env.observations.actor.history-length`` reads its actor group
  (``focusnav.learning.checkpoint.actor_history_of``). ``{}`` returns ``cfg``.

  Raises:
    ValueError: ``group`` or one of the terms is not in ``cfg``.
  """
  if not history:
    return cfg
  _require_group(cfg, group)
  out = copy.deepcopy(cfg)
  terms = out.observations[group].terms
  unknown = sorted(set(history) - set(terms))
  if unknown:
    raise ValueError(
      f"the checkpoint's history names terms {unknown} that group {group!r} lacks "
      f"({sorted(terms)})"
    )
  out.observations[group].history_length = None  # the per-term lengths rule
  for name, frames in history.items():
    if frames < 1:
      raise ValueError(f"history of {group}/{name} must be >= 1 frame, got {frames}")
    # A copy of the term: groups may share term objects (mjlab's G1 actor and
    # critic do), and only this group's gets the history.
    terms[name] = dataclasses.replace(
      terms[name], history_length=int(frames), flatten_history_dim=True
    )
  return out


PRIOR_NOISE_TERMS = {
  "base_ang_vel": "base_ang_vel",
  "projected_gravity": "projected_gravity",
  "dof_pos": "joint_pos",
  "dof_vel": "joint_vel",
}
"""The prior's proprioceptive terms (``prior_contract.TRAINING_NOISE``) -> the
env's observation terms that carry them."""


def with_prior_noise(cfg: NavEnvCfg, group: str = "actor") -> NavEnvCfg:
  """A copy of ``cfg`` whose ``group`` adds to the terms the locomotion prior reads
  the noise holosoma trained it with (``prior_contract.TRAINING_NOISE``: uniform,
  none on the IMU terms) instead of mjlab's G1 noise: for an actor whose action
  head is the frozen prior (``focusnav train --head prior``). The group's other
  terms and ``enable_corruption`` are kept.

  Raises:
    ValueError: ``group`` is not in ``cfg`` or lacks one of the terms.
  """
  from mjlab.utils.noise import UniformNoiseCfg

  from focusnav.prior_contract import TRAINING_NOISE

  _require_group(cfg, group)
  out = copy.deepcopy(cfg)
  terms = out.observations[group].terms
  for prior_name, name in PRIOR_NOISE_TERMS.items():
    if terms.get(name) is None:
      raise ValueError(f"observation group {group!r} has no term {name!r}")
    n = TRAINING_NOISE[prior_name]
    noise = UniformNoiseCfg(n_min=-n, n_max=n) if n > 0 else None
    # A copy of the term: mjlab's G1 actor and critic share term objects.
    terms[name] = dataclasses.replace(terms[name], noise=noise)
  return out


def observation_history(cfg: NavEnvCfg, group: str) -> dict[str, int]:
  """``{term: frames}`` of the terms of ``group`` that ``cfg`` gives a history (a
  group-level ``history_length`` for all its terms, else each term's own), as mjlab's
  observation manager resolves them; ``{}`` for none or no such group."""
  if group not in cfg.observations:
    return {}
  g = cfg.observations[group]
  out = {}
  for name, term in g.terms.items():
    if term is None:
      continue
    frames = g.history_length if g.history_length is not None else term.history_length
    if frames > 0:
      out[name] = int(frames)
  return out
