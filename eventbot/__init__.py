"""Project-wide foundations shared by every package: the error base, the version, the CLI error contract.

Nothing here imports :mod:`tracker`, :mod:`sim`, :mod:`perception` or :mod:`behaviors`; they all may import it.
"""

from __future__ import annotations

from importlib import metadata

try:
    __version__ = metadata.version("eventbot")
except metadata.PackageNotFoundError:  # a source tree that was not installed
    __version__ = "0+unknown"
