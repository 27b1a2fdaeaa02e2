"""quadlink: the paper's backstepping sliding-mode controller as a MAVLink offboard controller."""
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("quadlink")      # the one version source: pyproject.toml's [project] version
except PackageNotFoundError:               # imported from a source tree that was never installed
    __version__ = "0+unknown"

__all__ = ["FenceError", "FlightError", "Vehicle", "__version__", "connect"]


def __getattr__(name):
    """The Python API (quadlink/api.py: connect, Vehicle, FlightError, FenceError), imported on first use so that
    `import quadlink` stays light."""
    if name in ("connect", "Vehicle", "FlightError", "FenceError"):
        from quadlink import api
        return getattr(api, name)
    raise AttributeError(f"module 'quadlink' has no attribute {name!r}")
