"""``python -m warp_erosion.study``."""

import sys

from . import main

sys.exit(main())
