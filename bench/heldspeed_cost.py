"""The per-tick cost of `fly --freeze-speed-bound` (offboard/heldspeed.py, heldrates._speed_rate_bound), in one process.

    python bench/heldspeed_cost.py [--autopilot px4] [--steps "3,-2,-4;10,-10,-10"] [--repeat 3]

Flies each step with `--output rates` (lockstep, the bundled vehicle; `quadlink fly` in this process, the vehicle in
its own) and, at every tick, calls FreezeGovernor.rate_bound_xy on the tick's own inputs twice -- once with the speed
bound off, once on, in alternating order, each `--repeat` times, the shortest kept -- and sends what the flight's own
setting (off) returns, so the flight is the default one. The freeze guard's other per-tick calls (apply, xy_brake,
clamp_command, rate_bound) and the whole tick (ControlTick._control) are timed too. Printed: ratios only (with / without
the speed bound) of rate_bound_xy, of the guard's calls together, and of the whole tick, over all ticks and over the
ticks where the speed bound does its arithmetic (a braking rate, w < 0), plus how many ticks those are and on how
many it would cut the rate. Nothing is asserted; timings depend on the machine, ratios much less (give the load with them).
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from quadlink.offboard import tick as tick_mod  # noqa: E402
from quadlink.offboard.freeze import FreezeGovernor  # noqa: E402

_COUNTERS = ("n_rate_limited", "n_side_limited", "n_excess_limited", "n_speed_limited")
_GUARD = ("apply", "xy_brake", "clamp_command", "rate_bound")


class Recorder:
    """Per-tick nanoseconds: the guard's calls, rate_bound_xy off / on, the whole tick."""

    def __init__(self, repeat: int):
        self.repeat = repeat
        self.ticks: list = []          # (tick_ns, guard_other_ns, rbxy_off_ns, rbxy_on_ns, speed_active, cut)
        self._cur = None

    def begin(self):
        self._cur = {"other": 0, "off": 0, "on": 0, "active": False, "extra": 0, "cut": False}

    def end(self, tick_ns):
        c, self._cur = self._cur, None
        if c is not None and (c["off"] or c["on"]):      # only ticks that ran the rates output's held-rate bounds
            # the tick as flown: without this bench's extra calls (the repeats, the other setting), with one "off" call
            self.ticks.append((tick_ns - c["extra"], c["other"], c["off"], c["on"], c["active"], c["cut"]))


def install(rec: Recorder) -> None:
    """Patch the guard's methods and the tick with timers (this process only)."""
    pc = time.perf_counter_ns
    for name in _GUARD:
        orig = getattr(FreezeGovernor, name)

        def timed(self, *a, _orig=orig, **kw):
            t0 = pc()
            out = _orig(self, *a, **kw)
            if rec._cur is not None:
                rec._cur["other"] += pc() - t0
            return out
        setattr(FreezeGovernor, name, timed)

    rbxy = FreezeGovernor.rate_bound_xy

    def rate_bound_xy(self, p, q, st, target_xy, b_m_s2):
        t_in = pc()
        flown = self.speed_bound
        saved = {k: getattr(self, k) for k in _COUNTERS}
        best = {False: None, True: None}
        out = {}
        for i in range(rec.repeat):
            for sb in ((False, True) if i % 2 == 0 else (True, False)):
                for k, v in saved.items():
                    setattr(self, k, v)
                self.speed_bound = sb
                t0 = pc()
                r = rbxy(self, p, q, st, target_xy, b_m_s2)
                dt = pc() - t0
                best[sb] = dt if best[sb] is None else min(best[sb], dt)
                out[sb] = (r, {k: getattr(self, k) for k in _COUNTERS})
        self.speed_bound = flown
        r, counters = out[flown]
        for k, v in counters.items():
            setattr(self, k, v)
        if rec._cur is not None:
            rec._cur["off"] += best[False]
            rec._cur["on"] += best[True]
            rec._cur["active"] = rec._cur["active"] or _speed_active(self, p, q, st, target_xy)
            rec._cur["cut"] = rec._cur["cut"] or out[True][0] != out[False][0]
            rec._cur["extra"] += pc() - t_in - best[flown]
        return r
    FreezeGovernor.rate_bound_xy = rate_bound_xy

    ctrl = tick_mod.ControlTick._control

    def _control(self, *a, **kw):
        rec.begin()
        t0 = pc()
        try:
            return ctrl(self, *a, **kw)
        finally:
            rec.end(pc() - t0)
    tick_mod.ControlTick._control = _control


