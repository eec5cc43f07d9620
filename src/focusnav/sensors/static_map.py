"""Top surface of the static world on a world-aligned grid, cast once, sampled per step.

Terrain and pillars never move, so the first surface under any point is fixed. The
cache casts one vertical ray per grid point through the scene's BVH at the first use
(terrain and pillar groups only: robots and moving obstacles are not in it) and then
answers "height and kind of the first surface under (x, y)" with a gather. The
privileged maps sample it at their cell centres and add the moving obstacles at their
current pose analytically (``focusnav.tasks.nav.mdp.observations``), which is what the
per-step rays measured, at a fraction of the cost (height samples of the terrain are
what legged-robot codes have long used for their height maps).

Grid points sit half a cell off the multiples of ``resolution`` in world x and y
(at (k + 1/2) * resolution); a query takes the nearest grid point (at most
resolution / sqrt(2) away). The half-cell offset matters: the terrain's boxes (stairs,
gap rings, tile borders) meet on multiples of 5 cm, and a vertical ray exactly on the
shared edge of two abutting boxes hits neither in MuJoCo Warp, so a grid on those
multiples read 3.5 % of a stairs tile as void (non-traversable).
"""

from __future__ import annotations

import hashlib
import math
from collections import OrderedDict

import numpy as np
import torch

from focusnav.geom_groups import PILLAR_GROUP, TERRAIN_GROUP
from focusnav.sensors.raycast import BatchRaycaster


