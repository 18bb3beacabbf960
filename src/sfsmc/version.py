"""The toolkit's version, and the versions of what produced a run."""

from __future__ import annotations

import platform

__version__ = "0.2.0"


def versions() -> dict[str, str]:
    """Versions of what produced a run."""
    import matplotlib
    import numpy
    import pinocchio
    import scipy

    return {
        "sfsmc": __version__,
        "pinocchio": pinocchio.__version__,
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "matplotlib": matplotlib.__version__,
        "python": platform.python_version(),
    }
