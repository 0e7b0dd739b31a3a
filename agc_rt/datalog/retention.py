"""Retention: the log folder stays within ``log.keep_gb``, ``log.keep_days`` and
``log.min_free_gb``, so a mill left alone for months never fills its disk.

Runs in the writer (thread or process), never on the control thread. The candidates are the
``*.mcap`` files of the log folder that no writer holds: each writer keeps an exclusive
``flock`` on the part it is writing (:func:`hold`), so the current part of this run, and of any
other run sharing the folder, is never touched. Candidates go oldest first (modification time).
Each deletion is reported through ``on_delete`` (the writer makes it an event in the log).

* ``keep_days``: a candidate older than this goes.
* ``keep_gb``: when a part is opened, candidates go until the folder plus one whole part
  (``rotate_mb`` and a margin) fits, so the folder never exceeds the bound while the part
  grows; the periodic check also trims when something else (another stand) filled the folder.
* ``min_free_gb``: candidates go while the file system has less free space than this; with
  none left, :meth:`Retention.check` asks the writer to rotate, so the part written so far
  becomes a candidate before the disk is full.
"""

from __future__ import annotations

import fcntl
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Callable

DAY = 86400.0
#: headroom over a part's rotation size: the data of one flush past the size check, the summary
#: and footer that finish it (measured well below this; docs/logging.md "Retention")
PART_MARGIN = 1.1


def hold(stream: IO[bytes]) -> None:
    """Mark ``stream``'s file as being written (an exclusive, non-blocking flock) so retention
    anywhere leaves it alone. Released when the file is closed."""
    try:
        fcntl.flock(stream.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:  # a file system without flock: retention then skips nothing it should
        pass


def _in_use(path: Path) -> bool:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return True  # vanished or unreadable: not ours to delete
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:
        return False
    finally:
        os.close(fd)
    return False


@dataclass(frozen=True, slots=True)
class Deletion:
    path: Path
    size: int  #: [B]
    age_s: float  #: [s] since its last modification
    why: str  #: "keep_gb", "keep_days" or "min_free_gb"


class Retention:
    """The policy for one log folder.

    :param part_bytes: [B] the most one part grows to (``rotate_mb``); None: unknown.
    :param clock: wall clock (a parameter so tests can age files).
    """

    def __init__(self, folder: Path, keep_gb: float | None, keep_days: float | None,
                 min_free_gb: float | None, part_bytes: float | None,
                 on_delete: Callable[[Deletion], None],
                 clock: Callable[[], float] = time.time) -> None:
        self.folder = folder
        self.keep = None if keep_gb is None else keep_gb * 1e9
        self.max_age = None if keep_days is None else keep_days * DAY
        self.min_free = None if min_free_gb is None else min_free_gb * 1e9
        self.part_bytes = part_bytes or 0.0
        self.on_delete, self.clock = on_delete, clock
        self.deleted = 0

    @property
    def active(self) -> bool:
        return self.keep is not None or self.max_age is not None or self.min_free is not None

    def _files(self) -> list[tuple[float, int, Path]]:
        out = []
        try:
            entries = list(os.scandir(self.folder))
        except OSError:
            return []
        for e in entries:
            if not e.name.endswith(".mcap"):
                continue
            try:
                st = e.stat(follow_symlinks=False)
            except OSError:
                continue
            if e.is_file(follow_symlinks=False):
                out.append((st.st_mtime, st.st_size, Path(e.path)))
        return sorted(out)

    def free_bytes(self) -> float:
        st = os.statvfs(self.folder)
        return float(st.f_bavail * st.f_frsize)

    def _delete(self, path: Path, size: int, mtime: float, why: str) -> bool:
        try:
            path.unlink()
        except OSError:
            return False
        self.deleted += 1
        self.on_delete(Deletion(path, size, max(0.0, self.clock() - mtime), why))
        return True

    def check(self, *, opening: bool = False) -> bool:
        """Apply the policy now. ``opening``: a part was just opened (reserve a whole part).

        :returns: True when free space is still below ``min_free_gb`` with nothing left to
            delete: the writer should rotate so that its part becomes deletable.
        """
        if not self.active:
            return False
        files = self._files()
        total = sum(size for _, size, _ in files)
        now = self.clock()
        free = self.free_bytes() if self.min_free is not None else math.inf
        reserve = self.part_bytes * PART_MARGIN if opening else 0.0
        candidates = [(m, s, p) for m, s, p in files if not _in_use(p)]
        for mtime, size, path in candidates:
            why = None
            if self.max_age is not None and now - mtime > self.max_age:
                why = "keep_days"
            elif self.keep is not None and total + reserve > self.keep:
                why = "keep_gb"
            elif self.min_free is not None and free < self.min_free + reserve:
                why = "min_free_gb"
            if why is None:
                continue
            if self._delete(path, size, mtime, why):
                total -= size
                free += size
        return self.min_free is not None and free < self.min_free
