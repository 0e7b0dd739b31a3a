"""A single-producer single-consumer ring of fixed-size records in shared memory.

The control thread packs one record per ``push`` with a precompiled :class:`struct.Struct`
(about 1 us, no system call, no lock, never blocks); the writer process unpacks them. Layout of
one ring inside the shared mapping (the indices in native byte order)::

    +0   u64 write index   (producer: slots pushed so far)
    +8   u64 closed        (producer: 1 once no more pushes follow)
    +16  u64 drops         (producer: pushes refused because the ring was full)
    +64  u64 read index    (consumer: slots taken so far)
    +72  u64 stat0..stat11 (consumer: counters the writer publishes, see McapSink.stats)
    +192 slots[capacity]   each slot_size bytes

Each side writes only its own words, and the two sides' words sit on different cache lines (no
false sharing); an index is published after the slot it covers is written,
and the consumer reads a slot only after it read the index that covers it. CPython's
``pack_into`` is a plain memory copy, and on x86 (total store order) that suffices; the consumer
also runs milliseconds behind the producer, long after any store buffer has drained.
"""

from __future__ import annotations

import ctypes
import mmap
import struct
from typing import Any, Callable, Iterator

#: The header words are read and written through a ctypes uint64 view: one aligned 8-byte load
#: or store, so the other process never sees half of an index. ``struct``'s pack_into and
#: unpack_from (``<Q`` and even native ``Q``) were seen torn across a carry (0x1FF read for
#: 0x100): the writer process then took a whole lap of stale slots again (tests/reliability/
#: test_ring_indices.py; the soak logged CAN frames two and three times).
HEADER_WORDS = 24
HEADER = 192  # = 8 * HEADER_WORDS
W_IDX, CLOSED, DROPS = 0, 8, 16  # producer's cache line
R_IDX = 64  # consumer's cache line
STAT = 72  #: twelve u64 consumer counters from here
N_STATS = 12


class Ring:
    """One ring at ``offset`` in ``buf`` (an mmap shared by both processes)."""

    def __init__(self, buf: mmap.mmap, offset: int, record: struct.Struct, capacity: int,
                 wait: Callable[[Ring], bool] | None = None) -> None:
        """:param wait: called when the ring is full; returns True once there is room (the
            producer then pushes), False to drop. None drops at once."""
        self.buf, self.base, self.record, self.capacity = buf, offset, record, capacity
        self.wait = wait
        self.slots = offset + HEADER
        #: the header as uint64 words (holds a buffer export: :meth:`release` before closing)
        self._words = (ctypes.c_uint64 * HEADER_WORDS).from_buffer(buf, offset)
        self.slot_size = record.size
        self._w = self._get(W_IDX)  #: producer's own copy of the write index
        self._r_seen = self._get(R_IDX)  #: producer's last view of the read index
        self.drops = self._get(DROPS)

    @staticmethod
    def nbytes(record: struct.Struct, capacity: int) -> int:
        return HEADER + record.size * capacity

    def _get(self, word: int) -> int:
        return int(self._words[word >> 3])

    def _set(self, word: int, value: int) -> None:
        self._words[word >> 3] = value

    def release(self) -> None:
        """Drop the header view, so the mapping can be closed (the ring is unusable after)."""
        self.__dict__.pop("_words", None)

    # ---- producer side (the control thread)
    def push(self, values: tuple[Any, ...]) -> bool:
        """Copy one record in; False (and a drop counted) when the ring is full."""
        w = self._w
        if w - self._r_seen >= self.capacity:
            self._r_seen = self._get(R_IDX)
            if w - self._r_seen >= self.capacity and not (self.wait and self.wait(self)):
                self.drops += 1
                self._set(DROPS, self.drops)
                return False
        self.record.pack_into(self.buf, self.slots + (w % self.capacity) * self.slot_size, *values)
        self._w = w + 1
        self._words[0] = w + 1  # publish (W_IDX) after the slot is written
        return True

    def full(self) -> bool:
        self._r_seen = self._get(R_IDX)
        return self._w - self._r_seen >= self.capacity

    def close(self) -> None:
        self._set(CLOSED, 1)

    # ---- consumer side (the writer process)
    def pending(self) -> int:
        return self._get(W_IDX) - self._get(R_IDX)

    def oldest(self) -> tuple[Any, ...] | None:
        """The oldest record not yet taken, left in place (None when the ring is empty)."""
        r = self._get(R_IDX)
        if self._get(W_IDX) == r:
            return None
        return self.record.unpack_from(self.buf, self.slots + (r % self.capacity) * self.slot_size)

    def drain(self, limit: int) -> Iterator[tuple[Any, ...]]:
        """Up to ``limit`` records, oldest first; the read index advances as they are taken."""
        r, w = self._get(R_IDX), self._get(W_IDX)
        end = min(w, r + limit)
        unpack, size, cap, slots = self.record.unpack_from, self.slot_size, self.capacity, self.slots
        batch = [unpack(self.buf, slots + (i % cap) * size) for i in range(r, end)]
        self._set(R_IDX, end)  # the slots are copied out: the producer may reuse them
        return iter(batch)

    @property
    def closed(self) -> bool:
        return self._get(CLOSED) != 0

    @property
    def producer_drops(self) -> int:
        return self._get(DROPS)

    def set_stat(self, i: int, value: int) -> None:
        self._set(STAT + 8 * i, value)

    def stat(self, i: int) -> int:
        return self._get(STAT + 8 * i)
