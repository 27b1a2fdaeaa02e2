"""Robustness Monte Carlo on the batch engine: sampling, the chunk worker, the summary.

Run i of a sweep depends only on (seed, i): its random numbers come from numpy's generator seeded with
[seed, i], in a fixed layout (one uniform per parameter slot whether or not that parameter varies). So a
sweep gives the same per-run result whatever the chunking, the number of workers or the executor
(serial, local processes, Dask), and any run can be re-flown alone from its index.

The controller always believes the *nominal* airframe (that is the point of a robustness study); each
vehicle is a perturbed plant:
  mass=F        mass_kg x U(1-F, 1+F)
  inertia=F     ixx, iyy, izz each x its own U(1-F, 1+F)
  omega_max=F   omega_max_rad_s x U(1-F, 1+F)      (the rotors saturate at the plant's limit)
  motor_tau=S   motor_tau_s + U(0, S) seconds       (first-order rotor-speed lag)
  thrust_gain=F thrust_coeff_N_s2 x U(1-F, 1+F)     (thrust-curve / hover-throttle error: the controller and
                the mixer believe the nominal b, so U1 delivered = (b/b0) U1 asked -- a matched thrust-gain
                error, what a hover throttle wrong by F does on a real vehicle)
  wind MEAN,GUST   mean MEAN m/s from a uniformly random horizontal direction, plus a gust of RMS GUST m/s
                per horizontal axis (GUST/2 vertical): a sum of 4 sines per axis, frequencies log-uniform
                in [0.05, 1] Hz, random phases. Wind acts through the plant's linear drag.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from quadlink.sim.batch import AXES, Stacked, Wind, simulate_batch
from quadlink.core.params import Airframe, Gains, ParamError
from quadlink.control.registry import flown_gains

VARY_KEYS = ("mass", "inertia", "omega_max", "motor_tau", "thrust_gain")
N_GUST = 4
GUST_BAND_HZ = (0.05, 1.0)
DEFAULT_DRAG_N_S_M = 0.15       # used with wind when the airframe has no drag (docs/batch.md)
# fixed layout of the per-run uniforms
_U_MASS, _U_IXX, _U_IYY, _U_IZZ, _U_WMAX, _U_TAU, _U_DIR = range(7)
_U_GUST = 7                                     # then 3 axes x N_GUST x (freq, phase)
_U_THRUST = _U_GUST + 3 * N_GUST * 2           # appended after the gusts: older sweeps keep their numbers
N_UNIFORM = _U_THRUST + 1


@dataclass(frozen=True)
class Scenario:
    airframe: Airframe
    gains: Gains
    vary: tuple = ()                     # ((key, value), ...)
    wind_mean_m_s: float = 0.0
    wind_gust_m_s: float = 0.0
    drag_N_s_m: float | None = None      # None: the airframe's, or DEFAULT_DRAG_N_S_M if wind and it has none
    target: tuple = (10.0, 10.0, 10.0)
    duration_s: float = 15.0
    rate_hz: float = 250.0
    physics_hz: float = 1000.0
    seed: int = 0
    hold_s: float = 1.0
    controller: str = "smc"              # quadlink.control.make_controller name (pid: PX4 defaults, gains unused)

    @property
    def drag(self) -> float:
        if self.drag_N_s_m is not None:
            return float(self.drag_N_s_m)
        if self.airframe.linear_drag_N_s_m > 0 or (self.wind_mean_m_s == 0 and self.wind_gust_m_s == 0):
            return self.airframe.linear_drag_N_s_m
        return DEFAULT_DRAG_N_S_M

    def check(self) -> None:
        """Reject a scenario whose extreme vehicles are invalid, naming the --vary value."""
        v = dict(self.vary)
        for k, val in v.items():
            if k not in VARY_KEYS:
                raise ParamError(f"--vary: unknown parameter {k!r} (choose from {', '.join(VARY_KEYS)})")
            if not (math.isfinite(val) and val >= 0) or (k != "motor_tau" and val >= 1):
                rng = "a number of seconds >= 0" if k == "motor_tau" else "a fraction in [0, 1)"
                raise ParamError(f"--vary {k}={val!r}: must be {rng}")
        af = self.airframe
        fm, fi, fw = v.get("mass", 0.0), v.get("inertia", 0.0), v.get("omega_max", 0.0)
        worst = dict(mass_kg=af.mass_kg * (1 + fm), omega_max_rad_s=af.omega_max_rad_s * (1 - fw),
                     thrust_coeff_N_s2=af.thrust_coeff_N_s2 * (1 - v.get("thrust_gain", 0.0)),
                     ixx_kg_m2=af.ixx_kg_m2 * (1 - fi), motor_tau_s=af.motor_tau_s + v.get("motor_tau", 0.0),
                     linear_drag_N_s_m=self.drag)
        try:
            dataclasses.replace(af, **worst)
        except ParamError as e:
            keys = ", ".join(f"{k}={val}" for k, val in self.vary) or "(none)"
            raise ParamError(f"--vary {keys}: the extreme vehicle is invalid: {e}") from None


def uniforms(seed: int, start: int, stop: int) -> np.ndarray:
    """(stop - start, N_UNIFORM) uniforms; row j belongs to run start + j and depends only on (seed, run)."""
    return np.stack([np.random.default_rng([int(seed), int(i)]).random(N_UNIFORM) for i in range(start, stop)])


def sample(sc: Scenario, start: int, stop: int):
    """The perturbed plants and the wind of runs [start, stop): (Stacked airframes, Wind, params dict)."""
    u = uniforms(sc.seed, start, stop)
    n = stop - start
    v = dict(sc.vary)
    af = sc.airframe

    def scale(key, col):
        f = v.get(key, 0.0)
        return 1.0 + f * (2.0 * u[:, col] - 1.0)
    cols = dict(mass_kg=af.mass_kg * scale("mass", _U_MASS),
                ixx_kg_m2=af.ixx_kg_m2 * scale("inertia", _U_IXX),
                iyy_kg_m2=af.iyy_kg_m2 * scale("inertia", _U_IYY),
                izz_kg_m2=af.izz_kg_m2 * scale("inertia", _U_IZZ),
                omega_max_rad_s=af.omega_max_rad_s * scale("omega_max", _U_WMAX),
                motor_tau_s=af.motor_tau_s + v.get("motor_tau", 0.0) * u[:, _U_TAU],
                thrust_coeff_N_s2=af.thrust_coeff_N_s2 * scale("thrust_gain", _U_THRUST),
                linear_drag_N_s_m=np.full(n, sc.drag))
    plant = Stacked.broadcast(af, n, **cols)
    direction = 2.0 * math.pi * u[:, _U_DIR]
    mean = np.stack([sc.wind_mean_m_s * np.cos(direction), sc.wind_mean_m_s * np.sin(direction), np.zeros(n)])
    wind = None
    if sc.wind_mean_m_s > 0 or sc.wind_gust_m_s > 0:
        g = u[:, _U_GUST:_U_THRUST].reshape(n, 3, N_GUST, 2).transpose(1, 2, 3, 0)      # (3, K, 2, n)
        lo, hi = GUST_BAND_HZ
        freq = lo * (hi / lo) ** g[:, :, 0, :]
        phase = 2.0 * math.pi * g[:, :, 1, :]
        rms = np.array([1.0, 1.0, 0.5])[:, None, None] * sc.wind_gust_m_s
        amp = np.broadcast_to(rms * math.sqrt(2.0 / N_GUST), freq.shape)
        wind = Wind(mean, amp, freq, phase)
    params = {k: np.asarray(c, dtype=float) for k, c in cols.items() if k != "linear_drag_N_s_m"}
    params["wind_x_m_s"], params["wind_y_m_s"] = mean[0], mean[1]
    params["thrust_to_weight"] = 4 * cols["thrust_coeff_N_s2"] * cols["omega_max_rad_s"] ** 2 / (
        cols["mass_kg"] * af.gravity_m_s2)
    return plant, wind, params


def run_chunk(item) -> dict:
    """Worker: simulate runs [start, stop) of a scenario as one batch; returns flat per-run arrays."""
    sc, start, stop = item
    plant, wind, params = sample(sc, start, stop)
    res = simulate_batch(plant, flown_gains(sc.controller, sc.gains), sc.target, sc.duration_s,
                         model=sc.airframe, rate_hz=sc.rate_hz, physics_hz=sc.physics_hz, wind=wind, hold_s=sc.hold_s,
                         controller=sc.controller)
    out = {"index": np.arange(start, stop)}
    out.update(params)
    for a in AXES:
        out[f"{a}_rise_time_s"] = res.rise_s[a]
        out[f"{a}_overshoot_pct"] = res.overshoot_pct[a]
        out[f"{a}_settling_time_s"] = res.settling_s[a]
    out["converged"] = res.converged
    out["diverged"] = res.diverged
    out["final_error_m"] = np.linalg.norm(res.final_error_m, axis=1)
    out["max_tilt_deg"] = res.max_tilt_deg
    for k, name in enumerate(SLIDING):
        out[f"flips_{name}"] = res.sign_flips_per_s[:, k]
    for k in range(4):
        out[f"rms_dU{k + 1}_dt"] = res.dudt_rms[:, k]
    out["_wall_s"] = np.array([res.wall_s])
    out["_vehicle_steps"] = np.array([res.vehicle_steps])
    return out


SLIDING = ("s2_roll", "s4_pitch", "s6_yaw", "s8_z", "s_x", "s_y")
PARAM_KEYS = ("mass_kg", "ixx_kg_m2", "iyy_kg_m2", "izz_kg_m2", "omega_max_rad_s", "motor_tau_s",
              "thrust_coeff_N_s2", "thrust_to_weight", "wind_x_m_s", "wind_y_m_s")


def chunks(runs: int, workers: int, max_chunk: int = 4096, min_chunk: int = 1024) -> list:
    """Split runs into (start, stop) chunks: big enough for the array path to be efficient (the per-tick
    Python overhead is amortised over the chunk's vehicles), at least one per worker, and several per worker
    for large sweeps (progress, load balance)."""
    per_worker = math.ceil(runs / max(workers, 1))
    size = min(max_chunk, per_worker, max(min_chunk, math.ceil(per_worker / 4)))
    size = max(size, 1)
    return [(s, min(s + size, runs)) for s in range(0, runs, size)]


def merge(parts: list) -> dict:
    """Concatenate chunk results (any order) into per-run arrays sorted by run index."""
    keys = [k for k in parts[0] if not k.startswith("_")]
    cat = {k: np.concatenate([p[k] for p in parts]) for k in keys}
    order = np.argsort(cat["index"], kind="stable")
    out = {k: v[order] for k, v in cat.items()}
    out["_wall_s"] = float(sum(p["_wall_s"][0] for p in parts))
    out["_vehicle_steps"] = int(sum(p["_vehicle_steps"][0] for p in parts))
    return out


@dataclass
class Stats:
    values: np.ndarray
    extra: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        v = self.values[np.isfinite(self.values)]
        d = {"n": int(v.size), "missing": int(self.values.size - v.size)}
        if v.size:
            p = np.percentile(v, [5, 50, 95])
            d.update(mean=float(v.mean()), std=float(v.std()), min=float(v.min()), p5=float(p[0]),
                     p50=float(p[1]), p95=float(p[2]), max=float(v.max()))
        return d


def _run_record(r: dict, i: int) -> dict:
    rec = {"run": int(r["index"][i]), "converged": bool(r["converged"][i]), "diverged": bool(r["diverged"][i])}
    rec["params"] = {k: float(r[k][i]) for k in PARAM_KEYS}
    rec["metrics"] = {a: {m: (None if not math.isfinite(r[f"{a}_{m}"][i]) else float(r[f"{a}_{m}"][i]))
                          for m in ("rise_time_s", "overshoot_pct", "settling_time_s")} for a in AXES}
    rec["final_error_m"] = float(r["final_error_m"][i])
    return rec


def summarize(r: dict, worst: int = 5) -> dict:
    n = r["index"].size
    out = {"runs": int(n), "converged": int(r["converged"].sum()),
           "convergence_rate": float(r["converged"].mean()) if n else 0.0,
           "diverged": int(r["diverged"].sum())}
    for a in AXES:
        out[a] = {m: Stats(r[f"{a}_{m}"]).as_dict() for m in ("rise_time_s", "overshoot_pct", "settling_time_s")}
    out["chattering"] = {"sign_flips_per_s": {s: Stats(r[f"flips_{s}"]).as_dict() for s in SLIDING},
                         "rms_dU_dt": {f"U{k}": Stats(r[f"rms_dU{k}_dt"]).as_dict() for k in range(1, 5)}}
    out["max_tilt_deg"] = Stats(r["max_tilt_deg"]).as_dict()
    out["params"] = {k: Stats(r[k]).as_dict() for k in PARAM_KEYS}
    worst_cases = {}
    for a in AXES:
        s = np.where(np.isfinite(r[f"{a}_settling_time_s"]), r[f"{a}_settling_time_s"], np.inf)
        idx = np.argsort(-s, kind="stable")[:worst]
        worst_cases[f"{a}_settling"] = [_run_record(r, int(i)) for i in idx]
        o = np.nan_to_num(r[f"{a}_overshoot_pct"], nan=np.inf)
        idx = np.argsort(-o, kind="stable")[:worst]
        worst_cases[f"{a}_overshoot"] = [_run_record(r, int(i)) for i in idx]
    out["worst_cases"] = worst_cases
    bad = np.flatnonzero(~r["converged"])
    out["not_converged"] = [_run_record(r, int(i)) for i in bad[:20]]
    out["not_converged_runs"] = [int(r["index"][i]) for i in bad[:1000]]
    return out


def histograms(r: dict, path, title: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    metrics = (("rise_time_s", "rise 10-90 % [s]"), ("overshoot_pct", "overshoot [%]"),
               ("settling_time_s", "settling 2 % [s]"))
    fig, axs = plt.subplots(3, 3, figsize=(11, 8))
    for i, a in enumerate(AXES):
        for j, (m, label) in enumerate(metrics):
            ax = axs[i][j]
            v = r[f"{a}_{m}"]
            f = v[np.isfinite(v)]
            if f.size:
                ax.hist(f, bins=40, color="C%d" % i)
            miss = v.size - f.size
            ax.set_title(f"{a.upper()}: {label}" + (f"  ({miss} never)" if miss else ""), fontsize=9)
            ax.tick_params(labelsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
