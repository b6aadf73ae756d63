"""Files and input errors at the edges: TOML inputs read with clear errors, output
directories checked before work starts (or, asked to, cleared of a previous run's
outputs, and of nothing else) and claimed by one run at a time, outputs written
atomically.

Every error a user can cause is an `InputError` (or its `OutputError`), with a one-line
message; ``field`` names the argument it is about in the library's words (``"eta"``,
``"dt"``, ``"out"``), so that the command line can name its own flag instead.
"""

from __future__ import annotations

import errno
import fcntl
import glob
import os
import re
import secrets
import shutil
import tempfile
import threading
import time
import tomllib
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = [
    "LOCK_NAME",
    "MIN_FREE_TO_RECORD",
    "InputError",
    "OutputError",
    "atomic_write",
    "check_free_to_record",
    "claim_output",
    "prepare_outputs",
    "read_toml",
    "remove_outputs",
    "temporaries",
    "writing",
]


class InputError(ValueError):
    """A request that cannot be carried out as given (one line, naming what is wrong).

    Parameters
    ----------
    message : str
        The whole message, e.g. ``"eta must be in [0, 1], got 2.0"``.
    field : str, optional
        The argument it is about, as the library names it (``"eta"``, ``"engines"``).
    """

    def __init__(self, message: str, *, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


class OutputError(InputError):
    """An output directory that cannot be written, or outputs that already exist there."""

    def __init__(self, message: str, *, field: str = "out") -> None:
        super().__init__(message, field=field)


def read_toml(path: Path, what: str, error: type[ValueError]) -> dict[str, Any]:
    """Parse the TOML file ``path``; an unreadable or malformed file raises ``error`` with a
    one-line message naming the file and ``what`` it was meant to be.

    A file that is not UTF-8 text (TOML is UTF-8 by definition) is malformed too: the
    message names the first byte that does not decode and where it is.
    """
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except OSError as exc:
        raise error(f"{path}: cannot read the {what} ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        bad = exc.object[exc.start : exc.start + 1]
        raise error(
            f"{path}: not valid TOML: the {what} must be UTF-8 text, got byte 0x{bad.hex()} "
            f"at offset {exc.start}"
        ) from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML: {exc}") from None


@contextmanager
def writing(
    path: Path, what: str, *, errors: tuple[type[Exception], ...] = (OSError,)
) -> Iterator[None]:
    """Report a failure to write the output ``path`` (``what`` it is, e.g. ``"results"``)
    as an `OutputError` of one line: the reason and the space left where it goes (a full
    disk is the usual cause).

    ``errors`` are the exceptions that mean the write failed: `OSError`, and for a writer
    that reports its file's errors in its own way (rerun's recording raises
    ``RuntimeError("File-writer thread shut down prematurely")`` on a full disk) that one
    too. What was written before stays: every output is written to a temporary file and
    renamed, so the previous complete file is left (`atomic_write`).

    Raises
    ------
    OutputError
        ``"cannot write the results out/results.parquet (No space left on device; 0 B
        free there)"``.
    """
    try:
        yield
    except errors as exc:
        reason = (exc.strerror if isinstance(exc, OSError) else None) or str(exc)
        try:
            reason += f"; {_size(shutil.disk_usage(path.parent).free)} free there"
        except OSError:
            pass  # the directory itself is gone: the reason says enough
        raise OutputError(f"cannot write the {what} {path} ({reason})") from None


#: Free bytes a rerun recording needs where it is written before it is started. rerun's
#: ``save`` (0.41) never returns when its file cannot be written as it opens (its sink's
#: flush waits on a writer thread that died with ENOSPC: seen on a tmpfs with ~20 kB
#: left), so a recording is not started on a disk this close to full; what a recording
#: writes later fails with an error rerun does raise (`writing`).
MIN_FREE_TO_RECORD = 1_000_000


def check_free_to_record(path: Path) -> None:
    """Refuse to start the recording ``path`` where its directory has less than
    `MIN_FREE_TO_RECORD` bytes free.

    Raises
    ------
    OutputError
        ``"cannot write the recording out/s.rrd (21 kB free there, under the 1 MB a
        recording needs to start)"``.
    """
    free = shutil.disk_usage(path.parent).free
    if free < MIN_FREE_TO_RECORD:
        raise OutputError(
            f"cannot write the recording {path} ({_size(free)} free there, under the "
            f"{_size(MIN_FREE_TO_RECORD)} a recording needs to start)"
        )


def _size(n: float) -> str:
    """``n`` bytes in words: ``0 B``, ``12 kB``, ``3.4 GB``."""
    for unit in ("B", "kB", "MB", "GB"):
        if n < 1000:
            return f"{n:.3g} {unit}"
        n /= 1000
    return f"{n:.3g} TB"


def prepare_outputs(directory: Path, paths: Iterable[Path], *, force: bool = False) -> None:
    """Create ``directory`` and make sure it is writable and that no path of ``paths``
    exists -- or, with ``force``, remove those that do (`remove_outputs`).

    The messages do not begin with a path: the command line prefixes its flag (``--out``)
    to a message that begins with the field's name, and a path may begin with ``out``.

    Parameters
    ----------
    directory : Path
        The output directory; created if needed.
    paths : iterable of Path
        The files the run will write there.
    force : bool
        Reuse a directory that already holds these outputs: remove them and their
        temporary files, and nothing else.

    Raises
    ------
    OutputError
        When the directory cannot be created or written, an output file exists and
        ``force`` is False (nothing is ever overwritten unasked), or ``force`` cannot
        remove one.
    """
    try:
        directory.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=directory):
            pass
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise OutputError(f"the output directory {directory} is not writable ({reason})") from None
    paths = list(paths)
    if force:
        remove_outputs(paths, within=directory)
        return
    for path in paths:
        if path.exists():
            raise OutputError(
                f"the output {path} already exists; choose another output directory, or "
                "--force to replace the outputs there"
            )


def temporaries(path: Path) -> list[Path]:
    """The temporary files a write of ``path`` may leave beside it when interrupted:
    `atomic_write`'s ``.NAME.<pid>-<hex>.tmp`` (``.NAME.tmp`` before writers had names of
    their own) and a recording's ``.NAME.<hex>.partial``."""
    mine = re.compile(rf"\.{re.escape(path.name)}\.\d+-[0-9a-f]+\.tmp")
    written = [p for p in path.parent.glob(f".{glob.escape(path.name)}.*.tmp")
               if mine.fullmatch(p.name)]  # fmt: skip
    partial = path.parent.glob(f".{glob.escape(path.name)}.*.partial")
    return [path.with_name(f".{path.name}.tmp"), *sorted(written), *sorted(partial)]


def remove_outputs(paths: Iterable[Path], *, within: Path) -> None:
    """Remove the output files ``paths`` and their `temporaries`, then the directories
    below ``within`` that this leaves empty; nothing else is touched.

    Raises
    ------
    OutputError
        When a file cannot be removed (e.g. a directory stands at an output's path).
    """
    parents: set[Path] = set()
    for path in paths:
        for file in (path, *temporaries(path)):
            if not file.exists() and not file.is_symlink():
                continue
            try:
                file.unlink()
            except OSError as exc:
                reason = exc.strerror or type(exc).__name__
                raise OutputError(f"cannot remove the earlier output {file} ({reason})") from None
        parents.update(p for p in path.parents if within in p.parents)
    for parent in sorted(parents, key=lambda p: len(p.parts), reverse=True):
        if parent.is_dir() and not any(parent.iterdir()):
            parent.rmdir()


def atomic_write(path: Path, write: Callable[[Path], object]) -> Path:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it to ``path``.

    The rename is atomic, so ``path`` always holds either the previous complete version
    or the new one, even when the process is interrupted mid-write. The temporary file's
    name is the writer's own (``.NAME.<pid>-<hex>.tmp``, found by `temporaries`): two
    writers of one path never share one, and the last rename wins.
    """
    tmp = path.with_name(f".{path.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


#: The lock file of an output directory claimed by a run (`claim_output`).
LOCK_NAME = ".stickslip.lock"


@dataclass
class _Claim:
    fd: int
    thread: int
    depth: int


_claims: dict[Path, _Claim] = {}
_claims_guard = threading.Lock()


@contextmanager
def claim_output(directory: Path) -> Iterator[Path]:
    """Hold an exclusive claim on the output directory ``directory`` for a run's length.

    The claim is an ``fcntl.flock`` on ``directory/.stickslip.lock`` (`LOCK_NAME`), which
    holds the pid of the run; the directory is created if needed. It is released on any
    exit, an exception's or a killed process's included (the kernel drops the lock with
    the process), and the lock file is removed then. Claims of the same directory nest
    in one thread (a command that holds the claim may call a runner that claims it too);
    any other claim is refused at once.

    Yields
    ------
    Path
        The lock file.

    Raises
    ------
    OutputError
        ``"out D is in use by another stickslip run (pid N)"`` when another process or
        thread holds the claim, or the directory cannot be created or written.
    """
    directory = Path(directory)
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise OutputError(f"the output directory {directory} is not writable ({reason})") from None
    key, lock = directory.resolve(), directory / LOCK_NAME
    with _claims_guard:
        held = _claims.get(key)
        if held is not None and held.thread != threading.get_ident():
            raise OutputError(_in_use(directory, os.getpid()))
        if held is None:
            held = _claims[key] = _Claim(_lock(directory, lock), threading.get_ident(), 0)
        held.depth += 1
    try:
        yield lock
    finally:
        with _claims_guard:
            held.depth -= 1
            if not held.depth:
                del _claims[key]
                lock.unlink(missing_ok=True)  # while still locked: see _lock
                os.close(held.fd)


def _lock(directory: Path, lock: Path) -> int:
    """The open, flock-ed and pid-stamped lock file of ``directory`` (its descriptor).

    A lock file is removed by the run that holds it as it releases it, so a file opened
    here may be one that was just removed; the flock is kept only when the path still
    names the locked file, else the claim is tried again on the new one.
    """
    while True:
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            reason = exc.strerror or type(exc).__name__
            raise OutputError(
                f"the output directory {directory} is not writable ({reason})"
            ) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            pid = _holder(fd)
            os.close(fd)
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise OutputError(
                    f"cannot claim the output directory {directory} ({exc.strerror})"
                ) from None
            raise OutputError(_in_use(directory, pid)) from None
        try:
            same = os.fstat(fd).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False
        if same:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
            return fd
        os.close(fd)


def _holder(fd: int) -> int | None:
    """The pid in a lock file held by another run; it writes it just after locking, so an
    empty file is read again for a moment."""
    for _ in range(20):
        text = os.pread(fd, 32, 0).decode(errors="replace").strip()
        if text.isdigit():
            return int(text)
        time.sleep(0.01)
    return None


def _in_use(directory: Path, pid: int | None) -> str:
    who = "another stickslip run" + ("" if pid is None else f" (pid {pid})")
    return f"out {directory} is in use by {who}"
