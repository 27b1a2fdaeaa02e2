"""Where a Monte Carlo vehicle's z settling goes, phase by phase, against the x/y-coupled oracle's own profile.

    python bench/z_phases.py [GAINS] --seed S --runs I,J,... [--set '{"FIELD": VALUE}'] [--windows]

Each run i is the vehicle (and wind) of issue 10's Monte Carlo (`quadlink montecarlo --runs 1000 --vary mass=0.3,
inertia=0.3,motor_tau=0.02,omega_max=0.1 --wind 3,1 --seed S`, run i = (seed, i)), flown on the batch engine
(bench/z_trace.py's flight) and solved by bench/z_oracle.py's JointLP at its least z time (x/y inside its own 1.6 x
limit), whose profile (thrust vector per 0.04 s) is read back. Printed per run:

* the times at which the flown vehicle and the LP pass 1, 2, 5, 8, 9 and 9.8 m;
* the climb (0.2-1.8 s): the LP's vertical specific force less the flown one [m/s^2], split into the tilt (what the
  thrust's horizontal part costs the vertical, flown less LP) and the undelivered thrust (the true full thrust less what
  the mixer's rotor commands, clipped at the rotors' own limit, give; flown less LP; the rotor lag is not in it);
* the flown thrust cut (the first tick after 1.5 s below 0.85 of full thrust) and the state there, beside the LP's;
* the climb loss and the braking loss [s]: from the flown state at the cut, the vehicle's own fastest finish (climbing
  on at its last 0.3 s's acceleration, then rotors off with drag, apex at 1.02 D: the bang-bang bound's construction)
  less the LP's 9.8 m time, and the flown 9.8 m time less that finish;
* with --windows, the mean vertical / horizontal specific force of both per window (0.2-0.5 s apart).
"""
from __future__ import annotations

import argparse
import logging
import math
import sys

import numpy as np

sys.path.insert(0, __file__.rsplit("/", 1)[0])
import z_oracle  # noqa: E402  (bench/ siblings)
import z_trace  # noqa: E402

from quadlink.analysis.bangbang import bounds  # noqa: E402
from quadlink.core.params import load_airframe  # noqa: E402
from quadlink.sim.closedloop import LOG_COLUMNS  # noqa: E402

log = logging.getLogger("z_phases")
COL = {c: k for k, c in enumerate(LOG_COLUMNS)}
HEIGHTS_M = (1.0, 2.0, 5.0, 8.0, 9.0, 9.8)
CLIMB_S = (0.2, 1.8)           # the climb's window [s]
CUT_FRACTION = 0.85            # the thrust cut: delivered specific thrust below this share of full, after 1.5 s
WINDOWS_S = (0.0, 0.2, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5)


def passing(t, z, h):
    """First time [s] the (monotone-hulled) height z [m] reaches h [m] (NaN if never)."""
    hull = np.maximum.accumulate(z)
    return float(np.interp(h, hull, t)) if hull[-1] >= h else math.nan


def own_finish(z0, v0, a_up, kd, g, d=z_oracle.TARGET[2], band=z_oracle.BAND, h=1e-3):
    """From height z0 [m] and climb rate v0 [m/s]: climb on at a_up [m/s^2] for the longest time after which rotors off
    (deceleration g + kd v) stop at most at (1 + band) d; returns (climb time, time from z0 to (1 - band) d) [s]."""
    def coast(z, v):                       # rotors off: apex [m] and the time to pass (1 - band) d [s] (inf if never)
        t, t_pass = 0.0, math.inf
        while v > 0.0:
            v -= h * (g + kd * v)
            z += h * v
            t += h
            if t_pass == math.inf and z >= (1.0 - band) * d:
                t_pass = t
        return z, t_pass
    lo, hi = 0.0, 2.0
    for _ in range(30):                    # bisection on the climb time: the apex grows with it
        mid = 0.5 * (lo + hi)
        apex, _ = coast(z0 + v0 * mid + 0.5 * a_up * mid * mid, v0 + a_up * mid)
        lo, hi = (mid, hi) if apex <= (1.0 + band) * d else (lo, mid)
    z1, v1 = z0 + v0 * lo + 0.5 * a_up * lo * lo, v0 + a_up * lo
    if z1 >= (1.0 - band) * d:             # already in the band while climbing
        return lo, (math.sqrt(v0 * v0 + 2.0 * a_up * ((1.0 - band) * d - z0)) - v0) / a_up if a_up > 0 else 0.0
    return lo, lo + coast(z1, v1)[1]


