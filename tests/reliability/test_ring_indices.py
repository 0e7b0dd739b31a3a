"""The log hand-off ring between two processes keeps every record once and in order, across
many laps and index carries (found by the soak: CAN frames of a whole ring lap logged two and
three times, and cycle records too, after ``struct``'s byte-by-byte ``<Q`` let the writer
process read a half-written index)."""

from __future__ import annotations

import mmap
import multiprocessing as mp
import struct

from agc_rt.datalog.ring import Ring

N = 100_000  #: pushes: a carry into the third index byte, 390 into the second
CAP = 64
REC = struct.Struct("<q")


def consume(buf: mmap.mmap, out: mp.Queue) -> None:  # type: ignore[type-arg]
    ring = Ring(buf, 0, REC, CAP)
    expect, bad = 0, []
    while expect < N:
        for (v,) in ring.drain(CAP):
            if v != expect and len(bad) < 5:
                bad.append((expect, v))
            expect = v + 1
    out.put(bad)


def test_every_record_crosses_once_and_in_order() -> None:
    buf = mmap.mmap(-1, Ring.nbytes(REC, CAP))  # shared with the forked consumer
    ctx = mp.get_context("fork")
    out: mp.Queue = ctx.Queue()  # type: ignore[type-arg]
    child = ctx.Process(target=consume, args=(buf, out))
    child.start()

    def room(r: Ring) -> bool:  # as the sink's lockstep wait: spin until the consumer took some
        while r.full():
            if not child.is_alive():
                return False
        return True

    ring = Ring(buf, 0, REC, CAP, wait=room)
    try:
        for k in range(N):
            while not ring.push((k,)):
                pass
        bad = out.get(timeout=60)
    finally:
        child.join(10)
        if child.is_alive():
            child.kill()
    assert bad == [], f"records out of order or repeated (expected, got): {bad}"
