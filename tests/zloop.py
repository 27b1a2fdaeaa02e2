"""The z velocity loop of quadlink fly through the latency compensation (quadlink/offboard/predict.py), for
tests/test_offboard_timing.py and tests/test_z_switch_link.py: a closed loop through the real Predictor with the
plant's thrust behind a first-order lag and a round trip."""
from __future__ import annotations

import math

from quadlink.core.model import N_STATE, VZ
from quadlink.core.params import load_airframe
from quadlink.offboard import inner
from quadlink.offboard.predict import Predictor


def z_loop_through_the_predictor(k_1_s: float, rtt_s: float, tau_plant_s: float = 0.02, t_end_s: float = 1.5,
                                  tau_model_s: float | None = None):
    """The z velocity loop u = m (g - K vz_pred) at 250 Hz with the vehicle's thrust behind a first-order lag and the
    round trip split evenly: each tick sees the sample of rtt/2 ago, predicts it to when the setpoint arrives (rtt/2
    from now) with the Predictor, records the setpoint there. vz(0) = 1 m/s. Returns (the thrust setpoint's
    tick-to-tick RMS over the second half [N], the largest |vz| over it [m/s]). tau_model_s: the predictor's thrust lag
    when it is not the plant's."""
    af = load_airframe()
    m, g, w = af.mass_kg, af.gravity_m_s2, af.weight_N
    p = Predictor(inner.InnerResponse(tau_thrust_s=tau_model_s or tau_plant_s), m, g, "attitude")
    dt, h = 0.004, 0.0005
    half = rtt_s / 2.0
    n_half = int(round(half / h))
    p.record(-1.0, (0.0, 0.0, 0.0), w)
    vz, f, t = 1.0, w, 0.0
    past = [(t, vz)] * (n_half + 1)               # plant samples, the oldest = rtt/2 ago
    cmds, vzs = [], []
    for _ in range(int(t_end_s / dt)):
        x = [0.0] * N_STATE
        t_s, x[VZ] = past[0]
        out = [0.0] * N_STATE
        p.propagate(x, t_s, t + half, out)
        u = m * (g - k_1_s * out[VZ])
        p.record(t + half, (0.0, 0.0, 0.0), u)
        cmds.append(u)
        for _ in range(int(round(dt / h))):
            c = p._command_at(t)                  # what reaches the vehicle now was sent rtt/2 ago
            f += (c[2] - f) * h / tau_plant_s
            vz += (f / m - g) * h
            t += h
            past = past[1:] + [(t, vz)]
        vzs.append(abs(vz))
    tail = cmds[len(cmds) // 2:]
    rms = math.sqrt(sum((b - a) ** 2 for a, b in zip(tail, tail[1:])) / (len(tail) - 1))
    return rms, max(vzs[len(vzs) // 2:])
