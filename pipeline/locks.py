"""Locks on the files of a run (docs/design.md, "Records"): one discipline for every writer.

A lock is `flock` on a lock file: the kernel releases it when the last descriptor of it is
closed, so no stale lock outlives its holders. Every process started while a lock is held
(OpenFOAM's tools, `pipeline.foam.tools`) inherits its descriptor (`held_descriptors`): a solver
that outlives a killed heapfoam keeps the lock held until it ends itself.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterator
from pathlib import Path

from pipeline.archive import command_line
from pipeline.errors import LockError

_held: dict[int, Path] = {}  # descriptor -> lock file, for the children we start meanwhile


@contextlib.contextmanager
def hold(path: Path, *, what: str = "", wait: bool = False, shared: bool = False) -> Iterator[None]:
    """The lock `path` for the `with` block: exclusive (a writer) or `shared` (a reader, which
    any number may hold at once, but never beside a writer). The file names the holder (pid
    and command line); without `wait`, a lock held against us raises LockError naming it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+") as lock:
        mode = fcntl.LOCK_SH if shared else fcntl.LOCK_EX
        try:
            fcntl.flock(lock, mode | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            lock.seek(0)
            holder = lock.read().strip() or "another process"
            raise LockError(f"{what or path} is held by {holder} (lock {path})") from None
        if not shared:  # a reader leaves the writer's name, or the file empty
            lock.seek(0)
            lock.truncate()
            lock.write(f"pid {os.getpid()}: {command_line()}\n")
            lock.flush()
        _held[lock.fileno()] = path
        try:
            yield
        finally:
            del _held[lock.fileno()]
            if not shared:
                lock.truncate(0)
            # No LOCK_UN: it would free the lock for a child that inherited it too; closing
            # our descriptor frees it once the last holder, the child included, has ended.


def held_descriptors() -> tuple[int, ...]:
    """The descriptors of the locks this process holds now, for a child to inherit."""
    return tuple(_held)
