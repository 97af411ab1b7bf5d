"""Which input-problem reports reach a node's log: each distinct problem once, rate-limited.

A publisher that sends a new malformed message every time (new joint names, new lengths) must
neither grow memory nor flood the log. A problem is identified by a key (its kind, without the
rest of the message). A key is logged once, and again only after ``relog_after_s`` (a reminder
that it persists); keys are remembered in a bounded LRU (an evicted one may be logged again).
Lines are rate-limited by a token bucket: ``burst`` lines at once (distinct problems arriving
together are all seen), then ``lines_per_s``; the number of reports held back is returned with
the next line that goes out.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Hashable


class ProblemLog:
    """Rate-limited, de-duplicated problem reports (pure; the caller logs).

    :param max_problems: distinct problem keys remembered, >= 1.
    :param burst: lines that may go out at once, >= 1.
    :param lines_per_s: sustained line rate, 1/s, > 0.
    :param relog_after_s: a logged problem is logged again after this long, s, > 0.
    """

    def __init__(self, max_problems: int = 64, burst: int = 5, lines_per_s: float = 1.0,
                 relog_after_s: float = 60.0) -> None:
        if max_problems < 1 or burst < 1 or not lines_per_s > 0 or not relog_after_s > 0:
            raise ValueError('max_problems >= 1, burst >= 1, lines_per_s > 0 and '
                             f'relog_after_s > 0 expected, found {max_problems}, {burst}, '
                             f'{lines_per_s}, {relog_after_s}')
        self.max_problems = max_problems
        self.burst = burst
        self.lines_per_s = lines_per_s
        self.relog_after_s = relog_after_s
        self._logged_at: OrderedDict[Hashable, float] = OrderedDict()
        self._tokens = float(burst)
        self._refilled_s: float | None = None
        self.held_back = 0

    def report(self, key: Hashable, now_s: float) -> int | None:
        """Report problem ``key`` at monotonic time ``now_s``, s.

        :returns: None when nothing is to be logged, else the number of reports held back
            by the rate limit since the last logged line (log this one and mention it).
        """
        logged_at = self._logged_at.get(key)
        if logged_at is not None and now_s - logged_at < self.relog_after_s:
            self._logged_at.move_to_end(key)
            return None
        if self._refilled_s is not None:
            self._tokens = min(float(self.burst),
                               self._tokens + (now_s - self._refilled_s) * self.lines_per_s)
        self._refilled_s = now_s
        if self._tokens < 1.0:
            self.held_back += 1
            return None
        self._tokens -= 1.0
        self._logged_at[key] = now_s
        self._logged_at.move_to_end(key)
        if len(self._logged_at) > self.max_problems:
            self._logged_at.popitem(last=False)
        held_back, self.held_back = self.held_back, 0
        return held_back

    def __len__(self) -> int:
        return len(self._logged_at)


def held_back_note(count: int) -> str:
    """Suffix of a logged line saying how many reports were held back before it."""
    return f' ({count} other input problems not logged in between)' if count else ''
