"""The Python API: fly a MAVLink vehicle from a script or a notebook with the same flight as `quadlink fly`.

    import quadlink
    with quadlink.connect("udpin:0.0.0.0:14540") as v:       # waits for the autopilot, configures, checks
        v.takeoff(2.0)                                      # stream, arm, offboard, climb 2 m
        v.goto(3, -2, -4)                                   # NED metres relative to the start
        v.follow("circle:radius=2,period=8")                # or a quadlink.paths trajectory object
        print(v.position_ned_m, v.mode, v.armed)
        v.land()                                            # LAND, wait for the ground, disarm

Positions are NED metres relative to where the vehicle was when `connect` returned (the frame a PX4 or MAVSDK
user writes), yaw in degrees clockwise from North. Leaving the `with` block by an exception lands and disarms
(if quadlink had taken control); a failed step raises FlightError carrying the FlightResult. The safety is the
CLI's (one code path, quadlink.offboard.flight.Flight): geofence and ceiling checked before every move (a refused
move raises FenceError and leaves the vehicle holding where it is), stale telemetry, the link guard, another
pilot or failsafe taking over, duplicate ids.

The vehicle is commanded only inside a call: each call streams setpoints until its move is done (and a hold
keeps it there for hold_s). Between calls nothing is sent, so call the next move promptly (PX4 leaves OFFBOARD
after COM_OF_LOSS_T, default 1 s, without setpoints), or use hold(seconds). Against the bundled lockstep vehicle
time simply stops between calls.
"""
from __future__ import annotations

import logging
import math
import threading
from dataclasses import replace

from quadlink.core.frames import flip_euler, ned_from_paper, yaw_paper_from_ned
from quadlink.core.model import PHI, PSI, THETA, VX, VY, VZ, X, Y, Z
from quadlink.link import LinkError, mavlink
from quadlink.offboard.flight import Flight, FlightResult, FlyConfig
from quadlink.offboard.safety import Fence, Interrupt
from quadlink.sim.monitor import EXIT_ABORTED, EXIT_OK, EXIT_REFUSED

__all__ = ["FenceError", "FlightError", "Vehicle", "connect"]

_log = logging.getLogger("quadlink.api")


class FlightError(RuntimeError):
    """A flight step that failed; `.result` is the FlightResult so far, `.code` the `quadlink fly` exit code."""

    def __init__(self, result: FlightResult):
        super().__init__(result.reason)
        self.result = result
        self.code = result.code


class FenceError(ValueError):
    """A move refused before it was started (outside the fence box or above the ceiling); the vehicle holds."""


def connect(url: str = "udpin:0.0.0.0:14540", *, output: str = "attitude", controller: str = "smc",
            fence_box_m: float = 50.0, ceiling_m: float = 30.0, accept_radius_m: float = 0.1,
            heartbeat_timeout_s: float = 15.0, quiet: bool = True, **config) -> Vehicle:
    """Connect, detect the autopilot, configure and wait for telemetry (nothing that moves the vehicle).
    Extra keyword arguments are FlyConfig fields (e.g. set_params=(("GUID_OPTIONS", 8),), rate_hz=100.0,
    gains=quadlink.core.params.load_gains("tuned")). Raises FlightError if there is no usable vehicle."""
    cfg = FlyConfig(connect=url, output=output, controller=controller, fence=Fence(box_m=fence_box_m,
                    ceiling_m=ceiling_m), arrive_tol_m=accept_radius_m, heartbeat_timeout_s=heartbeat_timeout_s,
                    quiet=quiet, hold_s=0.0, **config)
    if cfg.gains is None and output != "actuator":
        from quadlink.cli.fly import default_gains
        cfg = replace(cfg, gains=default_gains(output))      # the CLI's default for attitude/rates
    v = Vehicle(cfg)
    v._open()
    return v


