"""Offscreen video of one robot (MuJoCo's renderer, a camera tracking its base, the
goal drawn as a green disc), written as one MP4. Used by ``focusnav play --video``
(the training simulator's env 0) and ``focusnav sim2sim --video``."""

from __future__ import annotations

from pathlib import Path

import numpy as np


class OffscreenVideo:
  """Frames of a MuJoCo model's state, every ``every``-th call of ``add``.

  Args:
    model: ``mujoco.MjModel``.
    size: (height, width) [px].
    track_body: Body id the camera follows.
    every: Keep one frame in this many calls.
    shadows: Render shadows and reflections. Off by default: on a machine without a
      GPU (Mesa's software OpenGL) they cost about 6x the rest of a frame (1.19 s
      against 0.18 s at 240x320, measured on the 2-core CI machine).
  """

  def __init__(
    self,
    model,
    size: tuple[int, int],
    track_body: int,
    every: int = 2,
    shadows: bool = False,
  ) -> None:
    import mujoco

    h, w = size
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, w)
    model.vis.global_.offheight = max(model.vis.global_.offheight, h)
    try:
      self.renderer = mujoco.Renderer(model, h, w)
    except Exception as err:  # no OpenGL context: glfw without a display, no EGL
      raise RuntimeError(
        f"cannot render offscreen ({err}); on a headless machine set MUJOCO_GL=egl "
        "(or osmesa) before Python starts; focusnav sets egl itself when there is "
        "no DISPLAY"
      ) from err
    self.camera = mujoco.MjvCamera()
    self.camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    self.camera.trackbodyid = track_body
    self.camera.distance = 4.0
    self.camera.elevation = -25.0
    self.camera.azimuth = 135.0
    self.frames: list[np.ndarray] = []
    self.every = every
    self.shadows = shadows
    self.calls = 0

  def add(self, data, goal_xyz=None) -> None:
    """Render ``data`` (``mujoco.MjData``, kinematics up to date) with the goal at
    ``goal_xyz`` [3] (world frame, none if None)."""
    import mujoco

    self.calls += 1
    if self.calls % self.every:
      return
    self.renderer.update_scene(data, self.camera)
    scn = self.renderer.scene
    scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.shadows
    scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = self.shadows
    if goal_xyz is not None and scn.ngeom < scn.maxgeom:
      mujoco.mjv_initGeom(
        scn.geoms[scn.ngeom],
        mujoco.mjtGeom.mjGEOM_CYLINDER,
        np.array([0.3, 0.01, 0.0]),
        np.asarray(goal_xyz, dtype=np.float64) + [0.0, 0.0, 0.01],
        np.eye(3).reshape(-1),
        np.array([0.1, 0.8, 0.2, 0.8], dtype=np.float32),
      )
      scn.ngeom += 1
    self.frames.append(self.renderer.render().copy())

  def close(self) -> None:
    self.renderer.close()

  def write(self, path: str | Path, fps: float) -> Path:
    """Write the frames as an MP4 (atomically: a temporary file, then renamed)."""
    import imageio.v2 as imageio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".tmp" + path.suffix)
    imageio.mimwrite(tmp, self.frames, fps=fps, macro_block_size=1)
    tmp.replace(path)
    return path
