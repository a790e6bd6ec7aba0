"""A specular power that vectorises: exp2(n * log2(c)) as polynomials on the float's bits.

`c ** n` on floats compiles to a call into libm, and a call stops LLVM's loop vectoriser (pip's
llvmlite has no vector maths library), so a pixel loop with the Blinn-Phong power ran one pixel
at a time. Written as arithmetic on the exponent and mantissa fields (read and written through
bit casts), the power becomes straight-line code the vectoriser packs 4 or 8 wide.

Accuracy (float64 throughout): log2 from the atanh series of the mantissa reduced to
[sqrt(1/2), sqrt(2)) (10 terms, truncation < 2e-16), exp2 from the Taylor series of
2^f on [-1/2, 1/2] (degree 11, truncation < 7e-15 relative). tests/test_vecmath.py measures the
result against numpy's power over the cosines and exponents a renderer meets and asserts its
relative error below 1e-14 (1 + |n log2 c|) (measured 5.9e-15; 1.5e-14 wherever a pixel can
show the term). Results
below 2^-1022 (no pixel can show them) are returned as 0.
"""
import numpy as np
from llvmlite import ir
from numba.core import types

from ..jit import intrinsic_or_python, njit_inline

LN2 = 0.6931471805599453
LOG2_E = 1.4426950408889634
SQRT2 = 1.4142135623730951
MANTISSA_MASK = (1 << 52) - 1
EXPONENT_ONE = 1023 << 52


@intrinsic_or_python(lambda x: int(np.float64(x).view(np.int64)))
def f64_bits(typingctx, x):
    """The bits of a float64 as an int64 (an LLVM bitcast: no memory round trip)."""
    if x != types.float64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))
    return types.int64(types.float64), codegen


@intrinsic_or_python(lambda x: float(np.int64(x).view(np.float64)))
def bits_f64(typingctx, x):
    """The float64 whose bits are the int64 x."""
    if x != types.int64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())
    return types.float64(types.int64), codegen


@njit_inline
def log2_positive(x):
    """log2(x) for finite x > 0 (subnormals included); no branches, so loops vectorise."""
    tiny = x < 2.2250738585072014e-308
    x = x * 1.2676506002282294e30 if tiny else x  # 2^100: a subnormal becomes normal
    bits = f64_bits(x)
    e = np.float64((bits >> 52) - 1023) - (100.0 if tiny else 0.0)
    m = bits_f64((bits & MANTISSA_MASK) | EXPONENT_ONE)  # [1, 2)
    big = m > SQRT2
    m = m * 0.5 if big else m
    e = e + 1.0 if big else e
    s = (m - 1.0) / (m + 1.0)  # |s| < 0.1716
    s2 = s * s
    p = 1.0 / 19.0
    p = p * s2 + 1.0 / 17.0
    p = p * s2 + 1.0 / 15.0
    p = p * s2 + 1.0 / 13.0
    p = p * s2 + 1.0 / 11.0
    p = p * s2 + 1.0 / 9.0
    p = p * s2 + 1.0 / 7.0
    p = p * s2 + 1.0 / 5.0
    p = p * s2 + 1.0 / 3.0
    p = p * s2 + 1.0
    return e + (2.0 * LOG2_E) * s * p


@njit_inline
def exp2_nonpositive(y):
    """2^y for y <= 0 (and not NaN); 0 where 2^y < 2^-1022."""
    under = y < -1022.0
    y = -1022.0 if under else y
    k = np.floor(y + 0.5)
    f = (y - k) * LN2  # [-ln2/2, ln2/2]
    p = 1.0 / 39916800.0
    p = p * f + 1.0 / 3628800.0
    p = p * f + 1.0 / 362880.0
    p = p * f + 1.0 / 40320.0
    p = p * f + 1.0 / 5040.0
    p = p * f + 1.0 / 720.0
    p = p * f + 1.0 / 120.0
    p = p * f + 1.0 / 24.0
    p = p * f + 1.0 / 6.0
    p = p * f + 0.5
    p = p * f + 1.0
    p = p * f + 1.0
    # k in [-1022, 0]: a normal power of two from its exponent field. 2^f may round to just
    # under 2^(1/2) * 2^k for k = -1022: still normal, since p >= 2^-1/2.
    scale = bits_f64((np.int64(k) + 1023) << 52)
    return 0.0 if under else p * scale


@njit_inline
def unit_power(cos, shininess):
    """max(0, min(cos, 1))^shininess with 0^0 = 1, as lighting.specular_power, branch-free
    (shininess >= 0)."""
    c = min(max(cos, 0.0), 1.0)
    safe = c if c > 0.0 else 1.0
    value = exp2_nonpositive(shininess * log2_positive(safe))
    value = value if c > 0.0 else 0.0
    return 1.0 if shininess == 0.0 else value
