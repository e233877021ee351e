"""Exceptions raised by ``t6d``. Messages say what was expected and what was found."""


class T6DError(Exception):
    """Base class of every error ``t6d`` raises on bad input."""


class CheckpointError(T6DError):
    """A checkpoint file is missing, unreadable, or does not fit the model."""


class ConfigMismatchError(CheckpointError):
    """A checkpoint was saved with a model configuration that differs from the one asked for."""


class ConfigFileError(T6DError):
    """A configuration file given on the command line is not valid JSON or has unknown fields."""
