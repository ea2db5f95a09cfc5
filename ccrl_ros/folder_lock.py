"""One program per output folder: an exclusive ``flock`` on the folder itself.

No lock file is written, and the system releases the lock when the process dies (``kill -9``
too), so a crashed run never leaves its folder locked. The lock is re-entrant within one
process (``ccrl sweep`` holds it over the sweep and its report). ``ccrl sweep`` and
``ccrl study`` both take it (check-then-write marks such as a pid in a state file race).
"""
from __future__ import annotations

import fcntl
import os
from contextlib import contextmanager
from typing import Iterator

from ccrl_ros.errors import ConfigError

_HELD: dict[str, list[int]] = {}
"""Locks held by this process: the folder's real path -> [descriptor, depth]."""


@contextmanager
def folder_lock(folder: str, field: str, busy: str) -> Iterator[None]:
    """Hold the existing ``folder`` exclusively while in the block; a folder another process
    holds is refused at once: ConfigError(field, f'{folder} {busy}')."""
    key = os.path.realpath(folder)
    if key in _HELD:
        _HELD[key][1] += 1
    else:
        fd = os.open(folder, os.O_RDONLY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise ConfigError(field, f'{folder} {busy}') from None
        _HELD[key] = [fd, 1]
    try:
        yield
    finally:
        _HELD[key][1] -= 1
        if not _HELD[key][1]:
            os.close(_HELD.pop(key)[0])
