"""``python -m sfsmc.cli``: the same as the ``sfsmc`` console script."""

import sys

from . import main

sys.exit(main())
