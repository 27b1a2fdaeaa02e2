"""Issue 10's z settling oracle: the fastest z settling each Monte Carlo vehicle could physically reach.

For every vehicle of `quadlink montecarlo --vary mass=0.3,inertia=0.3,motor_tau=0.02,omega_max=0.1 --wind 3,1`
(the same plants and wind as quadlink.studies.montecarlo.sample, run i = (seed, i)) and the [10, 10, 10] step,
two lower bounds on the 2 % z settling that *any* controller could give, against the goal 1.6 x the nominal
bang-bang bound (docs/control.md 8):

* **z alone** (1-D, exact integration at 1 ms): the vehicle's true thrust 4 b w_max^2 (its own w_max, not the
  model's), its first-order rotor-speed lag (w' = (w_cmd - w)/tau, thrust b w^2, from hover), the linear drag
  -c (v_z - w_z(t)) with the run's own vertical gust, rest at t = 0. Full rotors up, then rotors off; the switch
  is placed (bisection) so that the climb comes to rest at 1.02 D, and the settling is when it passes 0.98 D --
  the construction of the bang-bang bound (bangbang.axis_bound), so with tau = 0 and c = 0 it is that bound
  (checked below). x/y is ignored (it waits; the wind blows the vehicle away): the loosest bound of all.
* **with x/y** (`--joint`, a linear program per vehicle, HiGHS): thrust vector F (specific force) per step of dt,
  |F| <= T_k/m as an outer polygon of the sphere (a relaxation), the tilt cone |F_h| <= F_z tan(tilt_max) as an
  outer polygon, the rotor lag as T_{k+1} <= T_max - (T_max - T_k) e^{-dt/tau} from T_0 = m g (valid for a speed
  lag: dT/dt = 2 b w (w_cmd - w)/tau <= (T_max - T)/tau; the thrust's fall is left free -- both relaxations), the
  same drag and the run's 3-D wind (held per step), exact zero-order-hold discretisation. Feasible means: x, y
  inside their 2 % bands from 1.6 x their nominal bound on, z inside its band from the z time asked, every axis
  at rest at the horizon's end. Bisection on the z time gives the least z settling compatible with x/y meeting
  *its* limit (only for the --joint-worst vehicles with the slowest z-alone time; the rest are far inside).

Both are lower bounds (relaxations: instant attitude, free thrust cut, a polygon outside the circle, no
estimation error); a vehicle above the goal on either cannot meet it whatever the controller.
Usage: python bench/z_oracle.py [--seeds 42,1,...] [--runs 1000] [--joint 0|N] [--json FILE]
"""
from __future__ import annotations

import argparse
import json
import logging
import math
import sys

import numpy as np

from quadlink.analysis.bangbang import axis_bound, bounds
from quadlink.core.params import load_airframe, load_gains
from quadlink.studies.montecarlo import Scenario, sample

log = logging.getLogger("z_oracle")
VARY = (("mass", 0.3), ("inertia", 0.3), ("motor_tau", 0.02), ("omega_max", 0.1))
TARGET = (10.0, 10.0, 10.0)
LIMIT_RATIO = 1.6
BAND = 0.02


def scenario(seed: int, wind=(3.0, 1.0)) -> Scenario:
    return Scenario(airframe=load_airframe(None), gains=load_gains(None), vary=VARY, wind_mean_m_s=wind[0],
                    wind_gust_m_s=wind[1], target=TARGET, seed=seed)


def vehicles(seed: int, runs: int) -> dict:
    """The runs' plants as arrays: mass, f_max (true specific thrust), tau, drag/mass, T/W, and the Wind."""
    sc = scenario(seed)
    plant, wind, params = sample(sc, 0, runs)
    m = np.asarray(params["mass_kg"])
    t_max = 4.0 * np.asarray(params["thrust_coeff_N_s2"]) * np.asarray(params["omega_max_rad_s"]) ** 2
    return {"mass_kg": m, "f_max_m_s2": t_max / m, "tau_s": np.asarray(params["motor_tau_s"]),
            "kd_1_s": np.full(runs, sc.drag) / m, "tw": np.asarray(params["thrust_to_weight"]), "wind": wind,
            "g": sc.airframe.gravity_m_s2}


