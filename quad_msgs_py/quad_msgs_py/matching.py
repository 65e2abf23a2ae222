"""Matching messages of several sources by their step stamp.

DDS does not order messages across topics, so every node buffers what it receives per
(source, stamp) and acts when everything a step needs is there (docs/protocol.md "One step k": match by stamp;
the first message of a stamp wins, a duplicate is reported).
"""
from __future__ import annotations

from collections.abc import Hashable, Iterable

__all__ = ['StampMatcher']


class StampMatcher:
    """Values per (source key, stamp_ns), at most ``capacity`` stamps per key.

    Every operation is O(1) (dicts; ``discard_before`` is amortised O(1) per removed entry
    when stamps arrive in order, a full scan of a key only after it got an out-of-order
    stamp). Beyond ``capacity`` the oldest-inserted stamp of that key is dropped and
    counted in ``drops``; duplicates are counted in ``duplicates``.
    """

    __slots__ = ('capacity', 'drops', 'duplicates', '_buf', '_last', '_unordered')

    def __init__(self, capacity: int = 1000):
        if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 1:
            raise ValueError(f'StampMatcher capacity must be an int >= 1, got {capacity!r}')
        self.capacity = capacity
        self.drops = 0          # entries dropped because a key exceeded capacity
        self.duplicates = 0     # put() calls refused because the stamp was already there
        self._buf: dict[Hashable, dict[int, object]] = {}
        self._last: dict[Hashable, int] = {}       # last stamp put per key
        self._unordered: set = set()               # keys that got a stamp < their last one

    def put(self, key: Hashable, stamp_ns: int, value) -> bool:
        """Store ``value``; False (keeping the first value) if the stamp is already held."""
        d = self._buf.get(key)
        if d is None:
            d = self._buf[key] = {}
        elif stamp_ns in d:
            self.duplicates += 1
            return False
        d[stamp_ns] = value
        last = self._last.get(key)
        if last is not None and stamp_ns < last:
            self._unordered.add(key)
        else:
            self._last[key] = stamp_ns
        if len(d) > self.capacity:
            del d[next(iter(d))]
            self.drops += 1
        return True

    def get(self, key: Hashable, stamp_ns: int, default=None):
        """The value of (key, stamp), or ``default``."""
        d = self._buf.get(key)
        if d is None:
            return default
        return d.get(stamp_ns, default)

    def pop(self, key: Hashable, stamp_ns: int, default=None):
        """Remove and return the value of (key, stamp), or ``default``."""
        d = self._buf.get(key)
        if d is None:
            return default
        return d.pop(stamp_ns, default)

    def has(self, key: Hashable, stamp_ns: int) -> bool:
        d = self._buf.get(key)
        return d is not None and stamp_ns in d

    def missing(self, keys: Iterable[Hashable], stamp_ns: int) -> list:
        """The keys (in the given order) that hold no value for ``stamp_ns``."""
        buf = self._buf
        out = []
        for k in keys:
            d = buf.get(k)
            if d is None or stamp_ns not in d:
                out.append(k)
        return out

    def discard_before(self, stamp_ns: int) -> int:
        """Forget every entry with a stamp < ``stamp_ns``; returns how many were removed."""
        removed = 0
        for key, d in list(self._buf.items()):
            if key in self._unordered:
                # Rebuild in stamp order, so the in-order fast path is valid again.
                keep = sorted(s for s in d if s >= stamp_ns)
                removed += len(d) - len(keep)
                self._buf[key] = {s: d[s] for s in keep}
                self._unordered.discard(key)
                if keep:
                    self._last[key] = keep[-1]
                continue
            while d:
                s = next(iter(d))
                if s >= stamp_ns:
                    break
                del d[s]
                removed += 1
        return removed

    def remove_key(self, key: Hashable) -> None:
        """Forget a source entirely (e.g. an observer that left)."""
        self._buf.pop(key, None)
        self._last.pop(key, None)
        self._unordered.discard(key)

    def keys(self) -> list:
        return list(self._buf)

    def stamps(self, key: Hashable) -> list[int]:
        """The stamps held for ``key``, in insertion order."""
        return list(self._buf.get(key, ()))

    def __len__(self) -> int:
        return sum(len(d) for d in self._buf.values())