class StaticSurfaceCache:
  """Height [m] and obstacle flag of the first static surface on a world x-y grid.

  Args:
    sim: mjlab ``Simulation`` (its scene must have a ray-cast sensor whose groups cover
      ``ground_groups`` and ``obstacle_groups``).
    resolution: Grid spacing [m].
    ground_groups: Geom groups that are ground.
    obstacle_groups: Static geom groups that are obstacles.
    rays_per_env: Rays per env per cast while building (all envs cast in parallel).
  """

  def __init__(
    self,
    sim,
    resolution: float = 0.05,
    ground_groups: tuple[int, ...] = (TERRAIN_GROUP,),
    obstacle_groups: tuple[int, ...] = (PILLAR_GROUP,),
    rays_per_env: int = 20_000,
  ) -> None:
    self.resolution = resolution
    m = sim.mj_model
    groups = torch.as_tensor(m.geom_group)
    wanted = torch.isin(groups, torch.tensor((*ground_groups, *obstacle_groups)))
    static = torch.as_tensor(m.body_weldid[m.geom_bodyid] == 0)
    ids = torch.nonzero(wanted & static).flatten()
    if ids.numel() == 0:
      raise ValueError("static surface cache: the scene has no static terrain geoms")
    pos = sim.data.geom_xpos[0, ids].cpu().double()
    rbound = torch.as_tensor(m.geom_rbound[ids.numpy()], dtype=torch.float64)
    lo = (pos[:, :2] - rbound[:, None]).amin(0)
    hi = (pos[:, :2] + rbound[:, None]).amax(0)
    self.z_top = float((pos[:, 2] + rbound).max()) + 1.0
    """World z above every static geom [m] (where its rays start)."""
    z_low = float((pos[:, 2] - rbound).min()) - 1.0
    self.depth = self.z_top - z_low
    """Ray length that reaches below every static geom [m]."""
    # [2] world x, y of grid point [0, 0], half a cell off the 5 cm multiples.
    self.origin = (torch.floor(lo / resolution) + 0.5) * resolution
    self.shape = tuple(int(v) + 1 for v in torch.ceil((hi - self.origin) / resolution))
    device = sim.device
    n_env = sim.num_envs
    per_env = min(rays_per_env, math.ceil(self.shape[0] * self.shape[1] / n_env))
    caster = BatchRaycaster(
      sim, per_env, (*ground_groups, *obstacle_groups), self.depth, static=True
    )
    is_obstacle = torch.isin(groups, torch.tensor(obstacle_groups)).to(device)
    nx, ny = self.shape
    flat = torch.arange(nx * ny, device=device)
    top = torch.full((nx * ny,), math.nan, device=device)
    obstacle = torch.zeros(nx * ny, dtype=torch.bool, device=device)
    origin = self.origin.to(device, torch.float32)
    step = n_env * per_env
    for start in range(0, nx * ny, step):
      idx = flat[start : start + step]
      k = idx.numel()
      pad = torch.cat([idx, idx.new_zeros(step - k)])
      xy = origin + resolution * torch.stack([pad // ny, pad % ny], -1).float()
      origins = torch.cat([xy, torch.full_like(xy[:, :1], self.z_top)], -1)
      dirs = torch.zeros_like(origins)
      dirs[:, 2] = -1.0
      dist, geom = caster.cast(
        origins.view(n_env, per_env, 3), dirs.view(n_env, per_env, 3)
      )
      dist, geom = dist.reshape(-1)[:k], geom.reshape(-1)[:k]
      hit = dist >= 0
      top[idx] = torch.where(hit, self.z_top - dist, torch.full_like(dist, math.nan))
      obstacle[idx] = hit & is_obstacle[geom.clamp(min=0)]
    self.top = top.view(nx, ny)
    """[NX, NY] world z of the first static surface [m], NaN where nothing is below."""
    self.obstacle = obstacle.view(nx, ny)
    """[NX, NY] True where that surface is a static obstacle (pillar)."""
    self._flat: tuple[torch.Tensor, torch.Tensor] | None = None

  @classmethod
  def of(
    cls,
    sim,
    resolution: float = 0.05,
    ground_groups: tuple[int, ...] = (TERRAIN_GROUP,),
    obstacle_groups: tuple[int, ...] = (PILLAR_GROUP,),
  ) -> StaticSurfaceCache:
    """The cache of ``sim``'s static world, cast once per process for each world.

    A world is the static geoms of these groups as they are (type, size, pose, mesh
    and height-field data) with the simulation's kind and the resolution: a second
    env of the same world (an evaluation's next scenario on the same terrain, a
    test's rebuilt env) gets copies of the first one's surface without a cast. The
    last ``_MEMO_SIZE`` worlds are kept.
    """
    key = static_world_key(sim, resolution, ground_groups, obstacle_groups)
    found = _MEMO.get(key)
    if found is None:
      cache = cls(sim, resolution, ground_groups, obstacle_groups)
      _MEMO[key] = cache._state()
      while len(_MEMO) > _MEMO_SIZE:
        _MEMO.popitem(last=False)
      return cache
    _MEMO.move_to_end(key)
    cache = cls.__new__(cls)
    device = sim.device
    for name, value in found.items():
      if isinstance(value, torch.Tensor):
        value = value.to(device, copy=True)
      setattr(cache, name, value)
    cache._flat = None
    return cache

  def _state(self) -> dict:
    """What a copy needs (tensors on the CPU)."""
    return {
      "resolution": self.resolution,
      "z_top": self.z_top,
      "depth": self.depth,
      "origin": self.origin.cpu().clone(),
      "shape": self.shape,
      "top": self.top.cpu().clone(),
      "obstacle": self.obstacle.cpu().clone(),
    }

  def sample(self, xy_w: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Nearest grid point under world points [..., 2]: (top z [...], obstacle [...]).

    Outside the grid: NaN height (void), not an obstacle.
    """
    origin = self.origin.to(xy_w.device, xy_w.dtype)
    nx, ny = self.shape
    # In place, and in int32 while the grid allows: these tensors are large.
    index = torch.int32 if nx * ny < 2**31 - 1 else torch.int64
    ij = (xy_w - origin).div_(self.resolution).round_().to(index)
    i, j = ij[..., 0], ij[..., 1]
    inside = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
    # Flat index into the grid plus one void cell (NaN, not an obstacle) for outside.
    flat = torch.where(inside, i * ny + j, nx * ny)
    if self._flat is None:
      self._flat = (
        torch.cat([self.top.reshape(-1), self.top.new_full((1,), math.nan)]),
        torch.cat([self.obstacle.reshape(-1), self.obstacle.new_zeros(1)]),
      )
    return self._flat[0][flat], self._flat[1][flat]


_MEMO: OrderedDict[str, dict] = OrderedDict()
_MEMO_SIZE = 4
"""Worlds kept by ``StaticSurfaceCache.of`` (a paper-scale rough world's surface is
about 25 MB)."""


def static_world_key(
  sim,
  resolution: float,
  ground_groups: tuple[int, ...],
  obstacle_groups: tuple[int, ...],
) -> str:
  """A digest of what ``StaticSurfaceCache`` casts against: the static geoms of the
  groups (ids, type, size, world pose in env 0, data id) and the height fields and
  meshes of the model, with the simulation's kind, the resolution and the groups."""
  m = sim.mj_model
  wanted = np.isin(m.geom_group, (*ground_groups, *obstacle_groups))
  ids = np.nonzero(wanted & (m.body_weldid[m.geom_bodyid] == 0))[0]
  h = hashlib.sha1()
  h.update(
    repr((type(sim).__qualname__, resolution, ground_groups, obstacle_groups)).encode()
  )
  parts = [
    ids,
    m.geom_type[ids],
    m.geom_size[ids],
    m.geom_dataid[ids],
    sim.data.geom_xpos[0, ids].cpu().numpy(),
    sim.data.geom_xmat[0, ids].cpu().numpy(),
    m.hfield_size,
    m.hfield_nrow,
    m.hfield_ncol,
    m.hfield_data,
    m.mesh_vertadr,
    m.mesh_vert,
    m.mesh_faceadr,
    m.mesh_face,
  ]
  for a in parts:
    a = np.ascontiguousarray(a)
    h.update(repr((a.dtype.str, a.shape)).encode())
    h.update(a.tobytes())
  return h.hexdigest()
