"""Controllers: the protocol (protocol.py), the paper's SMC (controller.py, smc.py, reference.py), the PX4-style
PID (pid.py), built in one place by make_controller (registry.py)."""


def make_controller(*args, **kwargs):
    """quadlink.control.registry.make_controller (imported on first use: keeps `import quadlink.control.smc` light)."""
    from quadlink.control.registry import make_controller as make
    return make(*args, **kwargs)
