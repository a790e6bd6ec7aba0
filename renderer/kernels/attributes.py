"""Attribute planes: per raster triangle, what a mode interpolates as planes over the screen.

A perspective-correct attribute a = sum_i b_i a_i, with b_i = q_i / W and q_i, W affine in
pixel coordinates (raster.Triangles.w_plane), equals A(x, y) / W(x, y) where
A = a_0 W + (a_1 - a_0) q_1 + (a_2 - a_0) q_2 is itself a plane. Built once per triangle, the
planes leave a pixel a few multiply-adds and one division, with no look-ups of the triangle's
vertices (as GPUs set up attribute planes).
"""
import numpy as np
from numba import prange

from ..jit import njit, njit_parallel

# Rows of the Phong plane array (T, PHONG_ROWS, 3): position planes, normal planes (divided by
# W they would be the interpolated normal; its direction needs no division), and the face
# normal the pixel falls back to where the blend has zero length (not a plane).
PHONG_POSITION = 0
PHONG_NORMAL = 3
PHONG_FALLBACK = 6
PHONG_ROWS = 7


@njit
def _corner(v0, v1, v2, c0, c1, c2):
    # A corner's value from its source face's three: barycentric weights c (a clipped piece's
    # corner), or the corner itself (weights one-hot).
    return c0 * v0 + c1 * v1 + c2 * v2


@njit
def _planes_range(t0, t1, face, flags, clip_ref, clip_bary, w_plane, faces, face_material,
                  two_sided, values, sign_back, fallback, out, row0):
    """For triangles t0..t1: rows row0.. of out[t] get the planes of the C attributes in
    values (S, V, C) (side 1 for the back of a two-sided face; sign_back multiplies the
    attribute there: -1 for normals), and, if fallback has rows, row row0 + C the face's
    fallback vector (sign applied). Arrays come one by one: inlined helpers taking the
    Triangles tuple cost reference counting per triangle."""
    n_attr = values.shape[2]
    for t in range(t0, t1):
        f = face[t]
        m = face_material[f]
        side = 1 if ((flags[t] & 1) == 0 and two_sided[m]) else 0
        vside = side if values.shape[0] > 1 else 0
        sign = sign_back if side == 1 else 1.0
        ref = clip_ref[t]
        i0, i1, i2 = faces[f, 0], faces[f, 1], faces[f, 2]
        for c in range(n_attr):
            a_0 = values[vside, i0, c]
            a_1 = values[vside, i1, c]
            a_2 = values[vside, i2, c]
            if ref >= 0:
                a0 = _corner(a_0, a_1, a_2, clip_bary[ref, 0, 0], clip_bary[ref, 0, 1],
                             clip_bary[ref, 0, 2])
                a1 = _corner(a_0, a_1, a_2, clip_bary[ref, 1, 0], clip_bary[ref, 1, 1],
                             clip_bary[ref, 1, 2])
                a2 = _corner(a_0, a_1, a_2, clip_bary[ref, 2, 0], clip_bary[ref, 2, 1],
                             clip_bary[ref, 2, 2])
            else:
                a0, a1, a2 = a_0, a_1, a_2
            a0 *= sign
            a1 *= sign
            a2 *= sign
            for k in range(3):
                out[t, row0 + c, k] = (a0 * w_plane[t, 2, k] + (a1 - a0) * w_plane[t, 0, k]
                                       + (a2 - a0) * w_plane[t, 1, k])
        if fallback.shape[0]:
            for k in range(3):
                out[t, row0 + n_attr, k] = sign * fallback[f, k]


# Triangles per call of _planes_range in the parallel kernel.
CHUNK = 4096


@njit_parallel
def _planes_parallel(face, flags, clip_ref, clip_bary, w_plane, faces, face_material, two_sided,
                     values, sign_back, fallback, out, row0):
    n = face.shape[0]
    for chunk in prange((n + CHUNK - 1) // CHUNK):
        _planes_range(chunk * CHUNK, min((chunk + 1) * CHUNK, n), face, flags, clip_ref,
                      clip_bary, w_plane, faces, face_material, two_sided, values, sign_back,
                      fallback, out, row0)


def _planes(tris, faces, face_material, two_sided, values, sign_back, fallback, out, row0):
    args = (tris.face, tris.flags, tris.clip_ref, tris.clip_bary, tris.w_plane, faces,
            face_material, two_sided, values, sign_back, fallback, out, row0)
    if len(tris.face) <= CHUNK:
        # One chunk: no parallel launch (waking the worker threads costs more than this).
        _planes_range(0, len(tris.face), *args)
    else:
        _planes_parallel(*args)


def colour_planes(tris, faces, face_material, two_sided, vertex_rgb, out=None):
    """(T, 3, 3) float64: planes of the perspective-correct interpolation of vertex_rgb
    (S, V, 3) (Gouraud's colours; side [1] for the back of two-sided faces); written into out
    if given (a C-contiguous array of that shape)."""
    out = np.empty((len(tris.face), 3, 3)) if out is None else out
    _planes(tris, faces, face_material, two_sided, vertex_rgb, 1.0, np.zeros((0, 3)), out, 0)
    return out


def phong_planes(tris, faces, face_material, two_sided, positions, normals, face_normal,
                 out=None):
    """(T, PHONG_ROWS, 3) float64: position and (signed for the back of two-sided faces)
    normal planes, and the fallback face normal, per raster triangle; written into out if
    given (a C-contiguous array of that shape)."""
    out = np.empty((len(tris.face), PHONG_ROWS, 3)) if out is None else out
    _planes(tris, faces, face_material, two_sided, positions[None], 1.0, np.zeros((0, 3)), out,
            PHONG_POSITION)
    _planes(tris, faces, face_material, two_sided, normals[None], -1.0, face_normal, out,
            PHONG_NORMAL)
    return out
