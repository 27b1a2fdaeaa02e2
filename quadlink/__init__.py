"""quadlink: the paper's backstepping sliding-mode controller as a MAVLink offboard controller."""
__version__ = "0.1.0"
