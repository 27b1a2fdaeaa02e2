"""The one place controllers are built: make_controller(name, ...) -> a Controller (quadlink.control.protocol).

    ctl = make_controller("smc", airframe, gains, 250.0, output="wrench")          # the paper's SMC, corrected
    ctl = make_controller("smc-as-printed", airframe, gains, 250.0, as_printed="altitude")
    ctl = make_controller("pid", airframe, None, 250.0, output="attitude")         # PX4-style cascade

`gains` is the controller's own gains type: quadlink.core.params.Gains for the SMC variants (a Stacked
Gains in the batch engine), quadlink.control.pid.PIDGains (None = PX4's defaults) for the PID.
`ops=ARRAY` and a `coeffs` of (N,) arrays build the batch-engine version of the same controller.
Extra keyword options go to the controller (SMC: reference=; smc-as-printed: as_printed=all|altitude|attitude).
A new controller is one module plus one line in _REGISTRY below.
"""
from __future__ import annotations

import inspect

from quadlink.core.ops import SCALAR

# name -> "module:Class" (imported on first use). A new controller is one module and one line here; the CLIs'
# --controller choices come from SELECTABLE (smc-as-printed is reached through --as-printed).
_REGISTRY = {
    "smc": "quadlink.control.controller:SMCController",
    "smc-as-printed": "quadlink.control.controller:AsPrintedSMC",
    "pid": "quadlink.control.pid:PIDController",
}
CONTROLLERS = tuple(_REGISTRY)
# Offline-plant controllers (output wrench only, not a Controller for every stage, not selectable): the SMC's
# attitude/rates output through a model of an autopilot's inner loop (options inner=InnerLoopModel,
# inner_output=attitude|rates), which the batch engine and the tuning fly with the inner-loop lag in the loop.
_OFFLINE_PLANT = {
    "smc-inner": "quadlink.sim.innerlag:ThroughInnerLoop",
}
# A controller with a gains type of its own (name -> "module:Class", built with no arguments for its defaults);
# the others take quadlink.core.params.Gains, the SMC's.
_OWN_GAINS = {
    "pid": "quadlink.control.pid:PIDGains",
}
SELECTABLE = tuple(n for n in CONTROLLERS if n != "smc-as-printed")


def _classes():
    import importlib
    out = {}
    for name, spec in (_REGISTRY | _OFFLINE_PLANT).items():
        mod, cls = spec.split(":")
        out[name] = getattr(importlib.import_module(mod), cls)
    return out


def has_own_gains(name: str) -> bool:
    """True if controller `name` takes a gains type of its own, not the SMC's Gains."""
    return name in _OWN_GAINS


def flown_gains(name: str, gains=None):
    """The gains controller `name` flies when the caller holds the SMC's `gains` (a Gains, or None for the
    bundled default set): those for the SMC variants; a controller with a gains type of its own flies that
    type's defaults (the PID: PIDGains(), PX4's parameter defaults) unless `gains` are of that type already."""
    if not has_own_gains(name):
        if gains is None:
            from quadlink.core.params import load_gains
            gains = load_gains()
        return gains
    import importlib
    mod, name_ = _OWN_GAINS[name].split(":")
    cls = getattr(importlib.import_module(mod), name_)
    return gains if isinstance(gains, cls) else cls()


def make_controller(name: str, airframe, gains=None, rate_hz: float = 250.0, *, output: str = "wrench",
                    ops=SCALAR, coeffs=None, **options):
    """Build controller `name` for `airframe` with `gains`, ticking at rate_hz, stopping at stage `output`."""
    if name not in CONTROLLERS and name not in _OFFLINE_PLANT:
        raise ValueError(f"controller must be one of {', '.join(CONTROLLERS)}, got {name!r}")
    cls = _classes()[name]
    if name == "smc-as-printed" and "as_printed" in options:
        options["which"] = options.pop("as_printed")
    accepted = inspect.signature(cls.__init__).parameters
    for k in list(options):
        if k not in accepted and not any(p.kind is p.VAR_KEYWORD for p in accepted.values()):
            raise ValueError(f"controller {name} has no option {k!r}")
    if gains is None:
        gains = flown_gains(name, None)
    return cls(airframe, gains, rate_hz, output=output, ops=ops, coeffs=coeffs, **options)
