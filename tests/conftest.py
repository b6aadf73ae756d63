"""The test session installs the example engine plug-in (``tests/plugin``): on the path of
this process and of every process it starts (the CLI, Dask's workers), so the registry,
its conformance tests, the suite and the atlas meet a third-party adapter as a user's
installed package would bring it. Nothing is installed into the environment itself."""

from __future__ import annotations

import os
import sys
from pathlib import Path

PLUGIN_PATH = str(Path(__file__).parent / "plugin")

sys.path.insert(0, PLUGIN_PATH)
os.environ["PYTHONPATH"] = os.pathsep.join(
    [PLUGIN_PATH, *filter(None, [os.environ.get("PYTHONPATH")])]
)
