"""The paper's Fig. 3 (positions) and Fig. 4 (Euler angles), plus U1..U4 and rotor speeds, as PNG files.

Plain arrays in, so the same functions serve the offline loop (quadlink simulate) and flown telemetry
(quadlink fly): pass paper-frame quantities (world z up, Euler (phi, theta, psi) in radians) -- convert
MAVLink NED telemetry with quadlink.core.frames first.

    plot_positions(path, t, positions, target=(10, 10, 10), reference=ref_xyz)
    plot_euler(path, t, eulers, reference=att_ref)
    plot_controls(path, t, U, w, omega_max=320.0)
    plot_path(path, t, pos_ned, ref_ned)                      # top view, altitude and tracking error (NED)
    write_figures(out_dir, t, positions, eulers, U, w, ...)   # all three, returns the paths
"""
from __future__ import annotations

import math
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")            # files only, never a window (also on headless CI)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

_AXES = ("x", "y", "z")
_AXIS_LABELS = ("x (North)", "y (West)", "z (up)")      # the paper frame (quadlink.core.frames)
_EULER = ("roll $\\phi$", "pitch $\\theta$", "yaw $\\psi$")
_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red")


def _arr(a, cols, name):
    a = np.asarray(a, dtype=float)
    if a.ndim != 2 or a.shape[1] != cols:
        raise ValueError(f"{name} must be an array of shape (n, {cols}), got {a.shape}")
    return a


def _time(t, n, name):
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size != n:
        raise ValueError(f"t must be a 1-D array of the same length as {name} ({n}), got {t.shape}")
    return t


