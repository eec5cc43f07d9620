"""FocusNav tasks, registered with mjlab's task registry on import."""

from focusnav.tasks import nav  # noqa: F401
