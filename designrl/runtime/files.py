"""Files the user names, and files the program writes.

Reading: only regular files of bounded size are opened. A directory, a FIFO, a device
(``/dev/zero``, ``/dev/urandom``) or a symlink to one is refused from ``os.stat`` without
being opened, so nothing blocks on a pipe or reads an endless device; the size limit is read
from the same ``os.stat`` before a byte is read.

Writing: a temporary file beside the target, flushed to disk, then renamed into place, so a
crash, a full disk or a bad input never leaves half a checkpoint, plot or report behind:
the old file stays as it was and the temporary file is removed.

Locking: ``exclusive_lock`` holds ``<target>.lock`` with ``fcntl.flock`` so two processes
never write one checkpoint; the kernel drops the lock when its process dies.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

from designrl.errors import UsageError

_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def describe_size(size: int) -> str:
    """Bytes for people: ``4 GiB``, ``256 MiB``, ``1.5 KiB``, ``12 bytes``."""
    for unit, scale in (("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if size >= scale:
            return f"{size / scale:.3g} {unit}"
    return f"{size} bytes"


def _kind(mode: int) -> str:
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def check_regular_file(path: Path, what: str, noun: str, max_bytes: int) -> os.stat_result:
    """``os.stat`` of ``path`` (following symlinks) if it is a regular file of at most
    ``max_bytes``; else ``UsageError`` "``{what} {path}``: ..." saying what it is instead.

    ``what`` names the setting's subject (``checkpoint``, ``terrain file``), ``noun`` what
    was expected (``checkpoint file``)."""
    try:
        info = os.stat(path)
    except FileNotFoundError:
        dangling = " (a symlink to a missing file)" if os.path.islink(path) else ""
        raise UsageError(f"{what} {path}: no such file{dangling}") from None
    except PermissionError:
        raise UsageError(f"{what} {path}: not readable (permission denied)") from None
    except OSError as error:  # ELOOP, ENAMETOOLONG, ENOTDIR: the path cannot name a file
        raise UsageError(f"{what} {path}: cannot be read ({error.strerror})") from None
    if not stat.S_ISREG(info.st_mode):
        kind = _kind(info.st_mode)
        if os.path.islink(path):
            kind = f"a symlink to {os.path.realpath(path)}, {kind}"
        raise UsageError(f"{what} {path}: is {kind}, not a {noun}")
    if info.st_size > max_bytes:
        raise UsageError(
            f"{what} {path}: {describe_size(info.st_size)} ({info.st_size} bytes) is over "
            f"the {describe_size(max_bytes)} limit for a {noun}"
        )
    return info


@contextlib.contextmanager
def open_regular_file(path: Path, what: str, noun: str, max_bytes: int) -> Iterator[BinaryIO]:
    """The file, opened for binary reading once ``check_regular_file`` accepts it.

    Opened without blocking and checked again on the open descriptor: a path swapped for a
    FIFO or a device between the check and the open is refused, never read."""
    info = check_regular_file(path, what, noun, max_bytes)
    try:
        descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except PermissionError:
        raise UsageError(f"{what} {path}: not readable (permission denied)") from None
    except OSError as error:
        raise UsageError(f"{what} {path}: cannot be opened ({error.strerror})") from None
    opened = os.fstat(descriptor)
    if (opened.st_dev, opened.st_ino) != (info.st_dev, info.st_ino) or not stat.S_ISREG(
        opened.st_mode
    ):
        os.close(descriptor)
        raise UsageError(f"{what} {path}: changed while it was being opened; try again")
    os.set_blocking(descriptor, True)
    with os.fdopen(descriptor, "rb") as handle:
        yield handle


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _sync_folder(folder: Path) -> None:
    """Make a rename in ``folder`` durable (not every file system can open a folder)."""
    with contextlib.suppress(OSError):
        descriptor = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
        try:
            os.fsync(descriptor)
        finally:
            os.close(descriptor)


@contextlib.contextmanager
def atomic_write(path: Path) -> Iterator[Path]:
    """Yield a temporary path with the target's suffix; on success it replaces ``path``.

    The temporary file is flushed to disk before the rename: a full disk (``ENOSPC``), a
    file-size limit (``EFBIG``) or an I/O error raises ``OSError`` here, from the write or
    the flush, while ``path`` still holds its old content; the temporary file is removed
    whatever happens."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(
        prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent
    )
    os.close(handle)
    try:
        yield Path(temporary)
        descriptor = os.open(temporary, os.O_RDONLY)
        try:
            os.fsync(descriptor)  # delayed allocation: a full disk may only show here
        finally:
            os.close(descriptor)
        os.chmod(temporary, 0o666 & ~_umask())  # mkstemp makes 0600; use the usual mode
        os.replace(temporary, path)
        _sync_folder(path.parent)
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)


def lock_path(target: Path) -> Path:
    """The lock file of ``target``: ``<target>.lock`` beside it."""
    return target.with_name(f"{target.name}.lock")


def _holder(descriptor: int) -> str:
    """The process id the lock's holder wrote into it, if it could."""
    with contextlib.suppress(OSError, UnicodeDecodeError):
        text = os.pread(descriptor, 32, 0).decode().strip()
        if text.isdigit():
            return f"process {text}"
    return "another process"


@contextlib.contextmanager
def exclusive_lock(target: Path, what: str) -> Iterator[Path]:
    """Hold ``<target>.lock`` exclusively for the block; refuse at once (``UsageError``
    naming ``what`` and the holder) when another process holds it.

    ``fcntl.flock`` locks belong to the open file: the kernel releases them when the
    holder exits, however it exits, so a killed run never leaves a stale lock. The holder
    removes the file while still holding it, and a taker checks that the file it locked is
    still the one at the path, so a lock is never taken on a file that was just removed.
    """
    lock = lock_path(target)
    while True:
        try:
            lock.parent.mkdir(parents=True, exist_ok=True)
            descriptor = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
        except OSError as error:
            raise UsageError(f"{what}: cannot create its lock {lock} ({error.strerror})") from None
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(descriptor)
            os.close(descriptor)
            raise UsageError(
                f"{what}: in use by another designrl train ({holder}, lock {lock}); one run "
                "writes it at a time: wait for that run to end or stop it"
            ) from None
        except OSError as error:
            os.close(descriptor)
            raise UsageError(f"{what}: cannot lock {lock} ({error.strerror})") from None
        try:
            current = os.stat(lock)
        except FileNotFoundError:
            current = None
        opened = os.fstat(descriptor)
        if current is not None and (current.st_dev, current.st_ino) == (
            opened.st_dev,
            opened.st_ino,
        ):
            break
        os.close(descriptor)  # its last holder removed it after we opened it: take the new one
    with contextlib.suppress(OSError):  # the holder's id is for the message only
        os.ftruncate(descriptor, 0)
        os.pwrite(descriptor, f"{os.getpid()}\n".encode(), 0)
    try:
        yield lock
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(lock)
        os.close(descriptor)
