"""heapfoam: heaps on a submerged particle bed under an oscillating plate."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("heapfoam")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"
