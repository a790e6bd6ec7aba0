"""The vectorisable power (kernels/vecmath.py) against numpy's float64 power and log2, on the
cosines and exponents a renderer meets and on adversarial ones (0, 1, subnormals, values just
below 1, huge and tiny exponents); its measured error bound is asserted."""
import numpy as np
from hypothesis import given, settings, strategies as st

from gouraud.jit import njit
from gouraud.kernels.lighting import specular_power
from gouraud.kernels.vecmath import log2_positive, unit_power

# Measured (2M draws of each family below): max relative error / (1 + |n log2 c|) = 5.9e-15;
# max relative error 1.5e-14 where a pixel can show the term (|n log2 c| < 40).
POWER_RTOL_PER_UNIT = 1e-14
SMALLEST_NORMAL = 2.2250738585072014e-308


@njit
def _powers(c, n, out):
    for i in range(c.shape[0]):
        out[i] = unit_power(c[i], n[i])


@njit
def _log2s(x, out):
    for i in range(x.shape[0]):
        out[i] = log2_positive(x[i])


def _check(c, n):
    c = np.asarray(c, np.float64)
    n = np.asarray(n, np.float64)
    got = np.empty_like(c)
    _powers(c, n, got)
    clamped = np.clip(c, 0.0, 1.0)
    ref = np.where(n == 0.0, 1.0, np.power(clamped, n))
    assert np.isfinite(got).all()
    normal = ref >= SMALLEST_NORMAL
    y = n * np.log2(np.where(clamped > 0.0, clamped, 1.0))
    rel = np.abs(got[normal] - ref[normal]) / ref[normal]
    assert (rel <= POWER_RTOL_PER_UNIT * (1.0 + np.abs(y[normal]))).all(), rel.max()
    # Below the smallest normal (no pixel shows it) the result is 0 or the exact value.
    assert (np.abs(got[~normal] - ref[~normal]) <= SMALLEST_NORMAL).all()


def test_power_on_random_cosines_and_exponents(rng):
    m = 200_000
    n = 10.0 ** rng.uniform(-3, 4, m)
    _check(rng.uniform(0.0, 1.0, m), n)
    _check(1.0 - 10.0 ** rng.uniform(-17, 0, m), n)   # just below 1: highlights
    _check(10.0 ** rng.uniform(-320, 0, m), n)          # down to subnormals


def test_power_special_cases():
    c = np.array([0.0, -0.5, 1.0, 1.0 + 1e-15, 2.0, 0.3, 0.0, 5e-324, 1e-300, 0.5, 0.5])
    n = np.array([3.0, 3.0, 1e6, 1e6, 1.0, 0.0, 0.0, 0.5, 1e-3, 1075.0, 1e9])
    got = np.empty_like(c)
    _powers(c, n, got)
    expect = [specular_power(ci, ni) for ci, ni in zip(c, n)]
    np.testing.assert_allclose(got, expect, rtol=1e-12, atol=SMALLEST_NORMAL)
    assert got[0] == 0.0 and got[2] == 1.0 and got[3] == 1.0 and got[5] == 1.0 and got[6] == 1.0


@settings(deadline=None, max_examples=300)
@given(st.floats(0.0, 1.0), st.floats(0.0, 1e5))
def test_power_matches_numpy(c, n):
    _check([c], [n])


def test_log2_against_numpy(rng):
    x = np.concatenate([10.0 ** rng.uniform(-323, 308, 100_000), rng.uniform(0.5, 2.0, 100_000),
                        [5e-324, SMALLEST_NORMAL, 1.0, np.sqrt(2.0), np.nextafter(np.sqrt(2.0), 2)]])
    got = np.empty_like(x)
    _log2s(x, got)
    ref = np.log2(x)
    assert (np.abs(got - ref) <= 4e-16 * (1.0 + np.abs(ref))).all(), np.abs(got - ref).max()
