"""Clip-space classification and clipping against the near/far planes and a guard band.

Every vertex gets an outcode (one bit per plane it is outside); a face whose corners share a
bit is culled, a face with no clip bit set needs no clipping (nearly all of them), and only the
rest go through homogeneous Sutherland-Hodgman clipping here. The clipped polygon's corners
carry their barycentric coordinates in the source face, so later stages interpolate source-face
attributes however clipping cut it.
"""
import numpy as np
from numba import prange

from ..jit import njit, njit_parallel

# Guard band: triangles are clipped against |x|, |y| <= GUARD * w only, not the viewport, so the
# common case (partly off-screen) needs no clipping; it also bounds pixel coordinates so the
# rasterizer's fixed-point edge functions cannot overflow (see raster.py).
GUARD = 8.0
MAX_POLY = 9  # a triangle clipped by 6 planes has at most 3 + 6 corners

# Outcode bits: the six clip planes (near, far, guard band +x, -x, +y, -y), then the four
# viewport planes (used only to cull faces wholly off-screen, never to clip).
OUT_CLIP = (1 << 6) - 1


@njit
def _plane_distance(x, y, z, w, plane):
    # Signed distance to a clip plane: >= 0 is inside.
    if plane == 0:
        return z + w            # near: z >= -w
    if plane == 1:
        return w - z            # far: z <= w
    if plane == 2:
        return GUARD * w - x
    if plane == 3:
        return GUARD * w + x
    if plane == 4:
        return GUARD * w - y
    return GUARD * w + y


@njit
def outcode(clip_pos, v):
    """Bit p set where vertex v is outside plane p (a NaN coordinate counts as outside every
    plane, so a face with such a corner is clipped or culled, never projected)."""
    x, y, z, w = clip_pos[v, 0], clip_pos[v, 1], clip_pos[v, 2], clip_pos[v, 3]
    code = 0
    for plane in range(6):
        if not (_plane_distance(x, y, z, w, plane) >= 0.0):
            code |= 1 << plane
    if not (x <= w):
        code |= 1 << 6
    if not (x >= -w):
        code |= 1 << 7
    if not (y <= w):
        code |= 1 << 8
    if not (y >= -w):
        code |= 1 << 9
    return code


@njit
def clip_polygon(c, poly, bary, scratch_p, scratch_b):
    """Sutherland-Hodgman in homogeneous coordinates. c: (3, 4) corners. Fills poly (MAX_POLY, 4)
    and bary (MAX_POLY, 3); returns the corner count (< 3 means nothing is left). (Element
    loops, not slice expressions: those compile numpy's broadcasting error paths, seconds of a
    cold start.)"""
    n = 3
    for i in range(3):
        for k in range(4):
            poly[i, k] = c[i, k]
        for k in range(3):
            bary[i, k] = 1.0 if k == i else 0.0
    for plane in range(6):
        m = 0
        for i in range(n):
            j = (i + 1) % n
            di = _plane_distance(poly[i, 0], poly[i, 1], poly[i, 2], poly[i, 3], plane)
            dj = _plane_distance(poly[j, 0], poly[j, 1], poly[j, 2], poly[j, 3], plane)
            if di >= 0.0:
                for k in range(4):
                    scratch_p[m, k] = poly[i, k]
                for k in range(3):
                    scratch_b[m, k] = bary[i, k]
                m += 1
            if (di >= 0.0) != (dj >= 0.0):
                # di and dj have opposite signs, so di - dj is nonzero: the division is safe.
                t = di / (di - dj)
                for k in range(4):
                    scratch_p[m, k] = poly[i, k] + t * (poly[j, k] - poly[i, k])
                for k in range(3):
                    scratch_b[m, k] = bary[i, k] + t * (bary[j, k] - bary[i, k])
                m += 1
        n = m
        for i in range(n):
            for k in range(4):
                poly[i, k] = scratch_p[i, k]
            for k in range(3):
                bary[i, k] = scratch_b[i, k]
        if n < 3:
            return 0
    return n


@njit_parallel
def _to_clip(m, positions, out):
    for v in prange(positions.shape[0]):
        x, y, z = positions[v, 0], positions[v, 1], positions[v, 2]
        for r in range(4):
            out[v, r] = m[r, 0] * x + m[r, 1] * y + m[r, 2] * z + m[r, 3]


def to_clip(clip_from_world, positions):
    """(V, 4) float64 homogeneous clip coordinates of (V, 3) world positions (a kernel: numpy's
    matmul with an inner size of 3 is several times slower, even on one thread)."""
    out = np.empty((len(positions), 4))
    _to_clip(np.ascontiguousarray(clip_from_world, np.float64),
             np.ascontiguousarray(positions, np.float64), out)
    return out
