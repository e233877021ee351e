"""Exceptions raised by ``envs``: one base class, one subclass per kind of failure.

Messages say what was expected, what was found, and how to fix it.
"""

from __future__ import annotations


class EnvsError(Exception):
    """Base class of every error raised on purpose by the ``envs`` package."""


class MenagerieNotFoundError(EnvsError):
    """A MuJoCo Menagerie robot folder could not be found by any lookup."""


class GraspSetError(EnvsError):
    """A grasp set cannot be computed or read (degenerate mesh, corrupt cache file)."""


class EnvConfigError(EnvsError, ValueError):
    """An environment or estimator was configured with an invalid value."""


class ActionError(EnvsError, ValueError):
    """An action is not in the env's action space (shape, key, dtype, non-finite values)."""
