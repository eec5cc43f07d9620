"""``focusnav label-agreement``: do the traversability labels agree with the points?

For kinematic frames of a scenario (``focusnav.perception.capture``: the robot placed,
the sensors cast), each valid point of the fused cloud is matched to the obstacle
geom it lies on (signed distance within ``tolerance``; static pillars and boxes from
the model, moving obstacles at their pose), and the share of those obstacle points
that fall in cells I_t labels traversable is counted per obstacle kind. The same
placements are labelled with each ``supersample`` (``student_env_cfg``'s
``label_supersample``: 1 is the centre rule), so the rules are compared on the same
points. The robot's own body is outside the sensors' geom groups unless
``self_occlusion``; the report also counts the points within ``near_radius`` of the
base (above the ground under it), and how many of them lie on no obstacle.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class LabelAgreementConfig:
  """Label-versus-point agreement on kinematic frames."""

  scenario: str = "unstructured-dynamic"
  frames: int = 200
  """Frames per labelling rule (rounded up to whole batches of ``num_envs``)."""
  num_envs: int = 8
  supersample: tuple[int, ...] = (1, 3)
  """Labelling rules compared: k x k points per cell (1: the cell centre)."""
  seed: int = 0
  """Placements (the same for every rule)."""
  terrain_seed: int = 4242
  """The terrain's seed (a world not used for training frames)."""
  num_rows: int = 5
  tolerance: float = 0.05
  """A point within this of an obstacle's surface lies on it [m] (the sensors'
  range noise is a few cm)."""
  near_radius: float = 0.5
  """Points this close to the base (in xy) and above ``body_above`` below it are
  counted apart: where the robot's own body is [m]."""
  body_above: float = 0.5
  """How far below the base that count reaches [m] (the base stands about 0.78 m
  above the feet: the ground under the robot is left out)."""
  json: str | None = None
  """Report path (none: printed only)."""
  device: str | None = None


def _static_obstacles(env) -> dict[str, tuple]:
  """The static obstacle geoms (``PILLAR_GROUP``) of the model, world frame:
  cylinders (centres [G, 3], radii [G], half heights [G]) and boxes (centres
  [G, 3], rotations [G, 3, 3], half extents [G, 3])."""
  import mujoco
  import numpy as np
  import torch

  from focusnav.geom_groups import PILLAR_GROUP

  m = env.sim.mj_model
  d = mujoco.MjData(m)
  mujoco.mj_kinematics(m, d)
  static = (m.geom_group == PILLAR_GROUP) & (m.body_mocapid[m.geom_bodyid] < 0)
  dev = env.device

  def rows(mask):
    ids = np.nonzero(mask)[0]
    return (
      torch.as_tensor(d.geom_xpos[ids], dtype=torch.float32, device=dev),
      torch.as_tensor(
        d.geom_xmat[ids].reshape(-1, 3, 3), dtype=torch.float32, device=dev
      ),
      torch.as_tensor(m.geom_size[ids], dtype=torch.float32, device=dev),
    )

  cyl = rows(static & (m.geom_type == mujoco.mjtGeom.mjGEOM_CYLINDER))
  box = rows(static & (m.geom_type == mujoco.mjtGeom.mjGEOM_BOX))
  return {
    "pillar": (cyl[0], cyl[2][:, 0], cyl[2][:, 1]),
    "static_box": (box[0], box[1], box[2]),
  }


def _point_kinds(env, points_w, valid, static, tolerance: float):
  """[B, P] kind id (``KINDS``; -1 none) of world points [B, P, 3]: the nearest
  obstacle surface within ``tolerance``."""
  import torch

  from focusnav.perception.agreement import KINDS, box_sdf, cylinder_sdf
  from focusnav.tasks.nav.env_cfgs import GOAL

  b, p = valid.shape
  best = torch.full((b, p), float("inf"), device=points_w.device)
  kind = torch.full((b, p), -1, dtype=torch.long, device=points_w.device)

  def take(sdf, k):  # sdf [B, P] distance to kind k's nearest geom
    nonlocal best, kind
    closer = (sdf.abs() < tolerance) & (sdf.abs() < best)
    best = torch.where(closer, sdf.abs(), best)
    kind = torch.where(closer, torch.full_like(kind, k), kind)

  centre, radius, half = static["pillar"]
  bc, brot, bhalf = static["static_box"]
  if len(radius):
    sdf = torch.stack(
      [
        cylinder_sdf(points_w[e], centre, radius, half).abs().min(-1).values
        for e in range(b)
      ]
    )
    take(sdf, KINDS.index("pillar"))
  if len(bhalf):
    sdf = torch.stack(
      [box_sdf(points_w[e], bc, brot, bhalf).abs().min(-1).values for e in range(b)]
    )
    take(sdf, KINDS.index("static_box"))
  goal = env.command_manager.get_term(GOAL)
  eye = torch.eye(3, device=points_w.device)[None]
  for name in goal.cfg.obstacle_names:
    o = env.scene[name]
    cylinder = o.cfg.shape == "cylinder"
    size = torch.tensor(o.cfg.size, device=points_w.device, dtype=torch.float32)
    centre = o.pos_w.clone()  # its bottom centre; the last size is the half height
    centre[:, 2] += size[-1]
    sdf = torch.stack(
      [
        cylinder_sdf(points_w[e], centre[e : e + 1], size[:1], size[1:])[:, 0]
        if cylinder
        else box_sdf(points_w[e], centre[e : e + 1], eye, size[None])[:, 0]
        for e in range(b)
      ]
    )
    take(sdf, KINDS.index("moving_cylinder" if cylinder else "moving_box"))
  return torch.where(valid, kind, torch.full_like(kind, -1))


