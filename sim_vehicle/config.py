"""sim_vehicle's configuration (the command line's result, sim_vehicle/cli.py; tests build it directly)."""
from __future__ import annotations

from dataclasses import dataclass

from quadlink.core.params import Airframe, Gains

DEFAULT_OUTS = ("udpout:127.0.0.1:14540", "udpout:127.0.0.1:14550")


@dataclass
class Config:
    autopilot: str = "px4"
    sysid: int = 1
    outs: tuple = DEFAULT_OUTS
    speedup: float = 1.0
    lockstep: bool = False
    airframe: Airframe | None = None
    gains: Gains | None = None
    home: tuple | None = None                    # (lat, lon, alt AMSL); None: the personality's SITL default
    rate_hz: float = 250.0
    physics_hz: float = 1000.0
    physics: str = "paper"                       # sim_vehicle.backend: paper | rotorpy
    rotorpy_vehicle: str = "hummingbird"         # --physics rotorpy: RotorPy's vehicle parameter set
    rotorpy_params: tuple = ()                   # --rotorpy-param: ((name, value), ...) over its parameters
    rotorpy_hz: float = 1000.0                   # --rotorpy-hz: RotorPy's step rate = its inner-loop rate
    tlog: str | None = None
    log: str | None = None
    signing_key: bytes | None = None
    signing_link_id: int = 0
    signing_timestamp_file: str | None = None     # persisted signing timestamp (quadlink.link.signing)
    max_tcp_clients: int = 8                     # per tcpin link (quadlink.link.connection.MAX_TCP_CLIENTS)
    controller: tuple | None = None              # (sysid, compid): the only sender whose setpoints are used
    position_controller: str = "smc"             # onboard position controller (quadlink.control.make_controller)
    seed: int = 0
    lockstep_timeout_s: float = 1.0
    quiet: bool = False
    inner_loop: str = "autopilot"                # sim_vehicle.inner: the personality's own inner loop | paper
    kinematics: str | None = None                # quadlink.core.kinematics paper | rigid; None: rigid while the
                                                 # autopilot's own inner loop flies, else the paper's
    latency_ms: float = 0.0                      # estimator latency of the telemetry (sim_vehicle.estimator)
    noise_sigmas: tuple = ()                     # estimator noise: pos [m], vel [m/s], att [rad], rate [rad/s]