class Vehicle:
    """One vehicle under quadlink's control; make it with connect()."""

    def __init__(self, cfg: FlyConfig):
        self.cfg = cfg
        self._f = Flight(cfg)
        self._intr = None
        self._started = False
        self._closed = False
        self._failed: FlightResult | None = None

    # ------------------------------------------------------------------ context manager
    def __enter__(self) -> Vehicle:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None and self._f.in_control:
            _log.warning("leaving the block by %s: landing", exc_type.__name__)
            self._f.streaming = True
            self._call(self._f._land_sequence, raise_error=False)
        self.close()

    # ------------------------------------------------------------------ telemetry (NED, relative to the start)
    @property
    def position_ned_m(self) -> tuple:
        st, s0 = self._f.tel.state, self._f.start_xyz
        return tuple(a + 0.0 for a in ned_from_paper((st[X] - s0[0], st[Y] - s0[1], st[Z] - s0[2])))  # no -0.0

    @property
    def velocity_ned_m_s(self) -> tuple:
        st = self._f.tel.state
        return tuple(a + 0.0 for a in ned_from_paper((st[VX], st[VY], st[VZ])))

    @property
    def attitude(self) -> tuple:
        """(roll, pitch, yaw) [deg], NED/FRD (yaw clockwise from North)."""
        st = self._f.tel.state
        return tuple(math.degrees(a) for a in flip_euler(st[PHI], st[THETA], st[PSI]))

    @property
    def armed(self) -> bool:
        return bool(self._f.tel.armed)

    @property
    def mode(self) -> str:
        hb, v = self._f.tel.heartbeat, self._f.vehicle
        return v.mode_name(hb.custom_mode) if hb is not None and v is not None else "unknown"

    @property
    def landed(self) -> bool:
        return self._f.tel.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND

    @property
    def time_s(self) -> float:
        """The vehicle's clock [s] (telemetry time_boot_ms)."""
        return self._f.tel.t_s

    @property
    def legs(self) -> list:
        """Per-move metrics so far (as in metrics.json's "legs")."""
        return list(self._f.legs)

    # ------------------------------------------------------------------ moves
    def takeoff(self, altitude_m: float = 2.0, hold_s: float = 0.0) -> dict:
        """Stream, arm, switch to the offboard mode and climb altitude_m above the start."""
        _finite("altitude_m", altitude_m)
        if altitude_m <= 0:
            raise ValueError(f"altitude_m must be > 0, got {altitude_m!r}")
        return self.goto(0.0, 0.0, -altitude_m, hold_s=hold_s)

    def goto(self, north_m: float, east_m: float, down_m: float, yaw_deg: float | None = None,
             hold_s: float = 0.0) -> dict:
        """Fly to (north, east, down) [m] relative to the start (within the accept radius), then hold hold_s.
        yaw_deg: heading clockwise from North (None: keep the current one). Returns the leg's metrics."""
        for name, val in (("north_m", north_m), ("east_m", east_m), ("down_m", down_m), ("hold_s", hold_s)):
            _finite(name, val)
        if yaw_deg is not None:
            _finite("yaw_deg", yaw_deg)
        f = self._f
        tgt = f.absolute_from_ned((north_m, east_m, down_m))
        why = self.cfg.fence.check(f.start_xyz, tgt)
        if why:
            raise FenceError(f"goto({north_m:g}, {east_m:g}, {down_m:g}) refused: {why}")
        yaw = None if yaw_deg is None else yaw_paper_from_ned(math.radians(yaw_deg))
        self._ensure_started([tgt])
        return self._call(f.fly_to, tgt, yaw, float(hold_s), "")

    def follow(self, trajectory, hold_s: float = 0.0) -> dict:
        """Fly a trajectory (quadlink.paths.Circle / Figure8, or a spec such as "circle:radius=2,period=8") from
        where the vehicle is, with its velocity and acceleration fed forward; returns the leg's metrics with
        the tracking RMS error."""
        from quadlink.paths import parse_trajectory
        label = trajectory if isinstance(trajectory, str) else type(trajectory).__name__.lower()
        traj = parse_trajectory(trajectory) if isinstance(trajectory, str) else trajectory
        f = self._f
        origin = f.target_abs if f.legs and f.target_abs is not None else f.start_xyz
        n = max(2, int(traj.duration_s / 0.1))
        for k in range(n + 1):
            p = f.from_origin(origin, traj.sample(traj.duration_s * k / n).pos_ned_m)
            why = self.cfg.fence.check(f.start_xyz, p)
            if why:
                raise FenceError(f"follow({label}) refused: {why}")
        self._ensure_started([])
        return self._call(f.follow, traj, label, float(hold_s))

    def hold(self, seconds: float) -> None:
        """Keep holding the last target for `seconds` of vehicle time."""
        _finite("seconds", seconds)
        f = self._f
        if not f.in_control:
            raise FlightError(f.result(EXIT_REFUSED, "hold(): the vehicle is not under quadlink's control"))
        tel = f.tel

        def _hold():
            t_end = tel.t_s + seconds
            f._spin(lambda: tel.t_s >= t_end, seconds + 30.0, "hold", vehicle_time=True)
        self._call(_hold)

    def land(self) -> None:
        """LAND (the autopilot's landing), wait for the ground, disarm. No setpoints once LAND is accepted
        (a wall-clocked link; a lockstep bundled vehicle still gets its clock ticks)."""
        if not self._f.in_control:
            return
        self._call(self._f._land_sequence)

    def close(self) -> FlightResult:
        """Stop commanding and close the link; returns the FlightResult (report: quadlink.offboard.report)."""
        f = self._f
        if not self._closed:
            self._closed = True
            f.streaming = False
            if f.conn is not None:
                f.conn.close()
            if self._intr is not None:
                self._intr.__exit__(None, None, None)
        r = self._failed or f.result(EXIT_OK, "flight complete")
        return r

    def write_report(self, out_dir, plots: bool = True) -> dict:
        """metrics.json, internals, plots of what has been flown (as `quadlink fly --out`)."""
        from quadlink.offboard.report import write_report
        r = self._failed or self._f.result(EXIT_OK, "flight complete")
        return write_report(r, out_dir, output=self.cfg.output, airframe_name=self._f.airframe.name, plots=plots)

    # ------------------------------------------------------------------ internals
    def _open(self) -> None:
        f = self._f
        if threading.current_thread() is threading.main_thread():
            self._intr = Interrupt().__enter__()     # Ctrl-C: land, as in the CLI (only the main thread has signals)
            f.intr = self._intr
        try:
            f.open_link()
        except LinkError as e:
            from quadlink.link.endpoint import LinkUnreachable
            self._failed = f.result(EXIT_ABORTED if isinstance(e, LinkUnreachable) else EXIT_REFUSED, str(e))
            self.close()
            raise FlightError(self._failed) from None
        self._call(f.connect_phase)

    def _ensure_started(self, targets_abs) -> None:
        if self._started:
            return
        f = self._f
        self._call(f.preflight, targets_abs)
        self._call(f.start)
        self._started = True

    def _call(self, fn, *args, raise_error: bool = True):
        """Run a phase of the flight; an abort becomes FlightError (after the flight's own handling: land if it
        had control)."""
        if self._failed is not None:
            raise FlightError(self._failed)
        if self._closed:
            raise FlightError(self._f.result(EXIT_ABORTED, "the vehicle's link is closed"))
        f = self._f
        f._stale_from = f.clock()        # staleness counts from this call (nothing was expected in between)
        out = []
        code, reason = f.guarded(lambda: out.append(fn(*args)))
        if code != EXIT_OK:
            self._failed = f.result(code, reason)
            if raise_error:
                raise FlightError(self._failed)
            return None
        return out[0] if out else None


def _finite(name, v) -> None:
    if not (isinstance(v, (int, float)) and math.isfinite(v)):
        raise ValueError(f"{name} must be a finite number, got {v!r}")

