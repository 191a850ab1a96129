"""Error classes of the core. Each says what was wrong and where."""

from __future__ import annotations


class TerrainJumpError(Exception):
    """Base class of every error this package raises on purpose."""


class ParameterError(TerrainJumpError, ValueError):
    """A parameter file or value is missing, of the wrong type, unit or range."""


class UnknownTerrainError(ParameterError):
    """A terrain profile name that is not among the known profiles."""


class PlanFileError(TerrainJumpError, ValueError):
    """A plan file (JSON) that cannot be read or is inconsistent."""


class CommandError(TerrainJumpError, ValueError):
    """An actuator command z_d(t) that cannot be executed (NaN, bad times...)."""


class PlanningError(TerrainJumpError):
    """A planning request that cannot be served (bad request, unreachable target)."""


class ResourceError(TerrainJumpError, FileNotFoundError):
    """A file the suite needs (parameters, message definitions) cannot be found."""
