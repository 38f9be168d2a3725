"""``python -m fsms``: the ``fsms`` command."""

import sys

from .cli import main

sys.exit(main())
