"""Project to clip space, clip against the near/far planes and a guard band, cull.

Raster triangles (the output) are a triangle soup in clip space. Each carries the barycentric
coordinates of its corners in its source face, so every later stage interpolates source-face
attributes no matter how clipping cut the face:
    clip_xyzw   : (T, 3, 4) float64, homogeneous clip coordinates (OpenGL: -w <= x, y, z <= w)
    source_face : (T,) int32
    source_bary : (T, 3, 3) float64, row i = barycentrics of corner i in the source face
"""
from typing import NamedTuple

import numpy as np
from numba import prange

from .jit import njit, njit_parallel

# Guard band: triangles are clipped against |x|, |y| <= GUARD * w only, not the viewport, so the
# common case (partly off-screen) needs no clipping; it also bounds pixel coordinates so the
# rasterizer's fixed-point edge functions cannot overflow int64 (see raster.py).
GUARD = 8.0
MAX_POLY = 9  # a triangle clipped by 6 planes has at most 3 + 6 corners


class RasterTriangles(NamedTuple):
    clip_xyzw: np.ndarray
    source_face: np.ndarray
    source_bary: np.ndarray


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
def _viewport_outside(x, y, w, plane):
    # Outside the real viewport planes (for culling whole triangles, not clipping).
    if plane == 2:
        return x > w
    if plane == 3:
        return x < -w
    if plane == 4:
        return y > w
    return y < -w


@njit
def _classify(clip_pos, i0, i1, i2):
    """0: culled (wholly outside one plane), 1: wholly inside, 2: needs clipping; for the
    triangle with corners clip_pos[i0], clip_pos[i1], clip_pos[i2] (read in place: no copy,
    as this runs for every face)."""
    inside_all = True
    for plane in range(6):
        outside = 0
        for i in (i0, i1, i2):
            d = _plane_distance(clip_pos[i, 0], clip_pos[i, 1], clip_pos[i, 2], clip_pos[i, 3],
                                plane)
            if not (d >= 0.0):  # NaN counts as outside
                outside += 1
        if outside == 3:
            return 0
        if outside > 0:
            inside_all = False
    for plane in range(2, 6):
        n = 0
        for i in (i0, i1, i2):
            if _viewport_outside(clip_pos[i, 0], clip_pos[i, 1], clip_pos[i, 3], plane):
                n += 1
        if n == 3:
            return 0  # inside the guard band but wholly off-screen
    return 1 if inside_all else 2


@njit
def _clip_polygon(c, poly, bary, scratch_p, scratch_b):
    """Sutherland-Hodgman in homogeneous coordinates. c: (3, 4) corners. Fills poly (MAX_POLY, 4)
    and bary (MAX_POLY, 3); returns the corner count (< 3 means nothing is left)."""
    n = 3
    for i in range(3):
        poly[i, :] = c[i, :]
        bary[i, :] = 0.0
        bary[i, i] = 1.0
    for plane in range(6):
        m = 0
        for i in range(n):
            j = (i + 1) % n
            di = _plane_distance(poly[i, 0], poly[i, 1], poly[i, 2], poly[i, 3], plane)
            dj = _plane_distance(poly[j, 0], poly[j, 1], poly[j, 2], poly[j, 3], plane)
            if di >= 0.0:
                scratch_p[m, :] = poly[i, :]
                scratch_b[m, :] = bary[i, :]
                m += 1
            if (di >= 0.0) != (dj >= 0.0):
                # di and dj have opposite signs, so di - dj is nonzero: the division is safe.
                t = di / (di - dj)
                scratch_p[m, :] = poly[i, :] + t * (poly[j, :] - poly[i, :])
                scratch_b[m, :] = bary[i, :] + t * (bary[j, :] - bary[i, :])
                m += 1
        n = m
        for i in range(n):
            poly[i, :] = scratch_p[i, :]
            bary[i, :] = scratch_b[i, :]
        if n < 3:
            return 0
    return n


@njit_parallel
def _count(clip_pos, faces, counts, kinds):
    for f in prange(faces.shape[0]):
        kind = _classify(clip_pos, faces[f, 0], faces[f, 1], faces[f, 2])
        kinds[f] = kind
        if kind == 0:
            counts[f] = 0
        elif kind == 1:
            counts[f] = 1
        else:
            c = np.empty((3, 4))
            for i in range(3):
                c[i, :] = clip_pos[faces[f, i], :]
            poly = np.empty((MAX_POLY, 4))
            bary = np.empty((MAX_POLY, 3))
            n = _clip_polygon(c, poly, bary, np.empty((MAX_POLY, 4)), np.empty((MAX_POLY, 3)))
            counts[f] = max(n - 2, 0)


@njit_parallel
def _fill(clip_pos, faces, kinds, offsets, out_clip, out_face, out_bary):
    for f in prange(faces.shape[0]):
        kind = kinds[f]
        if kind == 0:
            continue
        o = offsets[f]
        if kind == 1:
            for i in range(3):
                v = faces[f, i]
                for k in range(4):
                    out_clip[o, i, k] = clip_pos[v, k]
                for k in range(3):
                    out_bary[o, i, k] = 1.0 if k == i else 0.0
            out_face[o] = f
            continue
        c = np.empty((3, 4))
        for i in range(3):
            c[i, :] = clip_pos[faces[f, i], :]
        poly = np.empty((MAX_POLY, 4))
        bary = np.empty((MAX_POLY, 3))
        n = _clip_polygon(c, poly, bary, np.empty((MAX_POLY, 4)), np.empty((MAX_POLY, 3)))
        for k in range(n - 2):  # fan: the clipped polygon is convex
            for i, src in enumerate((0, k + 1, k + 2)):
                out_clip[o + k, i, :] = poly[src, :]
                out_bary[o + k, i, :] = bary[src, :]
            out_face[o + k] = f


def clip_triangles(clip_pos, faces):
    """RasterTriangles for an indexed mesh. clip_pos: (V, 4) float64; faces: (F, 3) int32."""
    clip_pos = np.ascontiguousarray(clip_pos, np.float64)
    faces = np.ascontiguousarray(faces, np.int32)
    counts = np.zeros(len(faces), np.int64)
    kinds = np.zeros(len(faces), np.int8)
    _count(clip_pos, faces, counts, kinds)
    offsets = np.zeros(len(faces), np.int64)
    if len(faces):
        np.cumsum(counts[:-1], out=offsets[1:])
    total = int(counts.sum())
    out = RasterTriangles(np.zeros((total, 3, 4)), np.zeros(total, np.int32),
                          np.zeros((total, 3, 3)))
    _fill(clip_pos, faces, kinds, offsets, out.clip_xyzw, out.source_face, out.source_bary)
    return out


def to_clip(clip_from_world, positions):
    """(V, 4) float64 homogeneous clip coordinates of (V, 3) world positions."""
    return positions @ clip_from_world[:, :3].T + clip_from_world[:, 3]