def _speed_active(gov, p, q, st, target_xy) -> bool:
    """Whether _speed_rate_bound gets past its early returns for this rate (a braking rate toward-target w < 0, more
    than 5 cm from the target): where its arithmetic runs."""
    from quadlink.offboard.heldrates import _toward
    if not gov.lift_force_held:
        return False
    tw = _toward(st, target_xy)
    if tw is None:
        return False
    _, _, _, ux, uy = tw
    return q * ux - p * uy < 0.0


def fly_one(autopilot: str, step: str, out: Path) -> int:
    from quadlink.cli.main import main as quadlink_main
    from quadlink.cli.procs import free_udp_port
    from testkit.flightmatrix import FAST_LAND, HEARTBEAT_WAIT
    from quadlink import autopilots, outputs
    n, e, d = (float(v) for v in step.split(","))
    port = free_udp_port()
    vargv = [sys.executable, "-m", "sim_vehicle", "--autopilot", autopilot, "--quiet", *FAST_LAND[autopilot],
             "--lockstep", "--out", f"udpout:127.0.0.1:{port}"]
    fargv = ["fly", "--connect", f"udpin:127.0.0.1:{port}", "--frame", "ned", "--target", f"{n:g}", f"{e:g}", f"{d:g}",
             "--hold", "2", "--output", "rates", "--out", str(out), "--stale-s", "3", "--no-plots", "--quiet",
             *HEARTBEAT_WAIT]
    for name, value in outputs.thrust_setup_params("rates", autopilots.by_name(autopilot)):
        fargv += ["--param", f"{name}={value:g}"]             # what makes thrust mean thrust (ArduPilot)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    holder: dict = {}
    timer = threading.Timer(0.3, lambda: holder.setdefault("veh", subprocess.Popen(
        vargv, env=env, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)))
    timer.start()
    try:
        return quadlink_main(fargv)
    finally:
        timer.cancel()
        veh = holder.get("veh")
        if veh is not None:
            veh.terminate()
            veh.wait(10)


def ratios(rows) -> str:
    if not rows:
        return "no ticks"
    tick = sum(r[0] for r in rows)
    other = sum(r[1] for r in rows)
    off = sum(r[2] for r in rows)
    on = sum(r[3] for r in rows)
    # the flight flew the "off" call inside the tick: the tick with the speed bound = tick - off + on
    return (f"rate_bound_xy {on / off:.2f}x, guard calls {(other + on) / (other + off):.2f}x, "
            f"whole tick {(tick - off + on) / tick:.3f}x (rate_bound_xy off = {off / tick:.1%} of the tick)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--autopilot", default="px4", choices=("px4", "ardupilot"))
    ap.add_argument("--steps", default="3,-2,-4;10,-10,-10")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    rec = Recorder(max(a.repeat, 1))
    install(rec)
    for step in a.steps.split(";"):
        rec.ticks = []
        with tempfile.TemporaryDirectory(prefix="heldspeed-cost-") as td:
            rc = fly_one(a.autopilot, step, Path(td))
        rows = rec.ticks
        act = [r for r in rows if r[4]]
        print(f"{a.autopilot} rates {step}: exit {rc}, {len(rows)} ticks, {len(act)} with a braking rate, "
              f"{sum(r[5] for r in rows)} whose rate the speed bound would cut (load {os.getloadavg()[0]:.1f})")
        print(f"  all ticks:           {ratios(rows)}")
        print(f"  braking-rate ticks:  {ratios(act)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
