"""File I/O at the edges: TOML inputs read with clear errors, outputs written atomically."""

from __future__ import annotations

import os
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["atomic_write", "read_toml"]


def read_toml(path: Path, what: str, error: type[ValueError]) -> dict[str, Any]:
    """Parse the TOML file ``path``; an unreadable or malformed file raises ``error`` with a
    one-line message naming the file and ``what`` it was meant to be."""
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except OSError as exc:
        raise error(f"{path}: cannot read the {what} ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML: {exc}") from None


def atomic_write(path: Path, write: Callable[[Path], object]) -> Path:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it to ``path``.

    The rename is atomic, so ``path`` always holds either the previous complete version
    or the new one, even when the process is interrupted mid-write.
    """
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
