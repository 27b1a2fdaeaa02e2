"""Where a weak vehicle's z settling goes: the climb acceleration it achieves against the thrust it has.

    python bench/z_authority.py [GAINS] --seed S (--runs I,J,... | --slowest N) [--set '{"FIELD": VALUE}']

Each run i is the vehicle (and wind) of issue 10's Monte Carlo (`quadlink montecarlo --runs 1000 --vary mass=0.3,
inertia=0.3,motor_tau=0.02,omega_max=0.1 --wind 3,1 --seed S`, run i = (seed, i)), flown on the batch engine
(bench/z_trace.py's flight). Over the climb at full collective (0.2 s to the vehicle's peak vertical speed) the
vehicle's mean vertical acceleration a_up is split, from the logged rotor speeds and attitude, into

    a_up = (f_true - g) - undelivered - tilt - drag (+ the vertical gust),

f_true = 4 b w_max^2 / m its own full specific thrust, undelivered = f_true - b sum(min(w_i, w_max)^2) / m (w_i the
mixer's rotor commands: its torque share and a collective below the ceiling; the rotor lag is not in it), tilt = f_delivered (1 - cos(phi) cos(theta)) (the x/y
acceleration and the wind's compensation), drag = the linear drag on its vertical airspeed. Next to it: its own
bang-bang z settling with that a_up and the vertical plan's climb braking (the time a plan re-made from the
authority the vehicle achieves could give it, no better), the same braking at g and climbing with the undelivered
thrust and the tilt's cost back (what each lever is worth), its z settling and the z-alone oracle (bench/z_oracle.py).
--slowest N picks the N runs with the lowest thrust-to-weight ratio.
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

from quadlink.sim.closedloop import LOG_COLUMNS  # noqa: E402

log = logging.getLogger("z_authority")
COL = {c: k for k, c in enumerate(LOG_COLUMNS)}
T_START_S = 0.2          # the climb's window opens after the rotors' and the shaper's first transient [s]


def own_bang_bang_s(a_up, a_down, d=z_oracle.TARGET[2], band=0.02):
    """Band entry [s] of a rest-to-rest bang-bang over d [m] at a_up then a_down [m/s^2] (it passes (1 - band) d
    sqrt(2 band d / a_down) before it stops)."""
    t1 = math.sqrt(2.0 * d * a_down / (a_up * (a_up + a_down)))
    return t1 + a_up * t1 / a_down - math.sqrt(2.0 * band * d / a_down)


def split(res, plan, prm, veh, j):
    """The climb window's decomposition of run j of the flight (dict of m/s^2 and s)."""
    lg = res.log[:, :, j]
    t, vz = lg[:, COL["t"]], lg[:, COL["vz"]]
    k1 = int(np.argmax(vz))
    k0 = int(np.searchsorted(t, T_START_S))
    w = slice(k0, k1 + 1)
    m, b, g = prm["mass_kg"][j], prm["thrust_coeff_N_s2"][j], veh["g"]
    f_true = veh["f_max_m_s2"][j]
    w_ph = np.minimum(lg[w, COL["w1"]:COL["w4"] + 1], prm["omega_max_rad_s"][j])   # the mixer's, clipped by the
    f_del = b * np.sum(w_ph ** 2, axis=1) / m                                       # rotors' own limit
    cc = np.cos(lg[w, COL["phi"]]) * np.cos(lg[w, COL["theta"]])
    wz = np.array([veh["wind"].at(tk)[2][j] for tk in t[w]])
    a_up = (vz[k1] - vz[k0]) / max(t[k1] - t[k0], 1e-9)
    bc = float(plan[k1, 4, j])                         # the vertical plan's climb braking at the peak
    return {"a_up": a_up, "avail": f_true - g, "undelivered": float(np.mean(f_true - f_del)),
            "tilt": float(np.mean(f_del * (1.0 - cc))), "drag": float(np.mean(veh["kd_1_s"][j] * (vz[w] - wz))),
            "brake": bc, "own_bb": own_bang_bang_s(max(a_up, 0.1), bc), "z": res.settling_s["z"][j],
            "bb_brake_g": own_bang_bang_s(max(a_up, 0.1), g), "bb_no_tilt": own_bang_bang_s(
                max(a_up + float(np.mean(f_true - f_del)) + float(np.mean(f_del * (1.0 - cc))), 0.1), bc),
            "xy": max(res.settling_s["x"][j], res.settling_s["y"][j]), "t_peak": t[k1]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    z_trace.selection_args(p)
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stdout)
    gains, idx, sub, oracle = z_trace.select(p, a)
    res, plan, prm = z_trace.fly(gains, a.seed, idx)
    rows = []
    for j, i in enumerate(idx):
        r = split(res, plan, prm, sub, j)
        r.update(run=i, tw=prm["thrust_to_weight"][j], oracle=oracle[j])
        rows.append(r)
        log.info("run %4d T/W %.3f: climb a_up %.2f m/s^2 of %.2f (undelivered %.2f, tilt %.2f, drag %.2f) | own "
                 "bang-bang (a_up, brake %.2f) %.3f s [brake g %.3f, a_up + undelivered + tilt %.3f] | z %.3f s, "
                 "oracle %.3f s | x/y %.3f s", i, r["tw"], r["a_up"], r["avail"], r["undelivered"], r["tilt"],
                 r["drag"], r["brake"], r["own_bb"], r["bb_brake_g"], r["bb_no_tilt"], r["z"], r["oracle"], r["xy"])
    med = {k: float(np.median([r[k] for r in rows])) for k in ("a_up", "avail", "undelivered", "tilt", "drag")}
    gap_bb = np.median([r["z"] - r["own_bb"] for r in rows])
    gap_or = np.median([r["z"] - r["oracle"] for r in rows])
    gain_g = np.median([r["own_bb"] - r["bb_brake_g"] for r in rows])
    gain_t = np.median([r["own_bb"] - r["bb_no_tilt"] for r in rows])
    log.info("median of %d runs: a_up %.2f of %.2f m/s^2 (undelivered %.2f, tilt %.2f, drag %.2f); z - own bang-bang "
             "%+.3f s, z - oracle %+.3f s; own bang-bang braking at g %.3f s sooner, climbing without the undelivered "
             "thrust and the tilt %.3f s sooner", len(rows), med["a_up"], med["avail"], med["undelivered"], med["tilt"],
             med["drag"], gap_bb, gap_or, gain_g, gain_t)
    return 0


if __name__ == "__main__":
    sys.exit(main())
