"""quadlink: the paper's backstepping sliding-mode controller as a MAVLink offboard controller."""
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("quadlink")      # the one version source: pyproject.toml's [project] version
except PackageNotFoundError:               # imported from a source tree that was never installed
    __version__ = "0+unknown"
