"""Test configuration: make the repository importable when it is not installed."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
try:
    import znw_pin  # noqa: F401
except ModuleNotFoundError:  # running from a plain checkout
    sys.path.insert(0, str(ROOT))

import os  # noqa: E402

from hypothesis import settings  # noqa: E402

# Property tests draw the same examples on every run (CI lands or fails reproducibly); set
# HYPOTHESIS_PROFILE=explore to draw new ones (a failure found so is kept as an @example).
settings.register_profile("repro", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repro"))
