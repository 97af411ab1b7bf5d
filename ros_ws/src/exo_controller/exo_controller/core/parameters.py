"""Type checks of node parameters given on the command line or in a params file (pure).

ROS infers a parameter's type from how it is written (``rate_hz:=100`` is an integer,
``rate_hz:=100.0`` a double), so the nodes declare their parameters with dynamic typing and
check each value here against the type of its default: an integer is accepted where a double is
expected (converted), anything else is refused with a message naming the parameter, what was
expected and what was found.
"""

from __future__ import annotations

import difflib
from typing import Callable, Iterable

#: Builds the package's error from (parameter name, value found, requirement in words).
ErrorFactory = Callable[[str, object, str], Exception]


def _needs(requirement: str, value: object) -> str:
    return f'{requirement}, not {type(value).__name__}'


def coerce_parameter(name: str, value: object, default: object, error: ErrorFactory) -> object:
    """Return ``value`` converted to the type of ``default``.

    bool defaults take only bools; float defaults take ints and floats (not bools) and return
    a float; int defaults take ints; str defaults take strings; list defaults take a list of
    strings (returned as a list).

    :raises: ``error(name, value, requirement)`` for a value of another type.
    """
    if isinstance(default, bool):
        if isinstance(value, bool):
            return value
        raise error(name, value, _needs('true or false', value))
    if isinstance(default, float):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise error(name, value, _needs('a number', value))
    if isinstance(default, int):
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise error(name, value, _needs('an integer', value))
    if isinstance(default, str):
        if isinstance(value, str):
            return value
        raise error(name, value, _needs('a string', value))
    if isinstance(default, (list, tuple)):
        if isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
            return list(value)
        raise error(name, value, _needs('a list of strings, e.g. [a, b]', value))
    raise TypeError(f'parameter {name!r}: unsupported default {default!r}')


def unknown_parameter_warnings(node_name: str, given: Iterable[str],
                               known: Iterable[str]) -> list[str]:
    """One line per parameter given to ``node_name`` that it does not declare (typos).

    Each line names the parameter and, when one is close, the declared name it may mean.
    """
    known = sorted(set(known))
    lines = []
    for name in sorted(set(given) - set(known)):
        close = difflib.get_close_matches(name, known, n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ''
        lines.append(f"parameter '{name}' is not a parameter of {node_name}, ignored{hint}")
    return lines
