"""The test session installs the example engine plug-in (``tests/plugin``): on the path of
this process and of every process it starts (the CLI, Dask's workers), so the registry,
its conformance tests, the suite and the atlas meet a third-party adapter as a user's
installed package would bring it. Nothing is installed into the environment itself.

It also makes Ctrl-C deliverable: a shell without job control starts a background command
with SIGINT ignored, every process it starts inherits that, and the tests that interrupt a
CLI run with SIGINT would wait for it forever (seen: the README's test command run as
``bash .ci/run &`` from a script).
"""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

PLUGIN_PATH = str(Path(__file__).parent / "plugin")

sys.path.insert(0, PLUGIN_PATH)
os.environ["PYTHONPATH"] = os.pathsep.join(
    [PLUGIN_PATH, *filter(None, [os.environ.get("PYTHONPATH")])]
)
