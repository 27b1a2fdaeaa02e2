"""quadlink: the paper's backstepping sliding-mode controller as a MAVLink offboard controller."""
__all__ = ["FenceError", "FlightError", "Vehicle", "__version__", "connect"]


def __getattr__(name):
    """The Python API (quadlink/api.py: connect, Vehicle, FlightError, FenceError), imported on first use so that
    `import quadlink` stays light."""
    if name in ("connect", "Vehicle", "FlightError", "FenceError"):
        from quadlink import api
        return getattr(api, name)
    if name == "__version__":     # read on first use: importlib.metadata costs ~25 ms of CPU at every start
        from importlib.metadata import PackageNotFoundError, version
        try:
            v = version("quadlink")            # the one version source: pyproject.toml's [project] version
        except PackageNotFoundError:           # imported from a source tree that was never installed
            v = "0+unknown"
        globals()["__version__"] = v
        return v
    raise AttributeError(f"module 'quadlink' has no attribute {name!r}")
