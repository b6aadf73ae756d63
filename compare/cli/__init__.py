"""The ``stickslip`` command line: `commands` parses the flags and calls the library;
`render` draws its progress bars and tables."""

from .commands import app, bench_app

__all__ = ["app", "bench_app"]
