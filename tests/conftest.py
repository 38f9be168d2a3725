"""Test configuration: derived models are cached inside the repo's pytest cache, not $HOME."""

import os
from pathlib import Path

os.environ.setdefault("FSMS_CACHE_DIR",
                      str(Path(__file__).resolve().parent.parent / ".pytest_cache" / "fsms-models"))
# the first compile of a structure is announced on stderr; tests that count stderr lines
# would see it whenever the kernel cache is cold (tests of the notice unset this)
os.environ.setdefault("FSMS_QUIET", "1")