def _climb(t_switch, f_max, tau, kd, g, wz_of_t, h=1e-3, t_end=6.0, d=10.0):
    """Integrate full-rotors-then-off climbs (vectorised); returns (apex height, time passing (1 - BAND) d)."""
    n = f_max.size
    z, v = np.zeros(n), np.zeros(n)
    w = np.full(n, math.sqrt(g / f_max[0])) if n == 0 else np.sqrt(g / f_max)   # rotor speed / w_max, at hover
    alpha = np.where(tau > 0, 1.0 - np.exp(-h / np.maximum(tau, 1e-12)), 1.0)
    t_pass = np.full(n, np.nan)
    apex = np.full(n, np.nan)
    t = 0.0
    for _ in range(int(t_end / h)):
        cmd = (t < t_switch).astype(float)
        w = w + alpha * (cmd - w)
        a = f_max * w * w - g - kd * (v - wz_of_t(t))
        v_new = v + h * a
        z_new = z + h * 0.5 * (v + v_new)
        crossed = np.isnan(t_pass) & (z_new >= (1.0 - BAND) * d)
        t_pass[crossed] = t + h * ((1.0 - BAND) * d - z[crossed]) / np.maximum(z_new[crossed] - z[crossed], 1e-12)
        top = np.isnan(apex) & (t >= t_switch) & (v_new <= 0.0)
        apex[top] = z_new[top]
        z, v, t = z_new, v_new, t + h
        if not np.isnan(apex).any():
            break
    apex[np.isnan(apex)] = z[np.isnan(apex)]
    return apex, t_pass


def z_alone(veh: dict, d: float = 10.0, iters: int = 26) -> np.ndarray:
    """Least z settling [s] per vehicle, the 1-D oracle of the module docstring."""
    f_max, tau, kd, g = veh["f_max_m_s2"], veh["tau_s"], veh["kd_1_s"], veh["g"]
    wind = veh["wind"]
    lo, hi = np.zeros(f_max.size), np.full(f_max.size, 5.0)

    def wz(t):
        return wind.at(t)[2] if wind is not None else 0.0
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        apex, _ = _climb(mid, f_max, tau, kd, g, wz, d=d)
        over = apex > (1.0 + BAND) * d
        hi, lo = np.where(over, mid, hi), np.where(over, lo, mid)
    _, t_pass = _climb(lo, f_max, tau, kd, g, wz, d=d)
    return t_pass


def _zoh(kd: float, dt: float, n: int):
    """Position/velocity response matrices of v' = u - kd v, piecewise-constant u (exact)."""
    e = math.exp(-kd * dt)
    b_v = (1.0 - e) / kd if kd > 0 else dt                         # v after one step of unit u from rest
    b_p = (dt - b_v) / kd if kd > 0 else 0.5 * dt * dt            # p after that step
    c_p = b_v                                                        # p gained per unit v over one step
    gv, gp = np.zeros(n + 1), np.zeros(n + 1)                       # response at step k of a pulse at step 0
    v, p = 0.0, 0.0
    for k in range(1, n + 1):
        if k == 1:
            v, p = b_v, b_p
        else:
            p, v = p + c_p * v, v * e
        gv[k], gp[k] = v, p
    P, V = np.zeros((n + 1, n)), np.zeros((n + 1, n))
    for j in range(n):
        P[j + 1:, j] = gp[1:n + 1 - j]
        V[j + 1:, j] = gv[1:n + 1 - j]
    return P, V


def _cap_dirs(cap_deg: float, step_deg: float = 4.0) -> np.ndarray:
    """Unit vectors on the sphere cap within cap_deg of up, ~step_deg apart (tangent planes of |F| <= T)."""
    dirs = [(0.0, 0.0, 1.0)]
    for pol in np.radians(np.arange(step_deg, cap_deg + 1e-9, step_deg)):
        n_az = max(8, int(math.ceil(360.0 * math.sin(pol) / step_deg)))
        for az in np.linspace(0.0, 2.0 * math.pi, n_az, endpoint=False):
            dirs.append((math.sin(pol) * math.cos(az), math.sin(pol) * math.sin(az), math.cos(pol)))
    return np.array(dirs)


