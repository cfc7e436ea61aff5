"""``python -m warp_erosion.sweep``: see :mod:`warp_erosion.sweep`."""

import sys

from .cli import main

sys.exit(main())
