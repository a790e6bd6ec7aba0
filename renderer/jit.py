"""The one Numba preset every kernel uses."""
import numba

# Deliberate fastmath set: no 'nnan'/'ninf', so +inf in the z-buffer and NaN guards still behave,
# and no 'reassoc', so a kernel gives the same bits for the same inputs on every call (the
# adaptive split relies on that to place a shared edge's vertex identically from both sides).
FASTMATH = {"nsz", "arcp", "contract", "afn"}

njit = numba.njit(cache=True, fastmath=FASTMATH, nogil=True)
njit_parallel = numba.njit(cache=True, fastmath=FASTMATH, nogil=True, parallel=True)