def phases(res, prm, veh, i, j, lp, t_z):
    """The per-run figures (dict) of the module docstring for run i (column j of the flight)."""
    g = veh["g"]
    f, pos, vel = lp.profile(lp.solve(t_z))
    tk = (np.arange(lp.n) + 0.5) * lp.dt
    tp = np.arange(lp.n + 1) * lp.dt
    lg = res.log[:, :, j]
    t, z, vz = lg[:, COL["t"]], lg[:, COL["z"]], lg[:, COL["vz"]]
    m, b, w_max = prm["mass_kg"][j], prm["thrust_coeff_N_s2"][j], prm["omega_max_rad_s"][j]
    f_del = b * np.sum(np.minimum(lg[:, COL["w1"]:COL["w4"] + 1], w_max) ** 2, axis=1) / m
    cc = np.cos(lg[:, COL["phi"]]) * np.cos(lg[:, COL["theta"]])
    fz, fh = f_del * cc, f_del * np.sqrt(np.maximum(1.0 - cc * cc, 0.0))
    f_full = float(veh["f_max_m_s2"][i])
    lp_norm = np.sqrt(np.sum(f[:3] ** 2, axis=0))
    wf, wl = (t >= CLIMB_S[0]) & (t < CLIMB_S[1]), (tk >= CLIMB_S[0]) & (tk < CLIMB_S[1])
    k_cut = int(np.argmax((t > 1.5) & (f_del < CUT_FRACTION * f_full)))
    last = (t > t[k_cut] - 0.3) & (t < t[k_cut])
    a_up = float(np.polyfit(t[last], vz[last], 1)[0])
    _, t_fin = own_finish(z[k_cut], vz[k_cut], a_up, float(veh["kd_1_s"][i]), g)
    lp98, fl98 = passing(tp, pos[2], 9.8), passing(t, z, 9.8)
    out = {"lp_z": t_z, "flown_z": res.settling_s["z"][j], "lp98": lp98, "fl98": fl98,
           "heights": [(h, passing(t, z, h), passing(tp, pos[2], h)) for h in HEIGHTS_M],
           "d_fz": float(np.mean(f[2][wl]) - np.mean(fz[wf])),
           "d_tilt": float(np.mean(f_del[wf] - fz[wf]) - np.mean(lp_norm[wl] - f[2][wl])),
           "d_undelivered": float(np.mean(f_full - f_del[wf]) - np.mean(f_full - lp_norm[wl])),
           "cut": (t[k_cut], z[k_cut], vz[k_cut], float(np.interp(t[k_cut], tp, pos[2])),
                   float(np.interp(t[k_cut], tp, vel[2]))),
           "finish": t[k_cut] + t_fin, "climb_loss": t[k_cut] + t_fin - lp98, "braking_loss": fl98 - t[k_cut] - t_fin,
           "windows": []}
    for t0, t1 in zip(WINDOWS_S[:-1], WINDOWS_S[1:]):
        ml, mf = (tk >= t0) & (tk < t1), (t >= t0) & (t < t1)
        out["windows"].append((t0, t1, float(np.mean(f[2][ml])) - g, float(np.mean(np.hypot(f[0][ml], f[1][ml]))),
                               float(np.mean(fz[mf])) - g, float(np.mean(fh[mf]))))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    z_trace.selection_args(p)
    p.add_argument("--windows", action="store_true", help="also the specific forces per window")
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stdout)
    gains, idx, sub, oracle = z_trace.select(p, a)
    nb = bounds(load_airframe(None), gains.tilt_max_deg, z_oracle.TARGET)
    xy_lim = z_oracle.LIMIT_RATIO * nb["x"]["settling_time_s"]
    veh = z_oracle.vehicles(a.seed, 1000)
    res, _, prm = z_trace.fly(gains, a.seed, idx)
    for j, i in enumerate(idx):
        lp = z_oracle.JointLP(veh, i, xy_lim, gains.tilt_max_deg)
        lo = float(oracle[j]) if np.isfinite(oracle[j]) else 2.5
        t_z = lp.least_z(lo, lo + 0.6, 7)
        if not math.isfinite(t_z):
            log.info("run %4d: the LP finds no z time in [%.3f, %.3f] s with x/y at its limit", i, lo, lo + 0.6)
            continue
        r = phases(res, prm, veh, i, j, lp, t_z)
        log.info("run %4d T/W %.3f tau %4.1f ms: z flown %.3f s, LP %.3f s (z alone %.3f s); 9.8 m flown %.3f s, LP "
                 "%.3f s", i, prm["thrust_to_weight"][j], 1e3 * prm["motor_tau_s"][j], r["flown_z"], r["lp_z"],
                 oracle[j], r["fl98"], r["lp98"])
        log.info("   heights [m: flown / LP s]: %s", ", ".join(f"{h:g}: {a_:.3f}/{b_:.3f}" for h, a_, b_ in r["heights"]))
        tc, zc, vc, zl, vl = r["cut"]
        log.info("   climb %.1f-%.1f s: vertical force %.2f m/s^2 below the LP's (tilt %.2f, undelivered %.2f); thrust cut "
                 "%.2f s at %.2f m, %.2f m/s (LP %.2f m, %.2f m/s); own finish from there %.3f s: climb loss %+.3f s, "
                 "braking loss %+.3f s", *CLIMB_S, r["d_fz"], r["d_tilt"], r["d_undelivered"], tc, zc, vc, zl, vl,
                 r["finish"], r["climb_loss"], r["braking_loss"])
        if a.windows:
            for t0, t1, lfz, lfh, ffz, ffh in r["windows"]:
                log.info("   %.1f-%.1f s: LP Fz-g %6.2f Fh %5.2f | flown Fz-g %6.2f Fh %5.2f", t0, t1, lfz, lfh, ffz, ffh)
    return 0


if __name__ == "__main__":
    sys.exit(main())
