"""A CPU physics backend for mjlab tasks: MuJoCo C, batched over envs on all cores.

On a machine without a GPU, mjlab steps physics through MuJoCo Warp's CPU path, which
runs on one core. ``MujocoCSimulation`` keeps mjlab's ``Simulation`` (its MuJoCo Warp
model and data stay the storage that entities, sensors and ray casting read through
their cached torch views) and replaces ``step``, ``forward`` and ``reset``:

- One ``MjModel`` and one ``MjData`` per worker thread, not per env: each env's
  integration state (``mjSTATE_INTEGRATION``: time, qpos, qvel, act, warm start,
  controls, applied forces, mocap, ...) lives in a row of one [N, S] float64 array and
  is set into the worker's data before the env is stepped and read back after
  (``mj_setState`` / ``mj_getState``). MuJoCo defines that state as what makes
  ``mj_step`` reproducible bitwise, so this is exact (tested); and since mjlab runs
  its managers between sub-steps, every env is stepped once per sub-step: one data
  per env would be evicted from cache between its sub-steps, which made each
  ``mj_step`` much slower than on a data in cache (``docs/backends.md``).
- ``mj_step`` / ``mj_forward`` run on a persistent thread pool (MuJoCo releases the
  GIL) plus the calling thread, each worker taking the next small contiguous chunk of
  envs when done with one (envs cost more or less with their contacts).
- Storage -> state: controls and mocap every call, the state only for the envs
  whose storage mjlab changed (resets, events), in vectorised numpy.
- Copied back (float64 -> float32, ``xmat`` [..., 9] -> [..., 3, 3]): a worker takes
  an env's outputs from its data right after stepping it, in one ``take`` over
  precomputed addresses (``FieldBlock``). After each sub-step: what actuators and
  sensors read between sub-steps (``SUBSTEP_OUT``); after the last sub-step of
  mjlab's decimation loop (the count is learnt from the calls between ``forward``s)
  and after ``forward``: every field mjlab reads (``STATE_OUT``) and the env's
  contacts, so terminations and rewards see poses one sub-step stale exactly as on
  MuJoCo Warp.
- The contact list is written into MuJoCo Warp's layout on demand
  (``sync_contacts``, called by ``GroupContactSensor``), not on every sub-step.
- The student's LiDAR and depth rays are cast on the same workers (``sensing``:
  Embree for the static world, exact tests for what moves); the other ray sensors
  stay on MuJoCo Warp, whose BVH is fit once rather than every step when they look
  for static geoms only (the foot-height scan sees the terrain alone).

How it plugs into mjlab: ``focusnav.sim.switch``.

Modules: ``simulation`` (the class), ``state`` (the integration-state layout),
``fields`` (which fields travel, ``FieldBlock``), ``model_rows`` (randomised model
fields), ``pool`` (the workers), ``contacts`` (the contact list), ``sensing`` (the
student's rays on the workers).

Supports: the FocusNav tasks as configured (moving mocap obstacles, ray sensors,
mjlab contact sensors via ``sensordata``, the contact-list sensor via the copied
contact list), per-env randomised model fields (each worker owns an ``MjModel`` copy
and writes an env's randomised fields into it, in one indexed write, before stepping
that env; they are re-read at ``forward`` and at the first sub-step after it, since
mjlab's events and resets write them between the decimation loop and ``forward``),
resets (MuJoCo Warp's ``reset_data`` done in torch on the storage, tested equal; the
env's state restarts from a reset ``MjData``'s), and NaN: MuJoCo C's auto-reset is disabled, so a diverging env
keeps its NaN state and mjlab's ``nan_detection`` terminates and resets that env only.

Refuses (with a message): a non-CPU device, mesh-variant scenes (per-world geometry).

Private mjlab / MuJoCo Warp names relied on (pinned by behaviour in ``tests/test_mjlab_api.py``):
``mjlab.envs.manager_based_rl_env.Simulation``, ``Simulation._mj_model``,
``Simulation._wp_model`` / ``_wp_data``, ``Simulation.nan_guard``,
``Simulation._sensor_context`` / ``_sense_kernel``, ``RenderContext.enabled_geom_ids``.
"""

from focusnav.sim.mujoco_c.contacts import sync_contacts
from focusnav.sim.mujoco_c.simulation import MujocoCSimulation

__all__ = ["MujocoCSimulation", "sync_contacts"]
