"""quadlink.core.ops: the array cosine the batch physics takes from the sine (ops.cos_from_sin)."""
import math

import numpy as np

from quadlink.core.ops import ARRAY


def test_cos_from_sin_matches_cos_on_the_attitude_range():
    x = np.linspace(-1.0, 1.0, 20001)
    got, want = ARRAY.cos_tilt(x, np.sin(x)), np.cos(x)
    ulps = np.abs(got - want) / np.spacing(want)
    assert ulps.max() <= 2.0, (ulps.max(), x[np.argmax(ulps)])       # measured: 2 ulp max, 0.22 mean


def test_cos_from_sin_is_cos_outside_it_with_the_right_sign():
    # a tumbling vehicle: past 90 deg the identity's sqrt would give the wrong sign
    x = np.array([1.2, 2.0, math.pi, -2.5, 4.0, -7.0, 100.0])
    np.testing.assert_array_equal(ARRAY.cos_tilt(x, np.sin(x)), np.cos(x))


def test_cos_from_sin_element_by_element():
    """A vehicle's value must not depend on the others in its batch (montecarlo: run i depends only on (seed,
    i), whatever the chunking): a small angle gives the same bits beside a tumbling vehicle as alone."""
    x = np.array([0.3, -0.2, 3.0])
    both = ARRAY.cos_tilt(x, np.sin(x))
    alone = ARRAY.cos_tilt(x[:2], np.sin(x[:2]))
    np.testing.assert_array_equal(both[:2], alone)
    assert both[2] == np.cos(3.0)
