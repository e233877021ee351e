"""Exceptions raised by ``t6d``. Messages say what was expected and what was found."""


class T6DError(Exception):
    """Base class of every error ``t6d`` raises on bad input."""


class CheckpointError(T6DError):
    """A checkpoint file is missing, unreadable, or does not fit the model."""


class NoConfigError(CheckpointError):
    """A readable weights file holds no T6D-Direct configuration (a DETR or ImageNet file)."""


class ConfigMismatchError(CheckpointError):
    """A checkpoint was saved with a model configuration that differs from the one asked for."""


class ConfigFileError(T6DError):
    """A configuration file given on the command line is not valid JSON or has unknown fields."""


class EstimatorPluginError(T6DError):
    """A plug-in estimator (``package.module:factory`` or an entry point) cannot be loaded: the
    module does not import, the attribute is missing, the factory raised, or it returned
    something that is not an ``Estimator``."""


class BopResultsError(T6DError):
    """A BOP results CSV to replay has rows that cannot be used (each named by its line number)."""


class RemoteEstimatorError(T6DError):
    """A served estimator (``remote:tcp://HOST:PORT``) did not answer in time, is gone, speaks
    another protocol version, or reported an error."""
