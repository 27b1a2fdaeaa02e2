# ruff: noqa: T201  (a script: it prints its results)
"""Three vehicles at once, one thread each, each to its own target (PX4 SITL multi-vehicle: instance N sends to
14540 + N; `sim-vehicle --instance N` does the same).

    python examples/three_vehicles.py udpin:0.0.0.0:14540 udpin:0.0.0.0:14541 udpin:0.0.0.0:14542
"""
import sys
import threading

import quadlink

TARGETS = [(2.0, 0.0, -2.0), (0.0, 2.0, -3.0), (-1.0, -1.0, -1.5)]       # NED from each one's start


def fly(url: str, target, results: dict, key: int) -> None:
    try:
        with quadlink.connect(url) as v:
            v.takeoff(1.0)
            results[key] = v.goto(*target, hold_s=0.5)
            v.land()
    except quadlink.FlightError as e:
        results[key] = e


def main(urls) -> int:
    results: dict = {}
    threads = [threading.Thread(target=fly, args=(u, TARGETS[i % len(TARGETS)], results, i)) for i, u in enumerate(urls)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    ok = True
    for i in range(len(urls)):
        r = results.get(i)
        if isinstance(r, dict):
            print(f"vehicle {i}: reached {r['target_ned_m']} after {r['time_to_arrive_s']:.2f} s")
        else:
            ok = False
            print(f"vehicle {i}: FAILED: {r}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:] or [f"udpin:0.0.0.0:{14540 + n}" for n in range(3)]))
