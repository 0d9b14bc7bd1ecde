"""``python -m regrid.filters`` = the ``regrid`` command."""

import sys

from .cli import main

sys.exit(main())