class JointLP:
    """The --joint linear program of the module docstring for one vehicle (built once, solved per z time)."""

    def __init__(self, veh: dict, i: int, t_xy_s: float, tilt_deg: float, dt: float = 0.04, tail_s: float = 0.5,
                 step_deg: float = 6.0):
        from scipy import sparse
        self.sparse = sparse
        self.dt, self.t_xy = dt, t_xy_s
        self.n = n = int(math.ceil((t_xy_s + tail_s) / dt))
        g, kd = veh["g"], float(veh["kd_1_s"][i])
        f_max, tau = float(veh["f_max_m_s2"][i]), float(veh["tau_s"][i])
        self.P, self.V = _zoh(kd, dt, n)
        tk = (np.arange(n) + 0.5) * dt
        wind = veh["wind"]
        w = np.array([np.asarray(wind.at(t))[:, i] if np.ndim(wind.at(t)[0]) else np.asarray(wind.at(t))
                      for t in tk]).T if wind is not None else np.zeros((3, n))
        self.u0 = kd * w                                              # wind drag as a known input per axis
        self.u0[2] -= g
        rows, cols, vals, rhs = [], [], [], []
        r = 0
        dirs = _cap_dirs(tilt_deg + step_deg, step_deg)
        tt = math.tan(math.radians(tilt_deg))
        for k in range(n):                        # variables: Fx (0..n-1), Fy (n..), Fz (2n..), T (3n..) per step
            for d in dirs:                        # d . F_k - T_k <= 0
                rows += [r] * 4
                cols += [k, n + k, 2 * n + k, 3 * n + k]
                vals += [d[0], d[1], d[2], -1.0]
                rhs.append(0.0)
                r += 1
            for az in np.linspace(0.0, 2.0 * math.pi, 48, endpoint=False):   # tilt cone, outer polygon
                rows += [r] * 3
                cols += [k, n + k, 2 * n + k]
                vals += [math.cos(az), math.sin(az), -tt]
                rhs.append(0.0)
                r += 1
        lag = math.exp(-dt / tau) if tau > 0 else 0.0
        for k in range(n):                        # T_k - lag T_{k-1} <= f_max (1 - lag),  T_0 = g
            rows.append(r)
            cols.append(3 * n + k)
            vals.append(1.0)
            if k > 0:
                rows.append(r)
                cols.append(3 * n + k - 1)
                vals.append(-lag)
                rhs.append(f_max * (1.0 - lag))
            else:
                rhs.append(f_max * (1.0 - lag) + lag * g)
            r += 1
        self.A_static = sparse.csr_matrix((vals, (rows, cols)), shape=(r, 4 * n))
        self.b_static = np.array(rhs)
        self.bounds = [(None, None)] * (2 * n) + [(0.0, None)] * n + [(0.0, f_max)] * n

    def feasible(self, t_z_s: float, target=TARGET) -> bool:
        return self.solve(t_z_s, target).status == 0

    def profile(self, res):
        """A feasible solve()'s profile: (F (4, n) = Fx, Fy, Fz [m/s^2] and the thrust bound T per step of dt, positions
        (3, n + 1) [m] and velocities (3, n + 1) [m/s] at t = k dt, the wind's drag and gravity included)."""
        n = self.n
        f = np.asarray(res.x).reshape(4, n)
        pos = np.array([self.P @ (f[ax] + self.u0[ax]) for ax in range(3)])
        vel = np.array([self.V @ (f[ax] + self.u0[ax]) for ax in range(3)])
        return f, pos, vel

    def solve(self, t_z_s: float, target=TARGET):
        """The linear program for z settled from t_z_s on (scipy's OptimizeResult; status 0 = feasible, x = the
        variables Fx, Fy, Fz, T per step: profile() reads them)."""
        from scipy.optimize import linprog
        n, P, V = self.n, self.P, self.V
        blocks, rhs = [self.A_static], [self.b_static]
        eq, beq = [], []
        for ax, t_lim in ((0, self.t_xy), (1, self.t_xy), (2, t_z_s)):
            k0 = int(math.ceil(t_lim / self.dt - 1e-9))
            free_p, free_v = P @ self.u0[ax], V @ self.u0[ax]
            for k in range(max(k0, 1), n + 1):
                row = np.zeros(4 * n)
                row[ax * n:(ax + 1) * n] = P[k]
                blocks += [self.sparse.csr_matrix(row), self.sparse.csr_matrix(-row)]
                d = float(target[ax])
                rhs += [np.array([(1 + BAND) * d - free_p[k]]), np.array([-(1 - BAND) * d + free_p[k]])]
            row = np.zeros(4 * n)
            row[ax * n:(ax + 1) * n] = V[n]
            eq.append(row)
            beq.append(-free_v[n])
        return linprog(np.zeros(4 * n), A_ub=self.sparse.vstack(blocks).tocsr(), b_ub=np.concatenate(rhs),
                       A_eq=np.array(eq), b_eq=np.array(beq), bounds=self.bounds, method="highs")

    def least_z(self, lo: float, hi: float, iters: int = 6) -> float:
        """Least z settling [s] in [lo, hi] with x/y at its limit; inf if not even hi is feasible."""
        if not self.feasible(hi):
            return math.inf
        for _ in range(iters):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if self.feasible(mid) else (mid, hi)
        return hi


