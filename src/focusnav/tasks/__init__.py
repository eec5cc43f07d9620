"""FocusNav tasks, registered with mjlab's task registry on import.

Importing also lets mjlab's env build the physics backend a task's config asks for
(``--env.sim.backend warp|mujoco-c``, see ``focusnav.sim``).
"""

from focusnav.sim import install

install()

from focusnav.tasks import nav  # noqa: E402, F401
