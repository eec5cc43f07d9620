"""Batched ray casting on the live simulation (eq. 4 is what MuJoCo's ray functions do
per geom: the ray is moved into the geom's frame, intersected, and moved back).

``BatchRaycaster`` casts arbitrary per-env rays through ``mujoco_warp.rays`` with the
scene's BVH, at the current poses of every body (moving obstacles included). It is used
for queries that a fixed mjlab ``RayCastSensor`` pattern cannot express, such as the
reachability projection of a goal along the robot-goal line.

It casts through the scene's render context (BVH) when the scene's ray sensors cover
its geom groups (mjlab's private ``Simulation._sensor_context`` and
``SensorContext._raycast_geom_groups``, pinned in ``tests/test_mjlab_api.py``), and
otherwise through a render context of its own, one per
simulation, built for its groups. A scene needs no per-step ray sensor for it: the
oracle task with cached maps has none, so ``sim.sense()`` costs nothing there.
"""

from __future__ import annotations

import weakref

import mujoco
import mujoco_warp as mjwarp
import torch
import warp as wp
from mujoco_warp import rays

from focusnav.sim.bvh import fix_mesh_bounds

_vec6 = wp.types.vector(length=6, dtype=float)


def geom_group_mask(groups: tuple[int, ...]):
  """mujoco_warp's geom-group filter: -1 includes a group, 0 excludes it."""
  out = [0.0] * mujoco.mjNGROUP
  for g in groups:
    if not 0 <= g < mujoco.mjNGROUP:
      raise ValueError(f"geom group must be in [0, {mujoco.mjNGROUP}), got {g}")
    out[g] = -1.0
  return _vec6(*out)


_OWN_CONTEXTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""sim -> (geom groups, expanded model fields, RenderContext) built for casters."""


def render_context(sim, geom_groups: tuple[int, ...]):
  """A mujoco_warp ``RenderContext`` whose BVH holds the geoms of ``geom_groups``: the
  scene's if its ray sensors cover them, else one built here (rebuilt when domain
  randomisation expanded more model fields since)."""
  ctx = sim._sensor_context
  scene = ctx._raycast_geom_groups() if ctx is not None and ctx.has_raycasts else set()
  if ctx is not None and set(geom_groups) <= scene:
    fix_mesh_bounds(ctx.render_context, sim.mj_model)
    return ctx.render_context
  expanded = frozenset(sim.expanded_fields)
  known = _OWN_CONTEXTS.get(sim)
  groups = set(geom_groups)
  if known is not None and groups <= known[0] and known[1] == expanded:
    return known[2]
  if known is not None:
    groups |= known[0]
  mj_model = sim.mj_model
  with wp.ScopedDevice(sim.wp_device):
    rc = mjwarp.create_render_context(
      mjm=mj_model,
      nworld=sim.num_envs,
      cam_res=None,
      render_rgb=None,
      render_depth=None,
      use_textures=False,
      use_shadows=False,
      enabled_geom_groups=sorted(groups),
      cam_active=[False] * mj_model.ncam,
      use_precomputed_rays=False,
    )
  fix_mesh_bounds(rc, mj_model)
  _OWN_CONTEXTS[sim] = (groups, expanded, rc)
  return rc


class BatchRaycaster:
  """Cast ``num_rays`` rays per env against geoms of ``geom_groups``.

  Args:
    sim: mjlab ``Simulation`` (``env.sim``).
    num_rays: Rays per env (fixed; buffers are allocated once).
    geom_groups: Geom groups that rays may hit.
    max_distance: Hits farther than this are reported as misses [m].
    static: The rays look for static geoms only (terrain, pillars): the BVH is refit
      on the first cast through a render context and not again. Geoms of other
      groups that moved since keep stale bounds, which rays filtered to these groups
      never test, and the static geoms' bounds stay right.
  """

  def __init__(
    self,
    sim,
    num_rays: int,
    geom_groups: tuple[int, ...],
    max_distance: float,
    static: bool = False,
  ) -> None:
    self._sim = sim
    self.num_rays = num_rays
    self.max_distance = max_distance
    n = sim.num_envs
    dev = sim.wp_device
    self._pnt = wp.zeros((n, num_rays), dtype=wp.vec3, device=dev)
    self._vec = wp.zeros((n, num_rays), dtype=wp.vec3, device=dev)
    self._dist = wp.zeros((n, num_rays), dtype=float, device=dev)
    self._geomid = wp.zeros((n, num_rays), dtype=int, device=dev)
    self._normal = wp.zeros((n, num_rays), dtype=wp.vec3, device=dev)
    self._exclude = wp.array([-1] * num_rays, dtype=int, device=dev)
    self._groups = geom_group_mask(geom_groups)
    self._geom_groups = tuple(geom_groups)
    self._static = static
    self._fit = None
    """The render context this caster last refit (static casters refit once)."""

  def cast(
    self, origins_w: torch.Tensor, dirs_w: torch.Tensor
  ) -> tuple[torch.Tensor, torch.Tensor]:
    """Cast rays (all envs at once).

    Args:
      origins_w: [B, N, 3] ray origins, world frame [m].
      dirs_w: [B, N, 3] unit ray directions, world frame.

    Returns:
      distances [B, N] (-1 where nothing within ``max_distance``) and the hit geom id
      [B, N] (-1 on a miss).
    """
    rc = render_context(self._sim, self._geom_groups)
    b = origins_w.shape[0]
    wp.to_torch(self._pnt).view(b, self.num_rays, 3).copy_(origins_w)
    wp.to_torch(self._vec).view(b, self.num_rays, 3).copy_(dirs_w)
    model, data = self._sim.wp_model, self._sim.wp_data
    with wp.ScopedDevice(self._sim.wp_device):
      if not self._static or self._fit is not rc:
        mjwarp.refit_bvh(model, data, rc)
        self._fit = rc
      rays(
        m=model,
        d=data,
        pnt=self._pnt,
        vec=self._vec,
        geomgroup=self._groups,
        flg_static=True,
        bodyexclude=self._exclude,
        dist=self._dist,
        geomid=self._geomid,
        normal=self._normal,
        rc=rc,
      )
    dist = wp.to_torch(self._dist).clone()
    geomid = wp.to_torch(self._geomid).clone()
    miss = (dist < 0) | (dist > self.max_distance)
    dist[miss] = -1.0
    geomid[miss] = -1
    return dist, geomid

  def cast_down(
    self, env_ids: torch.Tensor, xy_w: torch.Tensor, z0: torch.Tensor
  ) -> tuple[torch.Tensor, torch.Tensor]:
    """Vertical rays from height ``z0`` [K, 1] over points ``xy_w`` [K, N, 2] of envs
    ``env_ids`` [K] (world frame); other envs cast nothing useful.

    Returns distances [K, N] (-1 on a miss) and hit geom ids [K, N] (-1 on a miss).
    """
    n = self._sim.num_envs
    dev = xy_w.device
    origins = torch.zeros(n, self.num_rays, 3, device=dev)
    origins[env_ids, :, :2] = xy_w
    origins[env_ids, :, 2] = z0
    dirs = torch.zeros(n, self.num_rays, 3, device=dev)
    dirs[..., 2] = 1.0  # idle envs look up, at nothing
    dirs[env_ids, :, 2] = -1.0
    dist, geomid = self.cast(origins, dirs)
    return dist[env_ids], geomid[env_ids]
