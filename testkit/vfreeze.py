"""`quadlink fly` with a freeze of its controller in *vehicle* time, against a lockstep vehicle (issue 14's freezes,
reproducible and independent of the machine's load).

    python -m testkit.vfreeze S@T fly --connect ... --output rates ...     # S s frozen, T s after the step starts
    python -m testkit.vfreeze S@T+S2@T2 fly ...                          # two freezes in the same step (T2 >= T + S)

A SIGSTOP of quadlink (testkit/flightmatrix.py's `stall:` condition, real time) lets the autopilot fly the last
setpoint it got until quadlink is back; the figure then depends on when the signal lands and how loaded the machine
is (the slow link and freeze tables of docs/flying-real-vehicles.md carry the load). Here the lockstep vehicle's
frame is the clock: from T s of vehicle time after the (last) step starts, for S s, every frame is answered with the
last setpoint as sent (its content unchanged, stamped with the frame: what the autopilot holds), the controller does
not run; at the first frame after that it resumes exactly as `EventLoop._wall_tick` does after a stall -- the
controller restarted from the measured state (`loop.restart`), the freeze guard's recovery (`FreezeGovernor.recover`),
counted in `link.stalls` / `max_stall_s`. What this does not model: the wall-clock parts of a real stall (the
queued samples, the vehicle clock's ratio span, the 50 ms the guard allows for noticing the resume), which
tests/test_lockstep_freeze.py and the `stall:` condition still fly.
"""
from __future__ import annotations

import sys


def parse(spec: str) -> tuple[float, float]:
    """'S@T' -> (S, T) [s]: S > 0 frozen, T >= 0 after the step starts."""
    s, sep, t = spec.partition("@")
    try:
        dur, at = float(s), float(t)
    except ValueError:
        raise ValueError(f"freeze {spec!r}: expected S@T (seconds)") from None
    if not sep or not (0.0 < dur < 60.0) or not (0.0 <= at < 600.0):
        raise ValueError(f"freeze {spec!r}: need 0 < S < 60 and 0 <= T < 600 seconds")
    return dur, at


def parse_all(spec: str) -> list[tuple[float, float]]:
    """'S@T[+S2@T2...]' -> [(S, T), ...] in time order; a freeze may not start before the one before it has ended
    (the second freeze of a step is what a recovery's own setpoints must survive)."""
    out = sorted((parse(p) for p in spec.split("+")), key=lambda f: f[1])
    for (d0, t0), (_, t1) in zip(out, out[1:]):
        if t1 < t0 + d0 - 1e-3:                       # (back to back, rounded to 0.1 ms, passes)
            raise ValueError(f"freeze {spec!r}: a freeze at {t1:g} s starts before the one at {t0:g} s has ended")
    return out


def install(freezes, legs: int = 1) -> None:
    """Patch EventLoop so that the `legs`-th step's controller freezes for S s of vehicle time at T s after it starts,
    for each (S, T) of freezes (parse_all), one after the other (frames clock only; a wall-clocked flight is not
    touched)."""
    from quadlink.offboard import loop as lp

    freezes = [(float(d), float(a)) for d, a in freezes]
    on_sample, start_step = lp.EventLoop._on_sample, lp.EventLoop._start_step

    def _start_step(self, st, t):
        start_step(self, st, t)
        self._vf_legs = getattr(self, "_vf_legs", 0) + 1
        if self._vf_legs == legs:
            self._vf_windows = [(t + a, t + a + d) for d, a in freezes]
            self._vf_window = self._vf_windows.pop(0)

    def _on_sample(self):
        win = getattr(self, "_vf_window", None)
        if win is None or self.wall_clocked or not self.streaming or self.last_msg is None:
            return on_sample(self)
        t = self.tel.t_s
        if win[0] <= t < win[1] and self.phase in ("step", "hold"):
            self.resend_last(t)                          # what the autopilot holds, stamped with this frame
            self.n_setpoints += 1
            self._vf_frozen = True
            return None
        if t >= win[1] and getattr(self, "_vf_frozen", False):
            rest = getattr(self, "_vf_windows", [])
            self._vf_window = rest.pop(0) if rest else None   # the next freeze, if any; resume as _wall_tick does
            self._vf_frozen = False
            if self.phase in ("step", "hold"):
                self.resume_after_stall(self.tel.state, t - win[0])
                self.next_tick_t = -1.0                  # tick on this frame
        return on_sample(self)

    lp.EventLoop._on_sample = _on_sample
    lp.EventLoop._start_step = _start_step


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    legs = 1
    if argv and argv[0].startswith("--legs="):
        legs = int(argv.pop(0).partition("=")[2])
    if len(argv) < 2:
        print("usage: python -m testkit.vfreeze [--legs=N] S@T[+S2@T2...] fly ARGS...", file=sys.stderr)
        return 2
    try:
        freezes = parse_all(argv[0])
    except ValueError as e:
        print(f"testkit.vfreeze: {e}", file=sys.stderr)
        return 2
    install(freezes, legs)
    from quadlink.cli.main import main as quadlink_main
    return quadlink_main(argv[1:])


if __name__ == "__main__":
    sys.exit(main())
