"""Parsed EDS files, kept per process: canopen's parser takes 13-18 ms a file and every driver and
simulated node parses its file again (a config check builds the whole bus, a test run builds it
many times). Each caller gets its own deep copy, so a node that writes values into its dictionary
never changes another's. The key holds the file's identity and modification time: an edited EDS
is parsed again."""

from __future__ import annotations

import copy
import os
from functools import lru_cache

import canopen


def import_od(path: str, node_id: int) -> canopen.ObjectDictionary:
    """``canopen.import_od(path, node_id)``, parsed once per file version. :raises: as canopen."""
    st = os.stat(path)
    return copy.deepcopy(_parsed(os.path.realpath(path), st.st_ino, st.st_mtime_ns, st.st_size,
                                 node_id))


@lru_cache(maxsize=32)
def _parsed(path: str, ino: int, mtime_ns: int, size: int,
            node_id: int) -> canopen.ObjectDictionary:
    return canopen.import_od(path, node_id)
