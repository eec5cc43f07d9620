"""Moving obstacles: mocap bodies that shuttle along a segment inside their env tile.

Each obstacle is one mjlab entity (a mocap body, replicated per env). Its trajectory is a
straight segment ``a -> b`` (world frame, inside the env's tile) travelled back and forth
at constant speed. The pose is advanced in ``update(dt)``, which mjlab calls after every
physics sub-step, so the obstacle moves every physics step and sensors never see a stale
pose. Trajectories are (re)sampled by the goal command when an episode starts, because
some of them must cross the robot-goal line.

An obstacle stands on the ground under it: when a ``surface`` function is set (the goal
command sets vertical rays onto the static world), its bottom is put on the highest
ground under its footprint (the centre and eight points just inside its rim) at its
current position, every physics step; static obstacle tops (pillars) and void do not
count as ground. The positions of the next ``lookahead`` physics steps are known from
the trajectory, so their ground is found in one call when the previous batch runs out
(one ray cast per obstacle per env step when ``lookahead`` is the env's decimation).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import torch
from mjlab.entity import Entity, EntityCfg

from focusnav.geom_groups import MOVING_OBSTACLE_GROUP
from focusnav.obstacles.trajectories import triangle_wave

PARK_Z = -20.0
"""Height [m] at which inactive obstacles are parked, far below every terrain."""


def _obstacle_spec(shape: str, size: tuple[float, ...], rgba) -> mujoco.MjSpec:
  spec = mujoco.MjSpec()
  body = spec.worldbody.add_body(name="body", mocap=True, pos=(0.0, 0.0, PARK_Z))
  geom_type = {
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    "box": mujoco.mjtGeom.mjGEOM_BOX,
  }[shape]
  half_height = size[-1]
  body.add_geom(
    name="geom",
    type=geom_type,
    size=size if len(size) == 3 else (*size, 0.0),
    pos=(0.0, 0.0, half_height),
    rgba=rgba,
    group=MOVING_OBSTACLE_GROUP,
    contype=1,
    conaffinity=1,
  )
  return spec


@dataclass(kw_only=True)
class MovingObstacleCfg(EntityCfg):
  """A person-sized cylinder or a small-robot box moving on a random segment."""

  shape: str = "cylinder"
  """"cylinder" (a person) or "box" (a small robot)."""
  size: tuple[float, ...] = (0.25, 0.85)
  """Cylinder (radius, half-height) or box (hx, hy, hz) [m]."""
  speed_range: tuple[float, float] = (0.3, 1.2)
  """Speed along the segment [m/s]."""
  rgba: tuple[float, float, float, float] = (0.85, 0.2, 0.2, 1.0)

  def __post_init__(self) -> None:
    self.spec_fn = lambda: _obstacle_spec(self.shape, self.size, self.rgba)
    self.init_state = EntityCfg.InitialStateCfg(pos=(0.0, 0.0, PARK_Z))

  @property
  def radius(self) -> float:
    """Footprint radius [m] (circumscribed for boxes)."""
    if self.shape == "cylinder":
      return self.size[0]
    return float((self.size[0] ** 2 + self.size[1] ** 2) ** 0.5)

  def build(self) -> MovingObstacle:
    return MovingObstacle(self)


class MovingObstacle(Entity):
  """Mocap entity whose pose follows ``a + (b - a) * triangle_wave(phase)``."""

  cfg: MovingObstacleCfg

  def initialize(self, mj_model, model, data, device: str) -> None:
    super().initialize(mj_model, model, data, device)
    n = data.nworld
    self.start_w = torch.zeros(n, 2, device=device)
    """[B, 2] segment start, world frame [m]."""
    self.end_w = torch.zeros(n, 2, device=device)
    """[B, 2] segment end, world frame [m]."""
    self.speed = torch.zeros(n, device=device)
    """[B] speed along the segment [m/s]."""
    self.phase = torch.zeros(n, device=device)
    """[B] position on the triangle wave, in segment lengths."""
    self.ground_z = torch.full((n,), PARK_Z, device=device)
    """[B] z of the obstacle's bottom, world frame [m]."""
    self._pose = torch.zeros(n, 7, device=device)
    self._pose[:, 3] = 1.0
    self._delta = torch.zeros(n, 2, device=device)
    """[B, 2] end - start [m] (kept with the segment)."""
    self._length = torch.full((n,), 1e-6, device=device)
    """[B] segment length [m], at least 1e-6."""
    self._all_ids = torch.arange(n, device=device)
    self.surface: Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]] | None = (
      None
    )
    """World xy of all envs [B, N, 2] -> (height of the first static surface [B, N]
    (NaN: void), whether it is a static obstacle [B, N]); None keeps ``ground_z``."""
    self.lookahead = 1
    """Physics steps whose standing heights are found in one ``surface`` call."""
    self._rim = footprint_samples(self.cfg).to(device)  # [F, 2]
    self._ahead = torch.zeros(n, 0, device=device)
    """[B, L] bottom z at this and the next L - 1 physics steps' positions [m]."""
    self._cursor = 0
    """Column of ``_ahead`` for the current physics step."""
    self._active = False
    """Whether any env has this obstacle out (not parked)."""

  def set_trajectory(
    self,
    env_ids: torch.Tensor,
    start_w: torch.Tensor,
    end_w: torch.Tensor,
    speed: torch.Tensor,
    ground_z: torch.Tensor,
    phase: torch.Tensor | None = None,
  ) -> None:
    """Give envs ``env_ids`` a new segment ([K, 2] each), speed [K] and bottom z [K]."""
    self.start_w[env_ids] = start_w
    self.end_w[env_ids] = end_w
    self.speed[env_ids] = speed
    self.ground_z[env_ids] = ground_z
    self.phase[env_ids] = 0.0 if phase is None else phase
    self._write_pose(env_ids)

  def set_phase(self, env_ids: torch.Tensor, phase: torch.Tensor) -> None:
    """Jump envs ``env_ids`` to ``phase`` [K] of their motion (0-1 out, 1-2 back)."""
    self.phase[env_ids] = phase
    self._write_pose(env_ids)

  def park(self, env_ids: torch.Tensor) -> None:
    """Move envs' obstacle far below the world (inactive)."""
    self.speed[env_ids] = 0.0
    self.ground_z[env_ids] = PARK_Z
    self._write_pose(env_ids)

  @property
  def pos_w(self) -> torch.Tensor:
    """[B, 3] current position of the obstacle's bottom centre, world frame [m]."""
    return self._pose[:, :3]

  def update(self, dt: float) -> None:
    super().update(dt)
    # Every physics step, all envs: a few whole-tensor ops, no gathers by env id.
    self.phase += self.speed * dt / self._length
    frac = triangle_wave(self.phase).unsqueeze(-1)
    torch.addcmul(self.start_w, frac, self._delta, out=self._pose[:, 0:2])
    if self.surface is not None and self._active:
      if self._cursor >= self._ahead.shape[1]:
        self._look_ahead(dt)
      self._pose[:, 2] = self._ahead[:, self._cursor]
      self._cursor += 1
    self.write_mocap_pose_to_sim(self._pose, env_ids=self._all_ids)

  def xy_at_phase(self, phase: torch.Tensor) -> torch.Tensor:
    """[B, L, 2] centres (world frame) at phases [B, L] of each env's motion."""
    frac = triangle_wave(phase).unsqueeze(-1)  # [B, L, 1]
    return self.start_w[:, None, :] + frac * self._delta[:, None, :]

  def phase_after(self, seconds: torch.Tensor) -> torch.Tensor:
    """[B, T] each env's phase ``seconds`` [T] from now."""
    return self.phase[:, None] + self.speed[:, None] * seconds / self._length[:, None]

  def _look_ahead(self, dt: float) -> None:
    """Standing heights at the current position and the next ``lookahead - 1``
    physics steps' positions along the trajectory, all envs."""
    steps = torch.arange(
      self.lookahead, device=self.phase.device, dtype=self.phase.dtype
    )
    phase = self.phase[:, None] + steps * (self.speed * dt / self._length)[:, None]
    self._ahead = self._standing_z(self.xy_at_phase(phase), self.ground_z)
    self._cursor = 0

  def _standing_z(self, xy: torch.Tensor, fallback: torch.Tensor) -> torch.Tensor:
    """[B, L] bottom z on the highest ground under the footprint at ``xy`` [B, L, 2]
    (all envs); ``fallback`` [B] where no ground is found and for parked obstacles."""
    assert self.surface is not None
    b, steps = xy.shape[:2]
    points = (xy[:, :, None, :] + self._rim).reshape(b, -1, 2)
    top, obstacle = self.surface(points)
    top = torch.where(obstacle | torch.isnan(top), -math.inf, top)
    ground = top.view(b, steps, -1).amax(dim=-1)
    use = torch.isfinite(ground) & (fallback > PARK_Z)[:, None]
    return torch.where(use, ground, fallback[:, None])

  def _write_pose(self, env_ids) -> None:
    self._delta[env_ids] = self.end_w[env_ids] - self.start_w[env_ids]
    self._length[env_ids] = self._delta[env_ids].norm(dim=-1).clamp(min=1e-6)
    frac = triangle_wave(self.phase[env_ids]).unsqueeze(-1)
    xy = self.start_w[env_ids] + frac * self._delta[env_ids]
    self._pose[env_ids, 0:2] = xy
    # One host sync per trajectory change: an obstacle parked in every env (a crowd's
    # people off crowd tiles) casts no rays.
    self._active = bool((self.ground_z > PARK_Z).any())
    if self.surface is None or not self._active:
      self._pose[env_ids, 2] = self.ground_z[env_ids]
    else:  # all envs: the surface casts for all; the others keep their height
      now = self._standing_z(self._pose[:, None, 0:2], self.ground_z)[:, 0]
      self._pose[env_ids, 2] = now[env_ids]
      self._cursor = self._ahead.shape[1]  # the next physics step looks ahead anew
    self.write_mocap_pose_to_sim(self._pose[env_ids], env_ids=env_ids)


