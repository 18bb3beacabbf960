"""The toolkit's version, and the versions of what produced a run."""

from __future__ import annotations

import platform

__version__ = "0.2.0"


def versions() -> dict[str, str]:
    """Versions of what produced a run (read from the installed distributions: importing
    matplotlib and scipy for their version would cost a second to a command that uses
    neither)."""
    import numpy
    import pinocchio

    return {
        "sfsmc": __version__,
        "pinocchio": pinocchio.__version__,
        "numpy": numpy.__version__,
        "scipy": _distribution_version("scipy"),
        "matplotlib": _distribution_version("matplotlib"),
        "python": platform.python_version(),
    }


def _distribution_version(name: str) -> str:
    from importlib import metadata

    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "not installed"
