"""``python -m fsms.cli``: the ``fsms`` command."""

import sys

from . import main

sys.exit(main())
