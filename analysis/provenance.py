"""Where the numbers came from: file hashes and the software versions that computed them."""

from __future__ import annotations

import platform
import sys
from importlib import metadata

# The packages whose versions can change a number in the report.
_VERSIONED_PACKAGES = ("psychoclick", "numpy", "scipy", "pandas", "statsmodels", "matplotlib")


def software_versions() -> dict[str, str]:
    """Versions of Python and of each package that computes or draws the report.

    A package that is not installed (e.g. psychoclick run from a source tree) is reported as
    ``"not installed"`` rather than omitted, so a reader can tell the two cases apart.
    """
    versions = {"python": sys.version.split()[0], "platform": platform.platform()}
    for name in _VERSIONED_PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions
