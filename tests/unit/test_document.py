"""metrics.json serialization and cleaning: the fast paths equal the standard library's.

:func:`exo_eval.core.document.dumps_document` writes what ``json.dumps(..., indent=1,
allow_nan=False)`` writes (text, and the same error for what JSON refuses), and
:func:`exo_eval.core.document.clean` gives the same values on exact builtin types as on
subclasses and numpy scalars (the general path).
"""

import json

import numpy as np
import pytest

from exo_eval.core.document import clean, clean_number, dumps_document


def _stdlib(obj) -> str:
    return json.dumps(obj, indent=1, allow_nan=False) + '\n'


class _Float(float):
    pass


class _Int(int):
    pass


SHAPES = [
    {}, [], (), {'a': []}, {'a': {}}, [[[]]], {'x': [{'y': [1]}], 'z': {'w': None}},
    [1, 2.5, True, False, None, 'plain', 'x\u00e9"\\\n\t\u2603'],
    (1, (2, [3.0])), {'k': np.float64(0.1)}, {'big': 1e300, 'tiny': 5e-324, 'neg0': -0.0},
    {'n': 10 ** 30, 'm': -7}, {'e': 1e-7, 'f': 123456789.123456},
    {'sub_f': _Float(0.25), 'sub_i': _Int(3)}, {'caf\u00e9': 'key'},
]


@pytest.mark.parametrize('obj', SHAPES)
def test_dumps_equals_json(obj) -> None:
    assert dumps_document(obj) == _stdlib(obj)


@pytest.mark.parametrize('obj', [{'k': float('nan')}, {'k': float('inf')}, [float('-inf')],
                                 {'k': np.int64(3)}, {'k': object()}, {1: 2}, {None: 1},
                                 {2.5: 'x'}, {True: 'y'}])
def test_dumps_unusual_values_as_json(obj) -> None:
    try:
        expected = _stdlib(obj)
    except (TypeError, ValueError) as exc:
        with pytest.raises(type(exc), match=None):
            dumps_document(obj)
        return
    assert dumps_document(obj) == expected


def test_dumps_a_records_document() -> None:
    doc = {'format_version': 1, 'trials': [
        {'subject': f'S{i}', 'xcorr': {'hip': 0.1 * i, 'knee': None}, 'n': i,
         'incomplete': bool(i % 2), 'lags': [-0.01 * i, 0.0, 1.5]} for i in range(30)]}
    assert dumps_document(doc) == _stdlib(doc)


def test_clean_fast_paths_equal_general_path() -> None:
    values = [0.1234567891, -0.00000049, -0.0, 1e300, float('nan'), float('inf'), 3, True,
              None, 'text']
    doc = {'a': values, 'b': {'c': values}, 'd': tuple(values)}
    general = {'a': [clean_number(v) if not isinstance(v, str) else v for v in values]}
    assert clean(doc)['a'] == general['a']
    assert clean(doc)['b']['c'] == general['a']
    assert clean(doc)['d'] == general['a']
    subclassed = [_Float(v) if isinstance(v, float) else v for v in values]
    assert clean(subclassed) == general['a']
    assert clean(np.array([0.1234567891, np.nan])) == [0.123457, None]
    assert [type(v) for v in clean([-0.0, 2, True])] == [float, int, bool]
    assert str(clean(-0.0)) == '0.0'
