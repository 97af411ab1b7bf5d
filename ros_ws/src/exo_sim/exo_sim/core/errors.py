"""Exception root of exo_sim: every error this package raises derives from :class:`ExoSimError`."""

from exo_controller.core.errors import ModelError


class ExoSimError(Exception):
    """Base class of exo_sim errors (bad body size, missing reference data, bad policy files)."""


class ConfigError(ExoSimError, ValueError):
    """A setting is out of its documented range; the message names it, expected vs found."""


class PolicyFileError(ExoSimError, ModelError):
    """A policy folder (or a set of policies) cannot be used.

    The bad-folder error of :mod:`exo_controller.core.mlp_folder` raised as an exo_sim error:
    ``PolicyFileError(path, problem, field=None, expected=None, found=None)``.
    """


class McnFileError(ExoSimError, ModelError):
    """An MCN folder cannot be used; fields as :class:`PolicyFileError`."""
