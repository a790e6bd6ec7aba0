"""Edge-function rasterizer into a visibility buffer (triangle id, barycentrics, depth).

Pineda (1988) edge functions on fixed-point vertex positions (SUBPIXEL_BITS fractional bits,
as GPUs snap), the Direct3D/OpenGL top-left fill rule, a z-buffer (less-than: on equal depth the
earlier triangle wins), and perspective-correct barycentrics. Tile-parallel: triangles are binned
to TILE x TILE screen tiles in order, and each tile is rasterized by one thread in triangle order,
so the image does not depend on the thread count.

Pixel convention: x = (ndc_x + 1) / 2 * W, y = (1 - ndc_y) / 2 * H, row 0 at the top, pixel
centres at +0.5.

VisBuffer arrays, (H, W) each:
    triangle : int32, raster triangle index, -1 where nothing was drawn
    b1, b2   : float32, perspective-correct barycentrics of corners 1 and 2 (b0 = 1 - b1 - b2);
               undefined where triangle is -1
    depth    : float32, NDC z in [-1, 1]; +inf where nothing was drawn
"""
from typing import NamedTuple

import numpy as np
from numba import prange

from .jit import njit, njit_parallel

SUBPIXEL_BITS = 8
SUBPIXEL = 1 << SUBPIXEL_BITS
TILE = 32


class VisBuffer(NamedTuple):
    triangle: np.ndarray
    b1: np.ndarray
    b2: np.ndarray
    depth: np.ndarray


class Setup(NamedTuple):
    """Per raster triangle, after snapping; corners reordered so the area is positive."""
    fx: np.ndarray       # (T, 3) int64, fixed-point x
    fy: np.ndarray       # (T, 3) int64, fixed-point y
    z: np.ndarray        # (T, 3) float64, NDC z
    inv_w: np.ndarray    # (T, 3) float64
    corner: np.ndarray   # (T, 3) int8, original corner index of each reordered corner
    bbox: np.ndarray     # (T, 4) int32, pixel bbox x0, y0, x1, y1 (inclusive); x0 > x1 if empty
    front: np.ndarray    # (T,) bool, counter-clockwise in NDC (front-facing)