def label_agreement(cfg: LabelAgreementConfig, progress=print) -> dict:
  """Run the comparison (module docstring); returns (and writes) the report."""
  import math

  import torch
  from mjlab.envs import ManagerBasedRlEnv

  import focusnav.tasks  # noqa: F401  (the physics backend switch)
  from focusnav.cloud_layout import unpack_cloud
  from focusnav.io import write_json
  from focusnav.perception.agreement import KINDS, agreement_counts, merge_counts
  from focusnav.perception.capture import PlacementCfg, capture
  from focusnav.tasks.nav.env_cfgs import scenario_env_cfg
  from focusnav.tasks.nav.mdp.observations import base_yaw
  from focusnav.workflows.common import choose_backend, default_device

  if not cfg.supersample or any(k < 1 for k in cfg.supersample):
    raise ValueError(f"--supersample takes whole numbers >= 1, got {cfg.supersample}")
  if cfg.frames < 1 or cfg.num_envs < 1:
    raise ValueError("--frames and --num-envs must be positive")
  device = cfg.device or default_device()
  batches = math.ceil(cfg.frames / cfg.num_envs)
  report = {
    "scenario": cfg.scenario,
    "frames": batches * cfg.num_envs,
    "seed": cfg.seed,
    "terrain_seed": cfg.terrain_seed,
    "tolerance_m": cfg.tolerance,
    "rules": {},
  }
  for k in cfg.supersample:
    env_cfg = scenario_env_cfg(
      cfg.scenario,
      num_envs=cfg.num_envs,
      num_rows=cfg.num_rows,
      student=True,
      label_supersample=k,
    )
    env_cfg.scene.terrain.terrain_generator.seed = cfg.terrain_seed
    env_cfg.seed = cfg.terrain_seed
    env_cfg.sim.backend = choose_backend(None, device)
    torch.manual_seed(cfg.terrain_seed)
    env = ManagerBasedRlEnv(env_cfg, device=device)
    try:
      static = _static_obstacles(env)
      grid = env.cfg.grid
      gen = torch.Generator(device=device).manual_seed(cfg.seed)
      counts: dict = {}
      near = {"points": 0, "on_no_obstacle": 0}
      for i in range(batches):
        if i % 8 == 0:
          env.reset()  # fresh obstacle trajectories (a reset draws them)
        frames = capture(env, PlacementCfg(), gen)
        pts, valid, _ = unpack_cloud(frames["cloud"])
        pose = frames["pose"]
        yaw = base_yaw(pose[:, 3:7])
        c, s = yaw.cos()[:, None], yaw.sin()[:, None]
        world = torch.stack(
          [
            pose[:, None, 0] + c * pts[..., 0] - s * pts[..., 1],
            pose[:, None, 1] + s * pts[..., 0] + c * pts[..., 1],
            pose[:, None, 2] + pts[..., 2],
          ],
          dim=-1,
        )
        kind = _point_kinds(env, world, valid, static, cfg.tolerance)
        merge_counts(
          counts, agreement_counts(kind, pts, valid, frames["traversability"], grid)
        )
        # Near the base and above the ground the feet stand on: where the robot's
        # own body would be, were it in the cloud.
        close = (
          valid
          & (pts[..., :2].norm(dim=-1) < cfg.near_radius)
          & (pts[..., 2] > -cfg.body_above)
        )
        near["points"] += int(close.sum())
        near["on_no_obstacle"] += int((close & (kind < 0)).sum())
        progress(f"[label-agreement] supersample {k}: batch {i + 1}/{batches}")
    finally:
      env.close()
    for name in KINDS:
      c = counts.get(name, {"points": 0, "in_free": 0})
      c["share_in_free"] = c["in_free"] / c["points"] if c["points"] else None
    total = {
      "points": sum(counts[n]["points"] for n in KINDS),
      "in_free": sum(counts[n]["in_free"] for n in KINDS),
    }
    total["share_in_free"] = (
      total["in_free"] / total["points"] if total["points"] else None
    )
    report["rules"][str(k)] = {"kinds": counts, "all": total, "near_base": near}
  if cfg.json:
    write_json(report, cfg.json)
  return report


def agreement_table(report: dict) -> str:
  """The report as a Markdown table: one row per rule, the share of obstacle points
  in free cells per kind (with the point count)."""
  from focusnav.perception.agreement import KINDS

  head = "| labels | " + " | ".join(KINDS) + " | all obstacle points | near the base |"
  lines = [head, "|" + "---|" * (len(KINDS) + 3)]
  for k, rule in report["rules"].items():
    cells = []
    for name in (*KINDS, None):
      c = rule["kinds"][name] if name else rule["all"]
      share = c["share_in_free"]
      cells.append("-" if share is None else f"{100 * share:.1f} % of {c['points']}")
    near = rule["near_base"]
    label = "cell centre" if k == "1" else f"{k}x{k} per cell"
    lines.append(
      f"| {label} | "
      + " | ".join(cells)
      + f" | {near['points']} ({near['on_no_obstacle']} on no obstacle) |"
    )
  return "\n".join(lines)
