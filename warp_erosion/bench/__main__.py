"""``python -m warp_erosion.bench``: see :mod:`warp_erosion.bench`."""

import sys

from .cli import main

sys.exit(main())
