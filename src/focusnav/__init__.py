"""FocusNav: humanoid local navigation with spatial selective attention."""

__version__ = "0.1.0"
