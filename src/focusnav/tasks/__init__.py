"""FocusNav tasks, registered with mjlab's task registry on import.

Importing also lets mjlab's env build the physics backend a task's config asks for
(``--env.sim.backend warp|mujoco-c``, see ``focusnav.sim``), and hides Warp's
per-module load lines (``FOCUSNAV_VERBOSE=1`` keeps them).
"""

from focusnav.sim import install
from focusnav.sim.warp_log import quiet_warp

install()
quiet_warp()

from focusnav.tasks import nav  # noqa: E402, F401
