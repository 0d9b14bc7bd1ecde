"""``python -m regrid.filters`` = the ``regrid`` command."""

import sys

from .cli import console

sys.exit(console())
