"""Physical floor of the coupled [10, 10, 10] move for a weak vehicle (docs/history/batch-sessions.md,
"What R11 changed").

A point mass with thrust f <= (T/W) g along a direction tilted <= tilt_max: per step of dt the accelerations
(a_z, a_h) (a_h along the straight horizontal line to the target) satisfy (g + a_z)^2 + a_h^2 <= f^2 (the thrust
circle, here as an outer polygon of NF tangents -- a relaxation, so the floor stays a lower bound up to the
discretisation) and |a_h| <= (g + a_z) tan(tilt_max). Rest to rest, z over 10 m arriving by T_z and x/y over
14.14 m arriving by T_xy is a linear feasibility problem; bisection on T_xy gives the least x/y arrival for a z
arrival. Usage: python bench/coupled_floor.py [TW ...]   (default 2.01 1.6 1.46 1.35)
Needs scipy (installed with the `rotorpy` and `test` extras).
"""
import sys

import numpy as np
from scipy.optimize import linprog

G, DT, T_END, NF, TILT_DEG = 9.81, 0.04, 6.5, 48, 35.0


def feasible(tw: float, t_z: float, t_xy: float) -> bool:
    n = int(round(T_END / DT))
    f, tt = tw * G, np.tan(np.radians(TILT_DEG))
    th = np.linspace(0.0, 2.0 * np.pi, NF, endpoint=False)
    rows, rhs = [], []
    for k in range(n):
        for a in th:                                  # (g + a_z) cos a + a_h sin a <= f
            r = np.zeros(2 * n)
            r[k], r[n + k] = np.cos(a), np.sin(a)
            rows.append(r)
            rhs.append(f - G * np.cos(a))
        for sg in (1.0, -1.0):                        # +-a_h <= (g + a_z) tan(tilt)
            r = np.zeros(2 * n)
            r[n + k], r[k] = sg, -tt
            rows.append(r)
            rhs.append(G * tt)
    eq, beq = [], []
    for off, m, d in ((0, int(round(t_z / DT)), 10.0), (n, int(round(t_xy / DT)), float(np.hypot(10.0, 10.0)))):
        ks = np.arange(m)
        p = np.zeros(2 * n)
        p[off + ks] = DT * DT * (m - ks - 0.5)          # position at arrival = d
        eq.append(p)
        beq.append(d)
        v = np.zeros(2 * n)
        v[off + ks] = DT                                # velocity at arrival = 0
        eq.append(v)
        beq.append(0.0)
        for k in range(m, n):
            z = np.zeros(2 * n)
            z[off + k] = 1.0                            # at rest after arrival
            eq.append(z)
            beq.append(0.0)
    res = linprog(np.zeros(2 * n), A_ub=np.array(rows), b_ub=np.array(rhs), A_eq=np.array(eq), b_eq=np.array(beq),
                  bounds=[(-G, None)] * n + [(None, None)] * n, method="highs")
    return res.status == 0


def main(tws) -> None:
    for tw in tws:
        cells = []
        for t_z in (2.2, 2.4, 2.6, 2.8):
            lo, hi = 2.0, 6.0
            if not feasible(tw, t_z, hi):
                cells.append(f"z {t_z} s: infeasible")
                continue
            for _ in range(10):
                mid = 0.5 * (lo + hi)
                lo, hi = (lo, mid) if feasible(tw, t_z, mid) else (mid, hi)
            cells.append(f"z {t_z} s: x/y >= {hi:.2f} s")
        print(f"T/W {tw:.2f}: " + " | ".join(cells))


if __name__ == "__main__":
    main([float(a) for a in sys.argv[1:]] or [2.01, 1.6, 1.46, 1.35])