def check_against_bound() -> float:
    """The 1-D oracle with tau = 0, drag 0 is the bang-bang bound (returns |difference| [s])."""
    af = load_airframe(None)
    f = af.thrust_max_N / af.mass_kg
    veh = {"f_max_m_s2": np.array([f, 1.45 * af.gravity_m_s2]), "tau_s": np.zeros(2), "kd_1_s": np.zeros(2),
           "g": af.gravity_m_s2, "wind": None}
    got = z_alone(veh)
    want = [axis_bound(10.0, ff - af.gravity_m_s2, af.gravity_m_s2)["settling_time_s"] for ff in veh["f_max_m_s2"]]
    return float(np.max(np.abs(got - np.array(want))))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", default="42,1,5,7,99,123,2027,31337,8,555")
    p.add_argument("--runs", type=int, default=1000)
    p.add_argument("--joint", type=int, default=0, metavar="N",
                   help="also the x/y-coupled LP for the N vehicles with the slowest z-alone oracle (0 = off)")
    p.add_argument("--dt", type=float, default=0.04, help="LP step [s]")
    p.add_argument("--step-deg", type=float, default=6.0, help="LP: spacing of the thrust sphere's tangent planes")
    p.add_argument("--iters", type=int, default=4, help="LP: bisection steps on the z time over 0.4 s")
    p.add_argument("--json", default=None, help="write per-vehicle results here")
    a = p.parse_args(argv)
    try:
        seeds = [int(s) for s in a.seeds.split(",")]
    except ValueError as e:
        p.error(f"--seeds: {e}")
    if not (0 < a.runs <= 100000 and 0 <= a.joint <= a.runs and 0.005 <= a.dt <= 0.2 and 1.0 <= a.step_deg <= 15.0):
        p.error("need 0 < --runs <= 100000, 0 <= --joint <= --runs, 0.005 <= --dt <= 0.2, 1 <= --step-deg <= 15")
    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stdout)
    af, gains = load_airframe(None), load_gains(None)
    nb = bounds(af, gains.tilt_max_deg, TARGET)
    z_lim, xy_lim = LIMIT_RATIO * nb["z"]["settling_time_s"], LIMIT_RATIO * nb["x"]["settling_time_s"]
    log.info("nominal bound z %.3f s, x/y %.3f s -> limits z %.3f s, x/y %.3f s (tilt_max %.0f deg); "
             "1-D check vs bang-bang: %.1e s", nb["z"]["settling_time_s"], nb["x"]["settling_time_s"], z_lim,
             xy_lim, gains.tilt_max_deg, check_against_bound())
    out = {}

    for seed in seeds:
        veh = vehicles(seed, a.runs)
        t1 = z_alone(veh)
        p95 = float(np.percentile(t1, 95))
        fail = int(np.sum(~(t1 <= z_lim)))
        row = {"z_alone_p95_ratio": p95 / nb["z"]["settling_time_s"], "z_alone_cannot": fail,
               "tw_below_1p45": int(np.sum(veh["tw"] < 1.45))}
        msg = (f"seed {seed}: z alone: {fail} of {a.runs} cannot meet {z_lim:.3f} s ({100.0 * fail / a.runs:.1f} %), "
               f"oracle p95 {p95:.3f} s = {row['z_alone_p95_ratio']:.3f}x; T/W < 1.45: {row['tw_below_1p45']}")
        per = {"run": list(range(a.runs)), "tw": veh["tw"].tolist(), "z_alone_s": t1.tolist()}
        if a.joint > 0:
            order = np.argsort(-np.nan_to_num(t1, nan=9.0))[:a.joint]
            tj = t1.copy()
            for i in order:
                lp = JointLP(veh, int(i), xy_lim, gains.tilt_max_deg, dt=a.dt, step_deg=a.step_deg)
                lo = float(t1[i]) if np.isfinite(t1[i]) else 2.5
                tj[i] = lp.least_z(lo, lo + 0.4, a.iters)
                if not math.isfinite(tj[i]):
                    tj[i] = lp.least_z(lo + 0.5, 4.5, 5)
            failj = int(np.sum(~(tj <= z_lim)))
            p95j = float(np.percentile(np.where(np.isfinite(tj), tj, 99.0), 95))
            row.update(joint_cannot=failj, joint_p95_ratio=p95j / nb["z"]["settling_time_s"],
                       xy_infeasible=int(np.sum(~np.isfinite(tj))))
            per["joint_z_s"] = [float(v) if math.isfinite(v) else None for v in tj]
            msg += (f" | with x/y at its limit ({a.joint} slowest re-solved): {failj} cannot "
                    f"({100.0 * failj / a.runs:.1f} %), oracle p95 {p95j:.3f} s = {row['joint_p95_ratio']:.3f}x, "
                    f"x/y infeasible {row['xy_infeasible']}")
        log.info(msg)
        out[seed] = {"summary": row, "runs": per}
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"z_limit_s": z_lim, "xy_limit_s": xy_lim, "seeds": out}, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
