"""Exception hierarchy of singletrack.

Every validation failure raises one of these, with a message that names the
offending argument, its value and what is accepted.
"""

from __future__ import annotations

__all__ = ["SingletrackError", "ModelError", "ConfigError", "SolverError", "MissingDependencyError"]


class SingletrackError(Exception):
    """Base class of every error raised by singletrack."""


class ConfigError(SingletrackError, ValueError):
    """A parameter file, option or argument is missing, unknown or non-physical."""


class ModelError(SingletrackError, ValueError):
    """A model is built or evaluated with inconsistent data (shapes, names, NaN)."""


class SolverError(SingletrackError, RuntimeError):
    """A numerical solver could not be set up or run."""


class MissingDependencyError(ConfigError, ImportError):
    """An optional package that a feature needs is not installed; the message names the extra."""
