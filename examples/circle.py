# ruff: noqa: T201  (a script: it prints its results)
"""Climb 2 m, fly a 2 m circle in 8 s (the analytic velocity and acceleration fed forward), land; print the
tracking RMS error against the reference.

    python examples/circle.py udpin:0.0.0.0:14540 [--report DIR]
"""
import sys

import quadlink
from quadlink.paths import Circle


def main(url: str, report: str | None = None) -> int:
    with quadlink.connect(url) as v:
        v.takeoff(2.0)
        leg = v.follow(Circle(radius_m=2.0, period_s=8.0), hold_s=0.5)
        print(f"circle: {leg['duration_s']:.1f} s, tracking RMS {leg['tracking_rms_m']:.3f} m, "
              f"max {leg['max_error_m']:.3f} m")
        v.land()
        if report:
            v.write_report(report)
    return 0


if __name__ == "__main__":
    args = sys.argv[1:]
    rep = None
    if "--report" in args:
        i = args.index("--report")
        rep = args[i + 1]
        del args[i:i + 2]
    sys.exit(main(args[0] if args else "udpin:0.0.0.0:14540", rep))
