"""Which input-problem reports reach a node's log: each distinct problem once, rate-limited.

A publisher that sends a new malformed message every time (new joint names, new lengths) must
neither grow memory nor flood the log: distinct problems are remembered in a bounded LRU (an
evicted one may be logged again later) and at most one line goes out per ``min_interval_s``;
the number of reports held back is returned with the next line that goes out.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Hashable


class ProblemLog:
    """Rate-limited, de-duplicated problem reports (pure; the caller logs).

    :param max_problems: distinct problem keys remembered, >= 1.
    :param min_interval_s: least time between two logged lines, s, >= 0.
    """

    def __init__(self, max_problems: int = 64, min_interval_s: float = 1.0) -> None:
        if max_problems < 1 or not min_interval_s >= 0:
            raise ValueError(f'max_problems >= 1 and min_interval_s >= 0 expected, found '
                             f'{max_problems}, {min_interval_s}')
        self.max_problems = max_problems
        self.min_interval_s = min_interval_s
        self._seen: OrderedDict[Hashable, None] = OrderedDict()
        self._last_logged_s: float | None = None
        self.held_back = 0

    def report(self, key: Hashable, now_s: float) -> int | None:
        """Report problem ``key`` at monotonic time ``now_s``.

        :returns: None when nothing is to be logged, else the number of reports held back
            since the last logged line (log this one and mention that count).
        """
        if key in self._seen:
            self._seen.move_to_end(key)
            return None
        if self._last_logged_s is not None and now_s - self._last_logged_s < self.min_interval_s:
            self.held_back += 1
            return None
        self._seen[key] = None
        if len(self._seen) > self.max_problems:
            self._seen.popitem(last=False)
        self._last_logged_s = now_s
        held_back, self.held_back = self.held_back, 0
        return held_back

    def __len__(self) -> int:
        return len(self._seen)


def held_back_note(count: int) -> str:
    """Suffix of a logged line saying how many reports were held back before it."""
    return f' ({count} other input problems not logged in between)' if count else ''
