"""Attribute planes: per raster triangle, what a mode interpolates as planes over the screen.

A perspective-correct attribute a = sum_i b_i a_i, with b_i = q_i / W and q_i, W affine in
pixel coordinates (raster.Triangles.w_plane), equals A(x, y) / W(x, y) where
A = a_0 W + (a_1 - a_0) q_1 + (a_2 - a_0) q_2 is itself a plane. Built once per triangle, the
planes leave a pixel a few multiply-adds and one division, with no look-ups of the triangle's
vertices (as GPUs set up attribute planes).
"""
import numpy as np
from numba import prange

from .jit import njit, njit_inline, njit_parallel

# Rows of the Phong plane array (T, PHONG_ROWS, 3): position planes, normal planes (divided by
# W they would be the interpolated normal; its direction needs no division), and the face
# normal the pixel falls back to where the blend has zero length (not a plane).
PHONG_POSITION = 0
PHONG_NORMAL = 3
PHONG_FALLBACK = 6
PHONG_ROWS = 7


@njit_inline
def _side(tris, t, face_material, two_sided):
    # 1: the back of a two-sided face (lit with -N), 0 otherwise.
    m = face_material[tris.face[t]]
    return 1 if ((tris.flags[t] & 1) == 0 and two_sided[m]) else 0


@njit_inline
def _corner_value(tris, t, corner, faces, values, side, c):
    """Attribute c of values (S, V, C) at raster corner `corner` of triangle t (a clipped
    piece's corner blends its source face's corners)."""
    f = tris.face[t]
    ref = tris.clip_ref[t]
    if ref < 0:
        return values[side, faces[f, corner], c]
    cb = tris.clip_bary
    return (cb[ref, corner, 0] * values[side, faces[f, 0], c]
            + cb[ref, corner, 1] * values[side, faces[f, 1], c]
            + cb[ref, corner, 2] * values[side, faces[f, 2], c])


@njit_inline
def _plane(tris, t, a0, a1, a2, out, row):
    w = tris.w_plane
    for k in range(3):
        out[row, k] = a0 * w[t, 2, k] + (a1 - a0) * w[t, 0, k] + (a2 - a0) * w[t, 1, k]


@njit_inline
def _colour_planes_one(tris, t, faces, face_material, two_sided, vertex_rgb, out):
    side = _side(tris, t, face_material, two_sided)
    for c in range(3):
        _plane(tris, t, _corner_value(tris, t, 0, faces, vertex_rgb, side, c),
               _corner_value(tris, t, 1, faces, vertex_rgb, side, c),
               _corner_value(tris, t, 2, faces, vertex_rgb, side, c), out[t], c)


# Triangles per call: the per-triangle helpers are inlined into one call per chunk (a call
# per triangle passed the triangle arrays each time, and reference counting them cost more
# than the work).
CHUNK = 4096


@njit
def _colour_planes_range(t0, t1, tris, faces, face_material, two_sided, vertex_rgb, out):
    for t in range(t0, t1):
        _colour_planes_one(tris, t, faces, face_material, two_sided, vertex_rgb, out)


@njit_parallel
def _colour_planes(tris, faces, face_material, two_sided, vertex_rgb, out):
    n = tris.face.shape[0]
    for chunk in prange((n + CHUNK - 1) // CHUNK):
        _colour_planes_range(chunk * CHUNK, min((chunk + 1) * CHUNK, n), tris, faces,
                             face_material, two_sided, vertex_rgb, out)


def colour_planes(tris, faces, face_material, two_sided, vertex_rgb):
    """(T, 3, 3) float64: planes of the perspective-correct interpolation of vertex_rgb
    (S, V, 3) (Gouraud's colours; side [1] for the back of two-sided faces)."""
    out = np.empty((len(tris.face), 3, 3))
    if len(tris.face) <= CHUNK:
        # One chunk: no parallel launch (waking the worker threads costs more than this).
        _colour_planes_range(0, len(tris.face), tris, faces, face_material, two_sided,
                             vertex_rgb, out)
    else:
        _colour_planes(tris, faces, face_material, two_sided, vertex_rgb, out)
    return out


@njit_inline
def _phong_planes_one(tris, t, faces, face_material, two_sided, positions, normals,
                      face_normal, out):
    side = _side(tris, t, face_material, two_sided)
    # positions and normals are (V, 3): viewed as one side of (S, V, 3).
    p = positions.reshape((1,) + positions.shape)
    n = normals.reshape((1,) + normals.shape)
    sign = -1.0 if side == 1 else 1.0
    o = out[t]
    for c in range(3):
        _plane(tris, t, _corner_value(tris, t, 0, faces, p, 0, c),
               _corner_value(tris, t, 1, faces, p, 0, c),
               _corner_value(tris, t, 2, faces, p, 0, c), o, PHONG_POSITION + c)
        _plane(tris, t, sign * _corner_value(tris, t, 0, faces, n, 0, c),
               sign * _corner_value(tris, t, 1, faces, n, 0, c),
               sign * _corner_value(tris, t, 2, faces, n, 0, c), o, PHONG_NORMAL + c)
        o[PHONG_FALLBACK, c] = sign * face_normal[tris.face[t], c]


@njit
def _phong_planes_range(t0, t1, tris, faces, face_material, two_sided, positions, normals,
                        face_normal, out):
    for t in range(t0, t1):
        _phong_planes_one(tris, t, faces, face_material, two_sided, positions, normals,
                          face_normal, out)


@njit_parallel
def _phong_planes(tris, faces, face_material, two_sided, positions, normals, face_normal, out):
    n = tris.face.shape[0]
    for chunk in prange((n + CHUNK - 1) // CHUNK):
        _phong_planes_range(chunk * CHUNK, min((chunk + 1) * CHUNK, n), tris, faces,
                            face_material, two_sided, positions, normals, face_normal, out)


def phong_planes(tris, faces, face_material, two_sided, positions, normals, face_normal):
    """(T, PHONG_ROWS, 3) float64: position and (signed for the back of two-sided faces)
    normal planes, and the fallback face normal, per raster triangle."""
    out = np.empty((len(tris.face), PHONG_ROWS, 3))
    if len(tris.face) <= CHUNK:
        # One chunk: no parallel launch (waking the worker threads costs more than this).
        _phong_planes_range(0, len(tris.face), tris, faces, face_material, two_sided, positions,
                            normals, face_normal, out)
    else:
        _phong_planes(tris, faces, face_material, two_sided, positions, normals, face_normal,
                      out)
    return out
