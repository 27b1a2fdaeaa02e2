"""The reference after a stall starts at the vehicle, on the new plan (FreezeGovernor.recover, offboard/freeze.py).

The raw shaper leads what the vehicle is asked to fly by the smoothing's half window and, under a LaggedReference
(offboard/inner.py), by the inner-loop lag. Reset at the measured state, those stages would hold the restart point
for ~0.3-0.5 s while the vehicle moves on at its measured speed. So the raw shaper is rolled forward on the new plan
by that lead (FreezeGovernor.apply limiting it each step), and the stages' buffers are filled with what they would
hold had the reference always been on that plan."""
from __future__ import annotations


def _stages(shaper):
    """(raw shaper, LaggedReference delay lines or None, accel delay line or None)."""
    stages = getattr(type(shaper), "stages", None)      # a LaggedReference (offboard/inner.py); a bare shaper has none
    if stages is not None:
        return stages(shaper)
    return shaper, None, None


def preroll(gov, ctl, which: str, state) -> None:
    """FreezeGovernor.recover's roll-forward of one reference (which: "z" or "xy"): the raw shaper stepped on the new
    plan by its lead over what is flown, the smoothing and delay stages filled as if it had always been on it."""
    sh = ctl.shape_z if which == "z" else ctl.shape_xy
    raw, delays, dacc = _stages(sh)
    mas = [raw.smooth] if which == "z" else [raw.smooth_x, raw.smooth_y]
    if any(ma is not None and getattr(ma, "per_vehicle", False) for ma in mas):
        return
    dt = raw.dt
    n_w = mas[0].n if mas[0] is not None else 1
    n_d = delays[0].n if delays is not None else 0
    n_a = dacc.n if dacc is not None else 0
    lead = n_d + (n_w - 1) // 2                      # ticks the raw shaper leads the reference flown
    axes = ((state[6], state[7]),) if which == "z" else ((state[8], state[9]), (state[10], state[11]))
    # the raw trajectory P[k], k = -n_w - n_a .. lead: before now extrapolated at the measured speed, after
    # now rolled forward on the plan (smoothing off while rolling)
    back = n_w + n_a + 1
    hist = [[(r + (k - back) * dt * v, v) for k in range(back)] for r, v in axes]
    saved = [ma for ma in mas]
    if which == "z":
        raw.smooth = None
    else:
        raw.smooth_x = raw.smooth_y = None
    try:
        tx, ty, tz = ctl.target
        for _ in range(lead + 1):
            if which == "z":
                hist[0].append((raw.r, raw.v))
            else:
                hist[0].append((raw.rx, raw.vx))
                hist[1].append((raw.ry, raw.vy))
            gov.apply(ctl)
            if which == "z":
                raw.step(tz)
            else:
                raw.step(tx, ty)
    finally:
        if which == "z":
            raw.smooth = saved[0]
        else:
            raw.smooth_x, raw.smooth_y = saved
    # hist[i][back + k] = P[k] for k = 0 .. lead; the raw shaper is now at P[lead + 1] (its next step writes it)
    nxt = lead + 1
    for i, ma in enumerate(mas):
        P = hist[i]
        idx = lambda k: back + k                     # noqa: E731
        if ma is not None:
            seg = P[idx(nxt - n_w):idx(nxt)]
            ma.buf_r = [p[0] for p in seg]
            ma.buf_v = [p[1] for p in seg]
            ma.sum_r, ma.sum_v, ma.i = sum(ma.buf_r), sum(ma.buf_v), 0

        def smoothed(m, P=P, idx=idx):               # the moving average's output at tick m (this P)
            seg = P[idx(m - n_w + 1):idx(m + 1)]
            n = len(seg)
            return (sum(p[0] for p in seg) / n, sum(p[1] for p in seg) / n,
                    (P[idx(m)][1] - P[idx(m - n_w)][1]) / (n_w * dt))
        if delays is not None and delays[i].n:
            delays[i].buf = [smoothed(m)[:2] for m in range(nxt - n_d, nxt)]
            delays[i].i = 0
        if dacc is not None and dacc.n and i == 0:
            dacc.buf = [(smoothed(m)[2], 0.0) for m in range(nxt - n_a, nxt)]
            dacc.i = 0
