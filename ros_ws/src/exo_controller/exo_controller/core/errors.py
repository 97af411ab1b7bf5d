"""Exception root of the controller package.

Every error carries structured fields so the message can say what was expected and what was
found; nodes and CLIs print ``str(error)``.
"""

from __future__ import annotations


class ExoControllerError(Exception):
    """Root of all errors raised by :mod:`exo_controller`."""


class ModelError(ExoControllerError):
    """A model folder, weight file or model card cannot be used.

    The one error of a bad MLP folder (:mod:`exo_controller.core.mlp_folder`): the ECN's, and,
    through exo_sim's subclasses ``PolicyFileError`` and ``McnFileError``, the human policy's
    and the MCN's.

    :param path: file or folder the problem is in.
    :param problem: what is wrong, in words.
    :param field: the model-card field or tensor name that differs, if any.
    :param expected: what the code expects for ``field``.
    :param found: what the file holds for ``field``.
    """

    def __init__(self, path: str, problem: str, field: str | None = None,
                 expected: object = None, found: object = None) -> None:
        self.path = str(path)
        self.problem = problem
        self.field = field
        self.expected = expected
        self.found = found
        msg = f'{self.path}: {problem}'
        if field is not None:
            msg += f" (field '{field}': expected {expected!r}, found {found!r})"
        super().__init__(msg)


class ConfigError(ExoControllerError):
    """A controller parameter is out of its valid range.

    :param name: parameter name.
    :param value: the rejected value.
    :param requirement: what a valid value looks like.
    """

    def __init__(self, name: str, value: object, requirement: str) -> None:
        self.name = name
        self.value = value
        self.requirement = requirement
        super().__init__(f"parameter '{name}' = {value!r} is invalid: {requirement}")
