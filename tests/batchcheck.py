"""batch == scalar: a batch of vehicles (each its own airframe and gains) reproduces each vehicle's scalar
quadlink.sim.closedloop.simulate log, column by column, relative to the column's range (at least 1)."""
from __future__ import annotations

import numpy as np

from quadlink.sim.batch import Stacked, simulate_batch
from quadlink.sim.closedloop import LOG_COLUMNS, simulate

BATCH_VS_SCALAR_REL = 1e-6      # relative to each column's largest magnitude (>= 1)


def assert_batch_equals_scalar(afs, gs, target, duration_s: float, yaw_rad: float = 0.3,
                               tol: float = BATCH_VS_SCALAR_REL, what: str = ""):
    """Fly afs[i] with gs[i] in one batch and alone; assert every log column agrees within tol. Returns the
    batch result (its .log is (ticks, columns, vehicles))."""
    res = simulate_batch(Stacked.of(afs), Stacked.of(gs), target, duration_s=duration_s, yaw_rad=yaw_rad, record=True)
    assert res.log.shape[1] == len(LOG_COLUMNS)
    for i, (af, g) in enumerate(zip(afs, gs)):
        ref = simulate(af, g, target, duration_s, yaw_rad=yaw_rad).log
        got = res.log[:, :, i]
        assert got.shape == ref.shape
        scale = np.maximum(np.abs(ref).max(axis=0), 1.0)
        err = (np.abs(got - ref) / scale).max(axis=0)
        assert err.max() < tol, f"{what}vehicle {i}: {LOG_COLUMNS[int(np.argmax(err))]} differs by {err.max():.2e}"
    return res