def footprint_samples(cfg: MovingObstacleCfg, inset: float = 0.95) -> torch.Tensor:
  """[F, 2] points of the footprint relative to its centre: the centre and eight
  points just inside the rim (circle or box outline)."""
  angles = torch.arange(8) * (math.pi / 4)
  ring = torch.stack([angles.cos(), angles.sin()], dim=-1)
  if cfg.shape == "cylinder":
    rim = ring * cfg.size[0] * inset
  else:  # box: corners and edge midpoints
    rim = torch.sign(ring.round(decimals=6)) * torch.tensor(cfg.size[:2]) * inset
  return torch.cat([torch.zeros(1, 2), rim]).float()


def make_moving_obstacle_cfgs(
  count: int, people_only: bool = False
) -> dict[str, MovingObstacleCfg]:
  """``count`` obstacles alternating person-sized cylinders and small-robot boxes
  (``people_only``: all person-sized, walking at 0.5-1.5 m/s, a crowd)."""
  cfgs: dict[str, MovingObstacleCfg] = {}
  for i in range(count):
    if people_only:
      cfg = MovingObstacleCfg(
        shape="cylinder", size=(0.25, 0.85), speed_range=(0.5, 1.5)
      )
    elif i % 2 == 0:
      cfg = MovingObstacleCfg(shape="cylinder", size=(0.25, 0.85))
    else:
      cfg = MovingObstacleCfg(
        shape="box", size=(0.35, 0.25, 0.3), rgba=(0.9, 0.35, 0.1, 1.0)
      )
    cfgs[f"obstacle_{i}"] = cfg
  return cfgs
