"""The kernel presets (gouraud.jit): what they promise about compiling."""
import numpy as np
import pytest

from gouraud import jit


# Not cached: each test run compiles them afresh, so their signatures show what compiled.
_uncached = jit._preset(cache=False)


@_uncached
def _callee(a, i):
    return a[i] + 1.0


@_uncached
def _caller(a):
    # i is Literal[int](0) at the first call (SSA types each assignment alone), int64 at the
    # second: one specialisation must serve both.
    i = 0
    total = _callee(a, i)
    for k in range(1, a.shape[0]):
        i = k
    return total + _callee(a, i)


def test_a_constant_argument_compiles_no_specialisation_of_its_own():
    a = np.arange(4.0)
    assert _caller(a) == 1.0 + 4.0
    assert [str(t) for sig in _callee.signatures for t in sig] == ["array(float64, 1d, C)",
                                                                   "int64"]


def test_every_preset_gives_the_same_dispatcher_class():
    # (Under NUMBA_DISABLE_JIT the presets give plain functions: nothing to check.)
    kernels = [jit.njit(lambda x: x), jit.njit_parallel(lambda x: x),
               jit.njit_no_nrt(lambda x: x), jit.njit_inline(lambda x: x)]
    if not hasattr(kernels[0], "signatures"):
        pytest.skip("NUMBA_DISABLE_JIT")
    assert {type(k) for k in kernels} == {jit._Kernel}
