"""Test configuration: derived models are cached inside the repo's pytest cache, not $HOME."""

import os
from pathlib import Path

os.environ.setdefault("FSMS_CACHE_DIR",
                      str(Path(__file__).resolve().parent.parent / ".pytest_cache" / "fsms-models"))
