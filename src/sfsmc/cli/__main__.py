"""``python -m sfsmc.cli``: the same as the ``sfsmc`` console script."""

from . import console_main

console_main()
