# ruff: noqa: T201  (a script: it prints its results)
"""A 3 m square at 2.5 m, facing along each side, then land.

    python examples/waypoint_square.py udpin:0.0.0.0:14540
"""
import sys

import quadlink

SIDE_M, DOWN_M = 3.0, -2.5
CORNERS = [(SIDE_M, 0.0, 0.0), (SIDE_M, SIDE_M, 90.0), (0.0, SIDE_M, 180.0), (0.0, 0.0, 270.0)]  # N, E, yaw


def main(url: str) -> int:
    with quadlink.connect(url, accept_radius_m=0.2) as v:
        v.takeoff(-DOWN_M)
        for north, east, yaw in CORNERS:
            leg = v.goto(north, east, DOWN_M, yaw_deg=yaw)
            print(f"corner {leg['target_ned_m']}: {leg['time_to_arrive_s']:.2f} s, heading {v.attitude[2]:.0f} deg")
        v.land()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "udpin:0.0.0.0:14540"))
