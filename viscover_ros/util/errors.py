"""Exceptions with one-line messages that name the file or value and what is wrong."""


class ViscoverError(Exception):
    """Base of every error viscover reports to the user as one line (exit status 2)."""


class ConfigError(ViscoverError, ValueError):
    """A parameter is unknown, of the wrong type or out of range."""


class SceneFormatError(ViscoverError, ValueError):
    """An input file (BAL, PLY/PCD, COLMAP, scene bundle) is malformed."""


class SceneError(ViscoverError, ValueError):
    """A scene cannot be built or used (no free cell, no cameras where needed, ...)."""
