"""Log retention (issue 10): the folder stays within keep_gb / keep_days / min_free_gb, oldest
finished parts first, never a part a writer holds, each deletion reported."""

from __future__ import annotations

import logging
import os
from pathlib import Path

import pytest

from agc_rt.datalog.retention import DAY, Deletion, Retention, hold

NOW = 2.0e9


def make(folder: Path, name: str, size: int, age_days: float) -> Path:
    p = folder / name
    p.write_bytes(b"x" * size)
    os.utime(p, (NOW - age_days * DAY, NOW - age_days * DAY))
    return p


def policy(folder: Path, deleted: list[Deletion], **kw: float | None) -> Retention:
    args = {"keep_gb": None, "keep_days": None, "min_free_gb": None, "part_bytes": None, **kw}
    return Retention(folder, args["keep_gb"], args["keep_days"], args["min_free_gb"],
                     args["part_bytes"], deleted.append, clock=lambda: NOW)


def test_keep_gb_deletes_oldest_first_until_a_whole_part_fits(tmp_path: Path) -> None:
    for i, age in enumerate([5.0, 4.0, 3.0, 2.0, 1.0]):
        make(tmp_path, f"p{i}.mcap", 100_000, age)
    make(tmp_path, "notes.txt", 10**6, 9.0)  # not a log: never counted, never deleted
    deleted: list[Deletion] = []
    # 500 kB of parts; bound 400 kB; opening a part reserves 1.1 x 100 kB -> keep 2 parts
    policy(tmp_path, deleted, keep_gb=400e-6, part_bytes=100_000).check(opening=True)
    assert [d.path.name for d in deleted] == ["p0.mcap", "p1.mcap", "p2.mcap"]
    assert {d.why for d in deleted} == {"keep_gb"} and deleted[0].age_s == 5 * DAY
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt", "p3.mcap", "p4.mcap"]


def test_keep_days_deletes_what_is_older(tmp_path: Path) -> None:
    make(tmp_path, "old.mcap", 10, 8.0)
    make(tmp_path, "new.mcap", 10, 6.0)
    deleted: list[Deletion] = []
    policy(tmp_path, deleted, keep_days=7.0).check()
    assert [(d.path.name, d.why) for d in deleted] == [("old.mcap", "keep_days")]


def test_a_part_a_writer_holds_is_never_deleted(tmp_path: Path) -> None:
    held = make(tmp_path, "current.mcap", 500_000, 30.0)  # oldest and biggest, but being written
    make(tmp_path, "done.mcap", 100_000, 2.0)
    deleted: list[Deletion] = []
    with open(held, "ab") as stream:
        hold(stream)
        policy(tmp_path, deleted, keep_gb=1e-6, keep_days=1.0).check()
    assert [d.path.name for d in deleted] == ["done.mcap"] and held.exists()


def test_low_free_space_deletes_then_asks_for_a_rotation(tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    make(tmp_path, "a.mcap", 300, 2.0)
    make(tmp_path, "b.mcap", 300, 1.0)
    deleted: list[Deletion] = []
    r = policy(tmp_path, deleted, min_free_gb=1000e-9)  # keep 1000 B free
    free = {"bytes": 500.0}
    monkeypatch.setattr(r, "free_bytes", lambda: free["bytes"])
    assert r.check() is False  # deleting a.mcap (300 B) gives 800 B, b.mcap gives 1100 B
    assert [d.path.name for d in deleted] == ["a.mcap", "b.mcap"]
    free["bytes"] = 10.0
    assert r.check() is True  # nothing left to delete: the writer must rotate its part


def test_a_lockstep_run_stays_within_keep_gb_through_many_rotations(
        tmp_path: Path, cfg_factory, caplog: pytest.LogCaptureFixture) -> None:
    from agc_rt import bringup
    from agc_rt.datalog import logtools
    from agc_rt.datalog.logfile import part_path
    from agc_rt.datalog.plugin import build_sink

    bound = 800_000  # 4 parts of 0.2 MB
    cfg = cfg_factory(None, "loop.duration=8.0", f"log.dir={tmp_path}", "log.writer=thread",
                      "log.rotate_mb=0.2", f"log.keep_gb={bound / 1e9}", "log.min_free_gb=null")
    sink = build_sink(cfg)
    sizes: list[int] = []
    seen: set[str] = set()

    def watch(rec) -> None:  # the folder as the loop sees it, every 10 ms
        if rec.tick.seq % 10 == 0:
            files = list(tmp_path.glob("*.mcap"))
            seen.update(p.name for p in files)
            sizes.append(sum(p.stat().st_size for p in files))

    with caplog.at_level(logging.INFO, logger="agc_rt"):
        out = bringup.run(cfg, sinks=[sink], on_tick=watch)
    assert out.result.trips == [] and out.result.stopped_by == "duration"
    left = sorted(tmp_path.glob("*.mcap"))
    parts = {part_path(sink.path, i).name for i in range(sink.stats().parts)}
    assert seen <= parts and {p.name for p in left} <= parts
    gone = parts - {p.name for p in left}
    assert len(parts) >= 10 and len(gone) >= 6  # several rotations, most parts deleted
    assert max(sizes) <= bound
    assert sum(p.stat().st_size for p in left) <= bound
    # every deletion reached the journal, naming the file, and nothing else was deleted
    journal = [r.getMessage() for r in caplog.records if "log retention: deleted" in r.getMessage()]
    assert sorted(m.split()[3].rsplit("/", 1)[-1] for m in journal) == sorted(gone)
    # and is an event in the part that was current then: the surviving parts hold the latest
    events = []
    cycles = []
    for p in left:
        info = logtools.info(str(p))
        assert info.finished and info.damage is None
        for line in _cat(p):
            if line["topic"] == "/agc/events" and line["data"]["kind"] == "retention":
                events.append(line["data"]["fields"]["file"])
            elif line["topic"] == "/agc/cycle":
                cycles.append(line["data"]["tick_seq"])
    assert events and set(events) <= gone
    # the current part is complete: the cycles of the surviving parts run without a gap to the
    # last cycle of the run
    assert cycles == list(range(cycles[0], out.result.cycles))


def _cat(path: Path) -> list[dict]:
    import io
    import json

    from agc_rt.datalog import logtools

    buf = io.StringIO()
    logtools.cat(str(path), (), None, None, out=buf, on_damage=lambda note: None)
    return [json.loads(line) for line in buf.getvalue().splitlines()]
