"""The Numba presets every kernel uses: one fastmath set, on-disk caching."""
import numba

# Numba's OpenMP threads wait actively (spin) by libgomp's default. The `gouraud` command asks
# for passive waiting (cli/main.py: OMP_WAIT_POLICY); the library sets no process-wide setting.

# Deliberate fastmath set: no 'nnan'/'ninf', so +inf in the z-buffer and NaN guards still behave,
# and no 'reassoc', so a kernel gives the same bits for the same inputs on every call (the
# adaptive split relies on that to place a shared edge's vertex identically from both sides).
FASTMATH = {"nsz", "arcp", "contract", "afn"}
# Numba's default error model ("python") puts a zero check on every float division, raising
# ZeroDivisionError, and that branch keeps LLVM's loop vectoriser out of every loop with a
# division (a span Blinn-Phong loop: 5.4 ns per pixel so, 0.99 with "numpy"; notes/numba-simd).
# With "numpy" a division by zero gives inf/NaN (an integer one 0), so every division carries
# its own guard, as the project's standards ask anyway, and kernels never raise.
ERROR_MODEL = "numpy"
PRESET = dict(cache=True, fastmath=FASTMATH, nogil=True, error_model=ERROR_MODEL)

njit = numba.njit(**PRESET)
njit_parallel = numba.njit(**PRESET, parallel=True)
# For small helpers taking arrays, called per face or per pixel: inlined at Numba's IR level, so
# no call passes the arrays (a call increments and decrements each array's reference count, and
# on several threads those shared counters cost more than the work). Reading an array field of
# a tuple in a hot loop is counted the same way, so callers bind such fields once, outside.
njit_inline = numba.njit(**PRESET, inline="always")
