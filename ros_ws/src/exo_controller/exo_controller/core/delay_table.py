"""The torque-delay table (``delay_table.json`` of ``exo-eval tune-delay``), read by ecn_node.

Format (JSON object)::

    format_version: 1, criterion: 'net_power', fixed_delay_s,
    conditions: {<condition label, e.g. level_1.2>: {output_delay_s (s), model, ...}}

ecn_node with ``delay_table:=FILE condition:=LABEL`` publishes with that condition's
``output_delay_s`` (the torque delay after the network; the network's delay input is separate).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from exo_controller.core.errors import ConfigError

TABLE_FORMAT = 1
#: Longest output delay a table may give, s.
MAX_OUTPUT_DELAY_S = 1.0


def output_delay_from_table(path: str | Path, condition: str) -> float:
    """Return ``conditions[condition].output_delay_s`` of a delay table, s.

    :raises ConfigError: unreadable or malformed file, unknown format, condition not in the
        table (the message lists the ones it holds), or a delay outside 0..1 s.
    """
    try:
        doc = json.loads(Path(path).read_text(encoding='utf8'))
    except OSError as exc:
        raise ConfigError('delay_table', str(path), f'a readable file ({exc.strerror})') from None
    except ValueError as exc:
        raise ConfigError('delay_table', str(path), f'a JSON delay table ({exc})') from None
    if not isinstance(doc, dict) or doc.get('format_version') != TABLE_FORMAT or \
            not isinstance(doc.get('conditions'), dict):
        raise ConfigError('delay_table', str(path),
                          f'a delay table of format {TABLE_FORMAT} (exo-eval tune-delay)')
    entry = doc['conditions'].get(condition)
    if not isinstance(entry, dict):
        raise ConfigError('condition', condition,
                          f"one of the table's conditions {sorted(doc['conditions'])}")
    value = entry.get('output_delay_s')
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not (math.isfinite(value) and 0.0 <= value <= MAX_OUTPUT_DELAY_S):
        raise ConfigError('delay_table', str(path),
                          f'output_delay_s of {condition} in 0..{MAX_OUTPUT_DELAY_S:g} s, '
                          f'found {value!r}')
    return float(value)
