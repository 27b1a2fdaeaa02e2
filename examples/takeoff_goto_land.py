# ruff: noqa: T201  (a script: it prints its results)
"""Take off 2 m, fly 3 m north and 2 m west while climbing to 4 m, come back, land.

    python examples/takeoff_goto_land.py udpin:0.0.0.0:14540

The URL is where the autopilot sends (PX4 SITL: udpin:0.0.0.0:14540; the bundled vehicle:
`sim-vehicle --autopilot px4` sends there too). Positions are NED metres relative to the start.
"""
import sys

import quadlink


def main(url: str) -> int:
    with quadlink.connect(url) as v:
        print(f"connected: mode {v.mode}, armed {v.armed}, at {v.position_ned_m}")
        v.takeoff(2.0)
        leg = v.goto(3.0, -2.0, -4.0, hold_s=1.0)
        print(f"reached {leg['target_ned_m']} after {leg['time_to_arrive_s']:.2f} s; at "
              f"{tuple(round(a, 2) for a in v.position_ned_m)}")
        v.goto(0.0, 0.0, -2.0)
        v.land()
        print(f"landed: {v.landed}, armed {v.armed}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "udpin:0.0.0.0:14540"))
