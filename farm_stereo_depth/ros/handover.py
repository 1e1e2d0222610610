"""The bounded hand-over between the subscription callbacks and the worker thread (pure Python).

The callbacks put pairs, the worker takes them. At most ``max_pending`` pairs wait; putting one
more drops the oldest waiting pair (the newest wins), so that a slow pipeline never builds a
backlog and the latency stays bounded by about two processing times. Every item put is, in the
end, taken, dropped, or still waiting: ``put == taken + dropped + waiting``.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import threading
from typing import Generic, TypeVar

__all__ = ['Handover', 'HandoverCounters']

T = TypeVar('T')


@dataclass(frozen=True)
class HandoverCounters:
    """Items put, taken by the worker, dropped for newer ones, and waiting now."""

    put: int
    taken: int
    dropped: int
    waiting: int


class Handover(Generic[T]):
    """A thread-safe slot of at most ``max_pending`` items where the newest wins.

    Parameters
    ----------
    max_pending : int
        Items that may wait, at least 1.

    Raises
    ------
    ValueError
        If ``max_pending < 1``.

    """

    def __init__(self, max_pending: int = 1) -> None:
        self._cond = threading.Condition()
        self._items: deque[T] = deque()
        self._max_pending = 1
        self._put = 0
        self._taken = 0
        self._dropped = 0
        self._closed = False
        self.set_max_pending(max_pending)

    @property
    def max_pending(self) -> int:
        """Items that may wait."""
        return self._max_pending

    def set_max_pending(self, max_pending: int) -> list[T]:
        """Change the bound; return the items dropped to meet it (oldest first)."""
        if isinstance(max_pending, bool) or int(max_pending) < 1:
            msg = f'max_pending must be an integer >= 1, got {max_pending!r}'
            raise ValueError(msg)
        with self._cond:
            self._max_pending = int(max_pending)
            return self._trim()

    def _trim(self) -> list[T]:
        dropped = []
        while len(self._items) > self._max_pending:
            dropped.append(self._items.popleft())
        self._dropped += len(dropped)
        return dropped

    def put(self, item: T) -> list[T]:
        """Hand over ``item``; return the older items it displaced (oldest first).

        After :meth:`close`, the item is dropped at once and returned.
        """
        with self._cond:
            self._put += 1
            if self._closed:
                self._dropped += 1
                return [item]
            self._items.append(item)
            dropped = self._trim()
            self._cond.notify()
            return dropped

    def get(self, timeout_s: float) -> T | None:
        """Take the oldest waiting item, waiting at most ``timeout_s``; ``None`` if none came."""
        with self._cond:
            if not self._items and not self._closed:
                self._cond.wait(timeout=max(0.0, timeout_s))
            if not self._items:
                return None
            self._taken += 1
            return self._items.popleft()

    def close(self) -> list[T]:
        """Refuse further items, wake a waiting :meth:`get`, return what was waiting (dropped)."""
        with self._cond:
            self._closed = True
            left = list(self._items)
            self._items.clear()
            self._dropped += len(left)
            self._cond.notify_all()
            return left

    def counters(self) -> HandoverCounters:
        """Return a consistent snapshot of the counters."""
        with self._cond:
            return HandoverCounters(put=self._put, taken=self._taken, dropped=self._dropped,
                                    waiting=len(self._items))
