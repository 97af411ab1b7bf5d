"""Map a JointState's name list onto the project's joint order.

A device may call its joints differently; ``device_names[i]`` is the device's name for
``JOINT_NAMES[i]``. Lookups are cached per name tuple, so steady streams cost one dict hit; the
cache holds at most ``max_cached`` name lists (least recently used dropped), so a publisher
sending a new name list with every message cannot grow it without bound. A name list that
repeats a name is malformed (which value is meant?) and maps to nothing.
"""

from __future__ import annotations

from collections import Counter, OrderedDict

import numpy as np

from exo_controller.core.features import JOINT_NAMES

#: Names shown in a problem description; longer lists are cut (a log line stays short).
_SHOWN_NAMES = 8


def _shown(names) -> str:
    names = list(names)
    more = f' ... {len(names) - _SHOWN_NAMES} more' if len(names) > _SHOWN_NAMES else ''
    return f'{names[:_SHOWN_NAMES]}{more}'


class JointMapper:
    """Resolve message name lists to indices in JOINT_NAMES order.

    :param device_names: 4 names, the device's names for JOINT_NAMES (default: the same).
    :param max_cached: name lists remembered, >= 1.
    :raises ValueError: not 4 distinct non-empty names.
    """

    def __init__(self, device_names: tuple[str, ...] | list[str] = JOINT_NAMES,
                 max_cached: int = 16) -> None:
        names = tuple(device_names)
        if len(names) != len(JOINT_NAMES) or len(set(names)) != len(names) or \
                not all(names):
            raise ValueError(f'joint_names must be {len(JOINT_NAMES)} distinct names for '
                             f'{list(JOINT_NAMES)}, found {list(names)}')
        self.device_names = names
        self.max_cached = max(1, int(max_cached))
        self._cache: OrderedDict[tuple[str, ...], np.ndarray | None] = OrderedDict()

    def indices(self, message_names: list[str] | tuple[str, ...]) -> np.ndarray | None:
        """Return (4,) indices into the message arrays, or None for unusable names.

        None when a joint is missing or any name occurs more than once.
        """
        key = tuple(message_names)
        if key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key]
        position = {name: i for i, name in enumerate(key)}
        if len(position) != len(key) or any(n not in position for n in self.device_names):
            found = None
        else:
            found = np.array([position[n] for n in self.device_names])
        self._cache[key] = found
        if len(self._cache) > self.max_cached:
            self._cache.popitem(last=False)
        return found

    def missing(self, message_names: list[str] | tuple[str, ...]) -> list[str]:
        """Device joint names absent from ``message_names``."""
        present = set(message_names)
        return [n for n in self.device_names if n not in present]

    @staticmethod
    def duplicates(message_names: list[str] | tuple[str, ...]) -> list[str]:
        """Names that occur more than once in ``message_names``, sorted."""
        return sorted(n for n, count in Counter(message_names).items() if count > 1)

    def select(self, message_names, values) -> np.ndarray | None:
        """Pick (4,) values in JOINT_NAMES order, or None for an unusable message.

        None when a joint or a value is missing or a name repeats.
        """
        idx = self.indices(message_names)
        if idx is None or len(values) < len(message_names):
            return None
        return np.asarray(values, dtype=np.float64)[idx]

    def select_pair(self, message_names, positions, velocities
                    ) -> tuple[np.ndarray, np.ndarray] | None:
        """Pick (4,) positions and (4,) velocities in JOINT_NAMES order with one name lookup.

        Equal to ``(select(names, positions), select(names, velocities))``, or None where
        either would be None.
        """
        idx = self.indices(message_names)
        n = len(message_names)
        if idx is None or len(positions) < n or len(velocities) < n:
            return None
        return (np.asarray(positions, dtype=np.float64)[idx],
                np.asarray(velocities, dtype=np.float64)[idx])

    def problem(self, message_names, topic: str,
                **value_counts: int) -> tuple[tuple, str] | None:
        """Why a message cannot be mapped, as (key, sentence); None when it can.

        ``key`` identifies the kind of problem (repeated names, missing joints, too few values)
        without the rest of the message, for de-duplicated logging.

        :param topic: named in the sentence.
        :param value_counts: values per array, plural names, e.g. ``positions=4``.
        """
        names = list(message_names)
        duplicates = self.duplicates(names)
        if duplicates:
            return (('duplicate', tuple(duplicates)),
                    f'{topic} names {duplicates} more than once (has {_shown(names)})')
        missing = self.missing(names)
        if missing:
            return ('missing', tuple(missing)), f'{topic} lacks {missing} (has {_shown(names)})'
        short = {k: n for k, n in value_counts.items() if n < len(names)}
        if short:
            counts = ' and '.join(f'{n} {k}' for k, n in value_counts.items())
            return (('lengths', len(names), *value_counts.values()),
                    f'{topic} has {len(names)} names but {counts}')
        return None
