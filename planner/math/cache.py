"""A bounded least-recently-used mapping for the per-position caches (memory must not grow with
the ground covered by a long mission), and the process-wide cache of pure geometry (docs/model.md
E.5 item 2) shared by every agent, belief and sensor of one radar and grid.

``LruCache`` is thread-safe (one lock per cache): the daemon decides on an executor thread while the
in-process vehicle's radar plugin measures on the loop thread, and both reach the shared caches.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable
from typing import Generic, TypeVar

K = TypeVar("K")
V = TypeVar("V")


class LruCache(Generic[K, V]):
    """``get`` / ``put`` with at most ``max_entries`` entries; the least recently used goes first."""

    def __init__(self, max_entries: int) -> None:
        if max_entries < 1:
            raise ValueError(f"max_entries must be >= 1, got {max_entries}")
        self.max_entries = max_entries
        self._data: OrderedDict[K, V] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: K) -> V | None:
        with self._lock:
            value = self._data.get(key)
            if value is not None:
                self._data.move_to_end(key)
            return value

    def put(self, key: K, value: V) -> None:
        with self._lock:
            if key not in self._data:  # make room first: never above the bound, not even between two lines
                while len(self._data) >= self.max_entries:
                    self._data.popitem(last=False)
            self._data[key] = value
            self._data.move_to_end(key)

    def __len__(self) -> int:
        with self._lock:  # a reader on another thread never sees a put half done
            return len(self._data)

    def clear(self) -> None:
        with self._lock:
            self._data.clear()

    def as_dict(self) -> dict[K, V]:
        """A snapshot (for memory accounting and tests)."""
        with self._lock:
            return dict(self._data)

    def get_or_compute(self, key: K, compute: Callable[[], V]) -> V:
        """The cached value of ``key``, or ``compute()`` stored and returned (``compute`` pure: two
        threads missing together both compute the same value and one of them is kept)."""
        value = self.get(key)
        if value is None:
            value = compute()
            self.put(key, value)
        return value


class SharedCache(LruCache[K, V]):
    """A process-wide ``LruCache`` of a pure function of its key, read with ``get_or_compute``. Keys
    are exact (no rounding), so a hit returns what the computation would have returned, bit for bit."""
