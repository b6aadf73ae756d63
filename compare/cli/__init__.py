"""The ``stickslip`` command line: `commands` parses the flags and calls the library
(`tune_command` the tune's); `render` draws its progress bars and tables.

rerun's own log lines are turned off here for the crates that write recordings (unless
``RUST_LOG`` is set): rerun reads ``RUST_LOG`` as it is imported, and their errors -- a
full disk, "File-writer thread shut down prematurely" -- repeat what the command reports
in one line.
"""

import os

os.environ.setdefault("RUST_LOG", "warn,re_sdk=off,re_log_encoding=off")

from .commands import app, bench_app  # after RUST_LOG: it imports rerun
from .tune_command import tune_command  # registers 'stickslip tune' on app

__all__ = ["app", "bench_app", "tune_command"]
