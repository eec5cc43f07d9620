"""A correction to MuJoCo Warp's scene BVH for mesh geoms.

MuJoCo compiles a mesh with its frame at the centroid of its volume, so a mesh's
vertices are not centred on the geom's origin. MuJoCo Warp bounds a mesh geom in the
scene BVH with a box of the mesh's half-extents centred on the geom origin
(``mujoco_warp._src.bvh.build_mesh_bvh`` returns ``(max - min) / 2`` and
``_compute_bvh_bounds`` centres it on ``geom_xpos``), which leaves out the part of an
asymmetric mesh (a ramp's wedge) that lies beyond the box: rays that only meet the
mesh there miss it. ``fix_mesh_bounds`` replaces each mesh's half-extent with the
largest vertex coordinate in magnitude per axis, a box about the geom origin that
holds every vertex (looser, never short). It writes into the render context's array in
place, so captured CUDA graphs keep working; it is idempotent.
"""

from __future__ import annotations

import numpy as np


def mesh_half_extents(mj_model) -> np.ndarray:
  """[nmesh, 3] per-axis max |vertex| of each mesh, in its mesh (= geom) frame [m]."""
  out = np.zeros((mj_model.nmesh, 3), dtype=np.float32)
  for mid in range(mj_model.nmesh):
    adr, num = mj_model.mesh_vertadr[mid], mj_model.mesh_vertnum[mid]
    out[mid] = np.abs(mj_model.mesh_vert[adr : adr + num]).max(axis=0)
  return out


def fix_mesh_bounds(rc, mj_model) -> None:
  """Make ``rc`` (a mujoco_warp ``RenderContext``) bound every mesh geom fully; the next
  BVH refit uses the corrected boxes."""
  if mj_model.nmesh == 0 or getattr(rc, "_focusnav_mesh_bounds", False):
    return
  rc.mesh_bounds_size.assign(mesh_half_extents(mj_model))
  rc._focusnav_mesh_bounds = True


class MeshBoundsMixin:
  """For ``Simulation`` subclasses: correct the scene's render context when mjlab wires
  it (``ManagerBasedRlEnv`` calls ``set_sensor_context`` once the scene is built)."""

  def set_sensor_context(self, ctx) -> None:
    if ctx is not None:
      fix_mesh_bounds(ctx.render_context, self.mj_model)
    super().set_sensor_context(ctx)  # type: ignore[misc]