@njit_parallel
def _setup(clip_xyzw, width, height, cull_back, fx, fy, z, inv_w, corner, bbox, front):
    for t in prange(clip_xyzw.shape[0]):
        X = np.empty(3, np.int64)
        Y = np.empty(3, np.int64)
        for i in range(3):
            # Clipping guarantees w >= near > 0, so this division is safe.
            iw = 1.0 / clip_xyzw[t, i, 3]
            x_px = (clip_xyzw[t, i, 0] * iw + 1.0) * 0.5 * width
            y_px = (1.0 - clip_xyzw[t, i, 1] * iw) * 0.5 * height
            X[i] = np.int64(np.floor(x_px * SUBPIXEL + 0.5))
            Y[i] = np.int64(np.floor(y_px * SUBPIXEL + 0.5))
            z[t, i] = clip_xyzw[t, i, 2] * iw
            inv_w[t, i] = iw
        area = (X[1] - X[0]) * (Y[2] - Y[0]) - (X[2] - X[0]) * (Y[1] - Y[0])
        # With y pointing down, a triangle counter-clockwise in NDC has negative area here.
        is_front = area < 0
        front[t] = is_front
        order = (0, 2, 1) if is_front else (0, 1, 2)
        for k in range(3):
            corner[t, k] = order[k]
        zz = (z[t, order[0]], z[t, order[1]], z[t, order[2]])
        ww = (inv_w[t, order[0]], inv_w[t, order[1]], inv_w[t, order[2]])
        for k in range(3):
            fx[t, k] = X[order[k]]
            fy[t, k] = Y[order[k]]
            z[t, k] = zz[k]
            inv_w[t, k] = ww[k]
        if area == 0 or (cull_back and not is_front):
            bbox[t, 0], bbox[t, 1], bbox[t, 2], bbox[t, 3] = 1, 1, 0, 0
            continue
        # Pixel (i, j) has its centre at (i + 0.5, j + 0.5): covered columns satisfy
        # i * S + S/2 in [min X, max X].
        x0 = (min(X[0], X[1], X[2]) - SUBPIXEL // 2 + SUBPIXEL - 1) // SUBPIXEL
        x1 = (max(X[0], X[1], X[2]) - SUBPIXEL // 2) // SUBPIXEL
        y0 = (min(Y[0], Y[1], Y[2]) - SUBPIXEL // 2 + SUBPIXEL - 1) // SUBPIXEL
        y1 = (max(Y[0], Y[1], Y[2]) - SUBPIXEL // 2) // SUBPIXEL
        bbox[t, 0] = max(x0, 0)
        bbox[t, 1] = max(y0, 0)
        bbox[t, 2] = min(x1, width - 1)
        bbox[t, 3] = min(y1, height - 1)


@njit
def _bin(bbox, tiles_x, tiles_y):
    """Per-tile triangle lists in triangle order: (offsets (tiles + 1,), indices)."""
    n_tiles = tiles_x * tiles_y
    counts = np.zeros(n_tiles + 1, np.int64)
    for t in range(bbox.shape[0]):
        if bbox[t, 0] > bbox[t, 2] or bbox[t, 1] > bbox[t, 3]:
            continue
        for ty in range(bbox[t, 1] // TILE, bbox[t, 3] // TILE + 1):
            for tx in range(bbox[t, 0] // TILE, bbox[t, 2] // TILE + 1):
                counts[ty * tiles_x + tx + 1] += 1
    offsets = np.cumsum(counts)
    cursor = offsets[:-1].copy()
    indices = np.empty(offsets[-1], np.int32)
    for t in range(bbox.shape[0]):
        if bbox[t, 0] > bbox[t, 2] or bbox[t, 1] > bbox[t, 3]:
            continue
        for ty in range(bbox[t, 1] // TILE, bbox[t, 3] // TILE + 1):
            for tx in range(bbox[t, 0] // TILE, bbox[t, 2] // TILE + 1):
                k = ty * tiles_x + tx
                indices[cursor[k]] = t
                cursor[k] += 1
    return offsets, indices


@njit
def _is_top_left(dx, dy):
    # Corners are ordered clockwise on screen (positive area, y down): a top edge is horizontal
    # and runs in +x, a left edge runs upwards (dy < 0).
    return (dy == 0 and dx > 0) or dy < 0


@njit_parallel
def _raster_tiles(s_fx, s_fy, s_z, s_inv_w, s_bbox, offsets, indices, tiles_x, width, height,
                  tri_out, b1_out, b2_out, depth_out):
    n_tiles = offsets.shape[0] - 1
    half = SUBPIXEL // 2
    for tile in prange(n_tiles):
        tx0 = (tile % tiles_x) * TILE
        ty0 = (tile // tiles_x) * TILE
        tx1 = min(tx0 + TILE, width) - 1
        ty1 = min(ty0 + TILE, height) - 1
        # Each tile clears its own part of the buffers (in parallel, not one serial memset).
        for py in range(ty0, ty1 + 1):
            for px in range(tx0, tx1 + 1):
                tri_out[py, px] = -1
                depth_out[py, px] = np.inf
        # A float64 depth buffer per tile: exact ordering for tests, cast once at the end.
        zbuf = np.full((TILE, TILE), np.inf)
        for k in range(offsets[tile], offsets[tile + 1]):
            t = indices[k]
            x0, y0 = s_fx[t, 0], s_fy[t, 0]
            x1, y1 = s_fx[t, 1], s_fy[t, 1]
            x2, y2 = s_fx[t, 2], s_fy[t, 2]
            area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
            inv_area = 1.0 / area  # setup gave area > 0 to every binned triangle
            # Edge i is opposite corner i; the bias makes pixels exactly on an edge belong only
            # to the triangle for which that edge is top or left.
            bias0 = 0 if _is_top_left(x2 - x1, y2 - y1) else -1
            bias1 = 0 if _is_top_left(x0 - x2, y0 - y2) else -1
            bias2 = 0 if _is_top_left(x1 - x0, y1 - y0) else -1
            px0 = max(s_bbox[t, 0], tx0)
            px1 = min(s_bbox[t, 2], tx1)
            py0 = max(s_bbox[t, 1], ty0)
            py1 = min(s_bbox[t, 3], ty1)
            z0, z1, z2 = s_z[t, 0], s_z[t, 1], s_z[t, 2]
            w0, w1, w2 = s_inv_w[t, 0], s_inv_w[t, 1], s_inv_w[t, 2]
            for py in range(py0, py1 + 1):
                cy = np.int64(py) * SUBPIXEL + half
                cx = np.int64(px0) * SUBPIXEL + half
                e0 = (x2 - x1) * (cy - y1) - (y2 - y1) * (cx - x1)
                e1 = (x0 - x2) * (cy - y2) - (y0 - y2) * (cx - x2)
                e2 = (x1 - x0) * (cy - y0) - (y1 - y0) * (cx - x0)
                for px in range(px0, px1 + 1):
                    if e0 + bias0 >= 0 and e1 + bias1 >= 0 and e2 + bias2 >= 0:
                        l0 = e0 * inv_area
                        l1 = e1 * inv_area
                        l2 = e2 * inv_area
                        z = l0 * z0 + l1 * z1 + l2 * z2
                        lx = px - tx0
                        ly = py - ty0
                        if z < zbuf[ly, lx]:
                            zbuf[ly, lx] = z
                            q0 = l0 * w0
                            q1 = l1 * w1
                            q2 = l2 * w2
                            # 1/w > 0 at every corner and l >= 0 inside, so the sum is > 0.
                            inv = 1.0 / (q0 + q1 + q2)
                            tri_out[py, px] = t
                            b1_out[py, px] = q1 * inv
                            b2_out[py, px] = q2 * inv
                            depth_out[py, px] = z
                    e0 -= (y2 - y1) * SUBPIXEL
                    e1 -= (y0 - y2) * SUBPIXEL
                    e2 -= (y1 - y0) * SUBPIXEL


def setup_triangles(clip_xyzw, width, height, cull_backfaces=False):
    """Setup for (T, 3, 4) clip coordinates (all w > 0, inside the guard band)."""
    n = len(clip_xyzw)
    s = Setup(np.zeros((n, 3), np.int64), np.zeros((n, 3), np.int64), np.zeros((n, 3)),
              np.zeros((n, 3)), np.zeros((n, 3), np.int8), np.zeros((n, 4), np.int32),
              np.zeros(n, np.bool_))
    _setup(np.ascontiguousarray(clip_xyzw, np.float64), width, height, cull_backfaces, *s)
    return s


def rasterize(setup, width, height):
    """VisBuffer for triangles prepared by setup_triangles. Barycentrics refer to the reordered
    corners; setup.corner maps them back."""
    tiles_x = (width + TILE - 1) // TILE
    tiles_y = (height + TILE - 1) // TILE
    offsets, indices = _bin(setup.bbox, tiles_x, tiles_y)
    # The tile kernel clears `triangle` and `depth`; b1, b2 are defined only where a triangle
    # was drawn (triangle >= 0), and nothing reads them elsewhere.
    vis = VisBuffer(np.empty((height, width), np.int32), np.empty((height, width), np.float32),
                    np.empty((height, width), np.float32), np.empty((height, width), np.float32))
    _raster_tiles(setup.fx, setup.fy, setup.z, setup.inv_w, setup.bbox, offsets, indices, tiles_x,
                  width, height, *vis)
    return vis
