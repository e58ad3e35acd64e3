"""The output folder of ``run`` and ``sweep``: one command at a time (:func:`folder_lock`), and a
write that fails there (a full disk, an unwritable file) turned into one :class:`OutputError`.

The lock is ``LOCK_FILE`` in the folder, a POSIX record lock (``fcntl.lockf``) held for the whole
command, the file holding the holder's pid and host. The kernel releases it when its holder
dies, so a lock left by a killed command is taken over (with a note) rather than blocking the
folder forever; unlike ``flock`` it is not shared with forked children (the progress display's
``multiprocessing.Manager``), which could otherwise outlive a killed command and keep it.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import platform
from collections.abc import Callable, Iterator
from pathlib import Path

LOCK_FILE = ".ffsat_drake.lock"

_held: dict[Path, int] = {}  # folder -> how many nested folder_lock() of this process hold it


class FolderInUse(Exception):
    """Another command (a live process) holds the output folder's lock."""


class OutputError(Exception):
    """A file in the output folder could not be written (``cause``: the OSError); what had
    finished before it is on disk."""

    def __init__(self, message: str, cause: OSError):
        super().__init__(message)
        self.cause = cause


def describe_os_error(error: OSError) -> str:
    """``error`` as one phrase: the file (a rename's target), what went wrong and its errno
    name (e.g. ENOSPC)."""
    name = errno.errorcode.get(error.errno, "") if error.errno else ""
    target = error.filename2 or error.filename
    where = f"{target}: " if target else ""
    what = error.strerror or str(error) or type(error).__name__
    return f"{where}{what}" + (f" ({name})" if name else "")


def _holder(fd: int) -> str:
    """The pid and host a lock file records ("" if it is empty)."""
    os.lseek(fd, 0, os.SEEK_SET)
    return os.read(fd, 200).decode("utf-8", errors="replace").strip()


def _same_file(fd: int, path: Path) -> bool:
    try:
        return os.fstat(fd).st_ino == os.stat(path).st_ino
    except FileNotFoundError:  # its holder released (removed) it between our open and flock
        return False


@contextlib.contextmanager
def folder_lock(out: Path, *, note: Callable[[str], None] = print) -> Iterator[None]:
    """Holds ``out``'s lock (making the folder if needed) for the ``with`` block; FolderInUse
    (naming the holder) if another process holds it. Re-entrant within a process (the CLI takes
    it before its first output, the campaign runner again). A lock whose holder died is taken
    over, ``note`` saying so."""
    key = Path(out).resolve()
    if key in _held:
        _held[key] += 1
        try:
            yield
        finally:
            _held[key] -= 1
        return
    key.mkdir(parents=True, exist_ok=True)
    path = key / LOCK_FILE
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            if e.errno not in (errno.EACCES, errno.EAGAIN):
                os.close(fd)
                raise
            holder = _holder(fd) or "another process"
            os.close(fd)
            raise FolderInUse(
                f"--out {str(out)!r} is in use by {holder} (its lock {path}); wait for that "
                "command to finish or choose another --out"
            ) from None
        if _same_file(fd, path):
            break
        os.close(fd)  # we locked a file its holder had just removed: try again
    previous = _holder(fd)
    if previous:
        note(f"note: {path} was left by {previous}, which no longer runs: taking it over")
    os.ftruncate(fd, 0)
    os.lseek(fd, 0, os.SEEK_SET)
    os.write(fd, f"pid {os.getpid()} on host {platform.node()}\n".encode())
    _held[key] = 1
    try:
        yield
    finally:
        del _held[key]
        with contextlib.suppress(OSError):
            path.unlink()  # before the unlock, so that a waiting opener sees a new file
        os.close(fd)