def _save(fig, path):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_positions(path, t, positions, target=None, reference=None, title=None, events=()):
    """Fig. 3: x, y, z [m] against time, with the target (dashed) and the shaped reference (dotted); with a
    reference, a fourth panel shows the tracking error (response - reference) per axis, which the position
    panels cannot show when the response lies on the reference."""
    p = _arr(positions, 3, "positions")
    t = _time(t, len(p), "positions")
    ref = _arr(reference, 3, "reference") if reference is not None else None
    fig, axs = plt.subplots(4 if ref is not None else 3, 1, sharex=True, figsize=(8, 9 if ref is not None else 7))
    if ref is not None:
        ax = axs[3]
        for i in range(3):
            ax.plot(t, (p[:, i] - ref[:, i]) * 100.0, color=_COLORS[i], lw=0.9, label=f"{_AXES[i]} - reference")
        ax.axhline(0.0, color="gray", lw=0.8)
        ax.set_ylabel("tracking error [cm]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8, ncol=3)
    for i, ax in enumerate(axs[:3]):
        ax.plot(t, p[:, i], color=_COLORS[i], label=_AXES[i])
        if ref is not None:
            ax.plot(t, ref[:, i], ":", color="k", lw=1, label=f"{_AXES[i]} reference (shaped)")
        if target is not None:
            ax.axhline(float(target[i]), ls="--", color="gray", lw=1, label=f"{_AXES[i]}$_d$")
        for te, label in events:
            ax.axvline(te, color="red", lw=0.8)
            if i == 0:
                ax.annotate(label, (te, 1.0), xycoords=("data", "axes fraction"), color="red",
                            fontsize=8, ha="left", va="top")
        ax.set_ylabel(f"{_AXIS_LABELS[i]} [m]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    axs[-1].set_xlabel("t [s]")
    fig.suptitle(title or "Positions (paper Fig. 3)")
    fig.tight_layout()
    return _save(fig, path)


def plot_euler(path, t, eulers, reference=None, title=None, degrees=True):
    """Fig. 4: roll, pitch, yaw against time (eulers in radians; plotted in degrees by default)."""
    e = _arr(eulers, 3, "eulers")
    t = _time(t, len(e), "eulers")
    ref = _arr(reference, 3, "reference") if reference is not None else None
    k, unit = (180.0 / math.pi, "deg") if degrees else (1.0, "rad")
    fig, axs = plt.subplots(3, 1, sharex=True, figsize=(8, 7))
    for i, ax in enumerate(axs):
        ax.plot(t, k * e[:, i], color=_COLORS[i], label=_EULER[i])
        if ref is not None:
            ax.plot(t, k * ref[:, i], ":", color="k", lw=1, label="reference (filtered)")
        ax.set_ylabel(f"{_EULER[i]} [{unit}]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axs[-1].set_xlabel("t [s]")
    fig.suptitle(title or "Euler angles (paper Fig. 4)")
    fig.tight_layout()
    return _save(fig, path)


def moving_average(t, y, window_s: float):
    """Centred moving average of y over window_s seconds of t (samples assumed evenly spaced)."""
    y = np.asarray(y, dtype=float)
    if y.size < 3:
        return y
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    n = int(round(window_s / dt)) if dt > 0 else 1
    if n < 2:
        return y
    k = np.ones(min(n, y.size))
    # the window shrinks at both ends (mean of the samples it covers), so the ends are not pulled to one value
    return np.convolve(y, k, mode="same") / np.convolve(np.ones_like(y), k, mode="same")


AVERAGE_WINDOW_S = 0.1      # the controls' moving average: a chattering switch shows as a band, its mean as a line


def plot_controls(path, t, U, w=None, omega_max=None, title=None):
    """U1 [N], U2..U4 [N m] and, if given, the rotor speeds w1..w4 [rad/s] (with the limit omega_max). The raw
    signals are drawn faint, their AVERAGE_WINDOW_S moving average on top: a sign-switching law's chattering
    would otherwise hide the signal as a solid band."""
    U = _arr(U, 4, "U")
    t = _time(t, len(U), "U")
    wv = _arr(w, 4, "w") if w is not None else None
    n = 5 if wv is not None else 4
    fig, axs = plt.subplots(n, 1, sharex=True, figsize=(8, 1.8 * n + 1))
    labels = ("U1 thrust [N]", "U2 roll torque [N m]", "U3 pitch torque [N m]", "U4 yaw torque [N m]")
    for i in range(4):
        axs[i].plot(t, U[:, i], color=_COLORS[i], lw=0.5, alpha=0.35, label="raw")
        axs[i].plot(t, moving_average(t, U[:, i], AVERAGE_WINDOW_S), color="k", lw=0.9,
                    label=f"{AVERAGE_WINDOW_S * 1e3:.0f} ms average")
        axs[i].set_ylabel(labels[i], fontsize=8)
        if i == 0:
            axs[i].legend(loc="upper right", fontsize=7, ncol=2)
        axs[i].grid(True, alpha=0.3)
    if wv is not None:
        ax = axs[4]
        for i in range(4):
            ax.plot(t, wv[:, i], lw=0.4, alpha=0.25, color=_COLORS[i])
            ax.plot(t, moving_average(t, wv[:, i], AVERAGE_WINDOW_S), lw=0.9, color=_COLORS[i],
                    label=f"$\\omega_{i + 1}$ ({AVERAGE_WINDOW_S * 1e3:.0f} ms average)")
        if omega_max is not None:
            ax.axhline(float(omega_max), ls="--", color="gray", lw=1, label="$\\omega_{max}$")
        ax.set_ylabel("rotor speed [rad/s]", fontsize=8)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=7, ncol=5)
    axs[-1].set_xlabel("t [s]")
    fig.suptitle(title or "Control inputs U1..U4 (eqs 19-20) and rotor speeds")
    fig.tight_layout()
    return _save(fig, path)


def plot_path(path, t, pos_ned, ref_ned, title=None):
    """A flown path against its reference, NED metres relative to the start: top view (east right, north up),
    altitude (up = -down) against time, and the 3-D tracking error |p - ref| against time."""
    p = _arr(pos_ned, 3, "pos_ned")
    t = _time(t, len(p), "pos_ned")
    r = _arr(ref_ned, 3, "ref_ned")
    fig = plt.figure(figsize=(10, 7))
    top = fig.add_subplot(1, 2, 1)
    top.plot(r[:, 1], r[:, 0], ":", color="k", lw=1.2, label="reference")
    top.plot(p[:, 1], p[:, 0], color=_COLORS[0], lw=1.0, label="flown")
    top.plot(p[:1, 1], p[:1, 0], "o", color="tab:green", label="start")
    top.set_xlabel("east [m]")
    top.set_ylabel("north [m]")
    top.set_aspect("equal", adjustable="datalim")
    top.grid(True, alpha=0.3)
    top.legend(loc="best", fontsize=8)
    top.set_title("top view", fontsize=10)
    alt = fig.add_subplot(2, 2, 2)
    alt.plot(t, -r[:, 2], ":", color="k", lw=1.2, label="reference")
    alt.plot(t, -p[:, 2], color=_COLORS[2], lw=1.0, label="flown")
    alt.set_ylabel("altitude above start [m]")
    alt.grid(True, alpha=0.3)
    alt.legend(loc="best", fontsize=8)
    err = fig.add_subplot(2, 2, 4, sharex=alt)
    e = np.sqrt(((p - r) ** 2).sum(axis=1))
    err.plot(t, e * 100.0, color=_COLORS[3], lw=0.9)
    err.set_ylabel("|flown - reference| [cm]")
    err.set_xlabel("t [s]")
    err.grid(True, alpha=0.3)
    fig.suptitle(title or "Path against reference")
    fig.tight_layout()
    return _save(fig, path)


def write_figures(out_dir, t, positions, eulers, U, w=None, *, target=None, position_reference=None,
                  euler_reference=None, omega_max=None, title_suffix: str = "", events=()) -> dict:
    """positions.png, euler.png, controls.png in out_dir; returns {name: path}."""
    out_dir = Path(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    sfx = f" {title_suffix}" if title_suffix else ""
    return {
        "positions": plot_positions(out_dir / "positions.png", t, positions, target, position_reference,
                                    title=f"Positions (paper Fig. 3){sfx}", events=events),
        "euler": plot_euler(out_dir / "euler.png", t, eulers, euler_reference,
                            title=f"Euler angles (paper Fig. 4){sfx}"),
        "controls": plot_controls(out_dir / "controls.png", t, U, w, omega_max,
                                  title=f"Control inputs and rotor speeds{sfx}"),
    }


def write_sim_figures(out_dir, res, omega_max=None, title_suffix: str = "") -> dict:
    """write_figures for a quadlink.sim.closedloop.SimResult (columns picked from its log)."""
    c = res.col
    t = c("t")
    events = [(float(t[-1]), "diverged")] if res.diverged else []
    return write_figures(
        out_dir, t, np.column_stack([c("x"), c("y"), c("z")]),
        np.column_stack([c("phi"), c("theta"), c("psi")]),
        np.column_stack([c("U1"), c("U2"), c("U3"), c("U4")]),
        np.column_stack([c("w1"), c("w2"), c("w3"), c("w4")]),
        target=res.target, position_reference=np.column_stack([c("xr"), c("yr"), c("zr")]),
        euler_reference=np.column_stack([c("phi_ref"), c("theta_ref"), c("psi_ref")]),
        omega_max=omega_max, title_suffix=title_suffix, events=events)
