"""Triangle setup, binning and tile rasterization with exact fixed-point edge functions.

Pineda (1988) edge functions on fixed-point vertex positions (SUBPIXEL_BITS fractional bits,
as GPUs snap), the Direct3D/OpenGL top-left fill rule and a z-buffer (less-than: a tile draws
its front-facing triangles before its back-facing ones, each in triangle order, so on equal
depth a front face wins over a back face, and the earlier triangle over a later one of the same
facing; raster_tile). Setup works on the indexed mesh: every vertex is projected once,
faces wholly inside the guard band (nearly all) become raster triangles without copying their
corners through a clip stage, and only faces crossing the near/far plane or the guard band are
clipped (clip.py). Triangles are binned to TILE x TILE screen tiles in order; tiles.py
rasterizes and shades each tile on one thread in triangle order, so the image does not depend
on the thread count.

Pixel convention: x = (ndc_x + 1) / 2 * W, y = (1 - ndc_y) / 2 * H, row 0 at the top, pixel
centres at +0.5.
"""
import contextlib
import math
import threading
from typing import NamedTuple

import numba
import numpy as np
from numba import prange

from .clip import MAX_POLY, OUT_CLIP, clip_polygon, outcode as vertex_outcode
from ..jit import njit, njit_inline, njit_no_nrt, njit_parallel

SUBPIXEL_BITS = 8
SUBPIXEL = 1 << SUBPIXEL_BITS
TILE = 32
# Triangles per binning chunk, at most: chunks are binned in parallel and merged in chunk
# order, which keeps each tile's list in triangle order (whatever the chunks).
BIN_CHUNK = 16384
FLAG_FRONT = 1  # counter-clockwise in NDC (front-facing)
# Boxes up to this many pixels are tested pixel by pixel in setup (see _keeps).
SMALL_BOX_PIXELS = 4


class Triangles(NamedTuple):
    """Raster triangles after setup (structure of arrays, T rows), corners in source order.

    fx, fy: (T, 3) int32 fixed-point screen positions (x * SUBPIXEL, y * SUBPIXEL; the guard
    band bounds them to +-4.5 * 16384 * 256 < 2^31, and edge products stay below 2^53, so they
    are exact in int64 and float64); z_plane: (T, 3) float64, NDC depth = c0 + c1 px + c2 py
    over pixel indices; w_plane: (T, 3, 3) float64, the planes of q1, q2 and W = q0 + q1 + q2
    with q_i = l_i / w_i (perspective-correct b_i = q_i / W); bbox: (T, 4) int32 inclusive pixel box x0, y0, x1, y1 (every row here covers >= 1 pixel
    centre of the box); flags: (T,) uint8 FLAG_*; face: (T,) int32 source face; clip_ref: (T,)
    int32 row of clip_bary for a clipped piece, -1 for a whole face; clip_bary: (C, 3, 3)
    float64, row i = barycentrics of piece corner i in the source face."""
    fx: np.ndarray
    fy: np.ndarray
    z_plane: np.ndarray
    w_plane: np.ndarray
    bbox: np.ndarray
    flags: np.ndarray
    face: np.ndarray
    clip_ref: np.ndarray
    clip_bary: np.ndarray


class VisBuffer(NamedTuple):
    """What each pixel shows, (H, W) each; written only when an output or a test asks for it.
    face: int32 source face, -1 where nothing was drawn; b1, b2: float32 perspective-correct
    barycentrics of the face's corners 1 and 2 (b0 = 1 - b1 - b2), 0 on background; depth:
    float32 NDC z in [-1, 1], +inf on background."""
    face: np.ndarray
    b1: np.ndarray
    b2: np.ndarray
    depth: np.ndarray

@njit_inline
def _project(clip_pos, v, width, height):
    """(x, y, z, 1/w) of vertex v: x, y fixed-point (integers, held in float64 exactly: an
    all-float tuple, as a mixed int/float one made the callers several times slower), NDC z,
    1/w (w > 0 inside the clip volume)."""
    iw = 1.0 / clip_pos[v, 3]
    x_px = (clip_pos[v, 0] * iw + 1.0) * 0.5 * width
    y_px = (1.0 - clip_pos[v, 1] * iw) * 0.5 * height
    return (np.floor(x_px * SUBPIXEL + 0.5), np.floor(y_px * SUBPIXEL + 0.5),
            clip_pos[v, 2] * iw, iw)


@njit_parallel
def _project_vertices(clip_pos, width, height, outcode, proj):
    """outcode (V,) uint16 (clip.outcode), and proj (V, 4): _project of each vertex inside the
    clip volume (no clip outcode bit), NaN for the others (only clipped or culled faces use
    those). One pass: each parallel kernel also costs a second or more of cold compile."""
    for v in prange(clip_pos.shape[0]):
        # (np.int64: inside prange's gufunc the index is uint64, a second specialisation)
        outcode[v] = vertex_outcode(clip_pos, np.int64(v))
        if outcode[v] & OUT_CLIP:
            for k in range(4):
                proj[v, k] = np.nan
        else:
            x, y, z, iw = _project(clip_pos, v, width, height)
            proj[v, 0] = x
            proj[v, 1] = y
            proj[v, 2] = z
            proj[v, 3] = iw


@njit_inline
def _vertex(proj, v):
    return proj[v, 0], proj[v, 1], proj[v, 2], proj[v, 3]


@njit
def _pixel_box(x0, y0, x1, y1, x2, y2, width, height):
    """Inclusive pixel box of the pixel centres the corners' box holds (x0 > x1 if none): pixel
    i has its centre at i * S + S/2."""
    half = SUBPIXEL // 2
    # (An arithmetic shift is the floor division by SUBPIXEL, without the sign fix-ups of //.)
    bx0 = max((min(x0, x1, x2) - half + SUBPIXEL - 1) >> SUBPIXEL_BITS, 0)
    bx1 = min((max(x0, x1, x2) - half) >> SUBPIXEL_BITS, width - 1)
    by0 = max((min(y0, y1, y2) - half + SUBPIXEL - 1) >> SUBPIXEL_BITS, 0)
    by1 = min((max(y0, y1, y2) - half) >> SUBPIXEL_BITS, height - 1)
    return bx0, by0, bx1, by1


@njit
def _area2(x0, y0, x1, y1, x2, y2):
    # Twice the signed area with y down: negative for counter-clockwise in NDC (front-facing).
    return ((np.int64(x1) - x0) * (np.int64(y2) - y0)
            - (np.int64(x2) - x0) * (np.int64(y1) - y0))


@njit
def _keeps(x0, y0, x1, y1, x2, y2, width, height, cull_back):
    """Whether a projected triangle can cover a pixel centre (and survives back-face culling).
    A small box's pixel centres are tested exactly (the rasterizer's own test), so the many
    sub-pixel triangles of a dense mesh that cover none never reach setup and binning."""
    area = _area2(x0, y0, x1, y1, x2, y2)
    if area == 0 or (cull_back and area > 0):
        return False
    bx0, by0, bx1, by1 = _pixel_box(x0, y0, x1, y1, x2, y2, width, height)
    if bx0 > bx1 or by0 > by1:
        return False
    if (bx1 - bx0 + 1) * (by1 - by0 + 1) > SMALL_BOX_PIXELS:
        return True
    e, sx, sy, bias, _ = edge_terms(x0, y0, x1, y1, x2, y2)
    for py in range(by0, by1 + 1):
        for px in range(bx0, bx1 + 1):
            if (e[0] + bias[0] + sx[0] * px + sy[0] * py >= 0
                    and e[1] + bias[1] + sx[1] * px + sy[1] * py >= 0
                    and e[2] + bias[2] + sx[2] * px + sy[2] * py >= 0):
                return True
    return False


@njit_inline
def _write(fx, fy, z_plane, w_plane, bbox, flags, face_out, clip_ref_out, o, c0, c1, c2, face,
           clip_ref, width, height):
    """Raster triangle o (the Triangles fields passed one by one: through the tuple, each
    access cost reference counting) from projected corners c_i = (x, y, z, 1/w) (_project)."""
    X = (np.int64(c0[0]), np.int64(c1[0]), np.int64(c2[0]))
    Y = (np.int64(c0[1]), np.int64(c1[1]), np.int64(c2[1]))
    Z = (c0[2], c1[2], c2[2])
    IW = (c0[3], c1[3], c2[3])
    for i in range(3):
        fx[o, i] = X[i]
        fy[o, i] = Y[i]
    area2 = _area2(X[0], Y[0], X[1], Y[1], X[2], Y[2])
    flags[o] = FLAG_FRONT if area2 < 0 else 0
    bx0, by0, bx1, by1 = _pixel_box(X[0], Y[0], X[1], Y[1], X[2], Y[2], width, height)
    if area2 == 0:
        bx0, bx1 = 1, 0
    bbox[o, 0] = bx0
    bbox[o, 1] = by0
    bbox[o, 2] = bx1
    bbox[o, 3] = by1
    face_out[o] = face
    clip_ref_out[o] = clip_ref
    # Planes over pixel indices (px, py), from the same snapped corners coverage uses:
    # l_i = e_i / area are the screen-space barycentrics; depth is affine in them, and
    # q_i = l_i / w_i and their sum W give the perspective-correct b_i = q_i / W.
    e, sx, sy, _, area = edge_terms(np.int64(X[0]), np.int64(Y[0]), np.int64(X[1]),
                                    np.int64(Y[1]), np.int64(X[2]), np.int64(Y[2]))
    # A zero-area piece is never rasterized; area 1 keeps its planes finite.
    inv_area = 1.0 / max(area, 1)
    for k in range(3):
        z_plane[o, k] = 0.0
        w_plane[o, 2, k] = 0.0
    for i in range(3):
        terms = (e[i] * inv_area, sx[i] * inv_area, sy[i] * inv_area)
        for k in range(3):
            z_plane[o, k] += Z[i] * terms[k]
            q = IW[i] * terms[k]
            if i > 0:
                w_plane[o, i - 1, k] = q
            w_plane[o, 2, k] += q


# Faces per call in the setup passes: the per-face helpers are inlined into one call per
# chunk (a call per face passed the triangle arrays each time, and reference counting them
# cost more than the setup).
SETUP_CHUNK = 4096


@njit
def _clipped_face(clip_pos, faces, f):
    """(n, polygon (MAX_POLY, 4), source barycentrics (MAX_POLY, 3)): face f clipped
    (clip.clip_polygon), n corners."""
    c = np.empty((3, 4))
    for i in range(3):
        for k in range(4):
            c[i, k] = clip_pos[faces[f, i], k]
    poly = np.empty((MAX_POLY, 4))
    bary = np.empty((MAX_POLY, 3))
    n = clip_polygon(c, poly, bary, np.empty((MAX_POLY, 4)), np.empty((MAX_POLY, 3)))
    return n, poly, bary


@njit
def _count_range(f0, f1, clip_pos, proj, outcode, faces, width, height, cull_back, counts,
                 clipped):
    for f in range(f0, f1):
        i0, i1, i2 = faces[f, 0], faces[f, 1], faces[f, 2]
        counts[f] = 0
        clipped[f] = False
        if outcode[i0] & outcode[i1] & outcode[i2]:
            continue  # wholly outside one plane (or wholly off-screen)
        if (outcode[i0] | outcode[i1] | outcode[i2]) & OUT_CLIP:
            clipped[f] = True
            n, _, _ = _clipped_face(clip_pos, faces, f)
            counts[f] = max(n - 2, 0)
            continue
        x0, y0 = proj[i0, 0], proj[i0, 1]
        x1, y1 = proj[i1, 0], proj[i1, 1]
        x2, y2 = proj[i2, 0], proj[i2, 1]
        if _keeps(np.int64(x0), np.int64(y0), np.int64(x1), np.int64(y1), np.int64(x2),
                  np.int64(y2), width, height, cull_back):
            counts[f] = 1


@njit_parallel
def _count(clip_pos, proj, outcode, faces, width, height, cull_back, counts, clipped):
    """counts[f]: raster triangles face f becomes; clipped[f]: it crosses a clip plane."""
    n = faces.shape[0]
    for chunk in prange((n + SETUP_CHUNK - 1) // SETUP_CHUNK):
        _count_range(chunk * SETUP_CHUNK, min((chunk + 1) * SETUP_CHUNK, n), clip_pos, proj,
                     outcode, faces, width, height, cull_back, counts, clipped)


@njit
def _fill_range(f0, f1, clip_pos, proj, faces, width, height, counts, clipped, offsets,
                clip_offsets, tris, clip_bary):
    # clip_bary is tris.clip_bary passed on its own: written through the tuple inside prange,
    # the values were lost.
    fx, fy, z_plane, w_plane = tris.fx, tris.fy, tris.z_plane, tris.w_plane
    bbox, flags, face_out, clip_ref_out = tris.bbox, tris.flags, tris.face, tris.clip_ref
    for f in range(f0, f1):
        if counts[f] == 0:
            continue
        o = offsets[f]
        if not clipped[f]:
            _write(fx, fy, z_plane, w_plane, bbox, flags, face_out, clip_ref_out, o,
                   _vertex(proj, faces[f, 0]),
                   _vertex(proj, faces[f, 1]),
                   _vertex(proj, faces[f, 2]), f, -1, width, height)
            continue
        n, poly, bary = _clipped_face(clip_pos, faces, f)
        for k in range(n - 2):  # fan: the clipped polygon is convex
            ref = clip_offsets[f] + k
            for i, src in enumerate((0, k + 1, k + 2)):
                for j in range(3):
                    clip_bary[ref, i, j] = bary[src, j]
            _write(fx, fy, z_plane, w_plane, bbox, flags, face_out, clip_ref_out, o + k,
                   _project(poly, 0, width, height), _project(poly, k + 1, width, height),
                   _project(poly, k + 2, width, height), f, ref, width, height)


@njit_parallel
def _fill(clip_pos, proj, faces, width, height, counts, clipped, offsets, clip_offsets, tris,
          clip_bary):
    n = faces.shape[0]
    for chunk in prange((n + SETUP_CHUNK - 1) // SETUP_CHUNK):
        _fill_range(chunk * SETUP_CHUNK, min((chunk + 1) * SETUP_CHUNK, n), clip_pos, proj, faces,
                    width, height, counts, clipped, offsets, clip_offsets, tris, clip_bary)


# Below this, setup's arrays are allocated one by one: few pages to fault, and the views of one
# block cost more per frame (~45 us) than they save.
ONE_BLOCK_MIN_BYTES = 1 << 20


# Setup's block kept across frames (kept_setup_block), up to this size: a new block's pages
# are faulted in again by every frame that writes it (glibc hands large blocks back to the OS
# when freed).
KEPT_BLOCK_MAX_BYTES = 256 << 20
_kept = threading.local()


@contextlib.contextmanager
def kept_setup_block():
    """Within the block, the first setup_triangles on this thread carves its arrays from one
    block kept across blocks (where it is large enough: else a new one, kept if at most
    KEPT_BLOCK_MAX_BYTES), so a run of frames faults its pages in once; later calls inside (a
    render nested in the render, e.g. the error map's reference) allocate their own. Those
    arrays must not outlive the block. Nested blocks are part of the outer one."""
    if getattr(_kept, "open", False):
        yield
        return
    _kept.open = _kept.free = True
    try:
        yield
    finally:
        _kept.open = _kept.free = False


def _block(nbytes):
    """A uint8 array of nbytes: this thread's kept block if kept_setup_block lends it now."""
    if not getattr(_kept, "free", False):
        return np.empty(nbytes, np.uint8)
    _kept.free = False
    block = getattr(_kept, "block", None)
    if block is None or len(block) < nbytes:
        _kept.block = None  # (let go of the old one before taking the new)
        block = np.empty(nbytes, np.uint8)
        if nbytes <= KEPT_BLOCK_MAX_BYTES:
            _kept.block = block
    return block


def _one_block(specs):
    """Empty arrays of the given (shape, dtype), C-contiguous, as views of one allocation: large
    enough for numpy to ask for huge pages, so the fill faults in a few 2 MiB pages where the
    separate arrays (each below numpy's 4 MiB threshold) took thousands of 4 KiB ones (81,920
    faces: 2,121 faults per frame); the kept block where kept_setup_block lends it."""
    # Plain ints: numpy calls on these few numbers cost 30 times the allocation itself.
    sizes = [math.prod(shape) * np.dtype(dtype).itemsize for shape, dtype in specs]
    if sum(sizes) < ONE_BLOCK_MIN_BYTES:
        return [np.empty(shape, dtype) for shape, dtype in specs]
    # 64-byte offsets: every view aligned for its dtype, and no two arrays share a cache line.
    offsets = [0]
    for n in sizes:
        offsets.append(offsets[-1] + -(-n // 64) * 64)
    block = _block(offsets[-1] + 64)
    start = -block.ctypes.data % 64  # numpy aligns to 16 bytes only
    return [block[start + o:start + o + n].view(dtype).reshape(shape)
            for (shape, dtype), o, n in zip(specs, offsets, sizes)]


def setup_triangles(clip_pos, faces, width, height, cull_backfaces=False):
    """Triangles for an indexed mesh: clip_pos (V, 4) float64 homogeneous clip coordinates,
    faces (F, 3) int32. Faces that cannot cover a pixel centre are dropped here."""
    clip_pos = np.ascontiguousarray(clip_pos, np.float64)
    faces = np.ascontiguousarray(faces, np.int32)
    outcode = np.empty(len(clip_pos), np.uint16)
    counts = np.empty(len(faces), np.int64)
    clipped = np.empty(len(faces), np.bool_)
    # One chunk of faces: the serial range functions, no parallel launch (waking the worker
    # threads costs more than that much work).
    small = len(faces) <= SETUP_CHUNK
    # Every vertex classified, and projected once if inside the clip volume (faces share them).
    proj = np.empty((len(clip_pos), 4))
    _project_vertices(clip_pos, width, height, outcode, proj)
    if small:
        _count_range(0, len(faces), clip_pos, proj, outcode, faces, width, height,
                     bool(cull_backfaces), counts, clipped)
    else:
        _count(clip_pos, proj, outcode, faces, width, height, bool(cull_backfaces), counts,
               clipped)
    offsets = np.zeros(len(faces), np.int64)
    clip_offsets = np.zeros(len(faces), np.int64)
    if len(faces):
        np.cumsum(counts[:-1], out=offsets[1:])
        np.cumsum((counts * clipped)[:-1], out=clip_offsets[1:])
    total = int(counts.sum())
    n_clip = int((counts * clipped).sum())
    tris = Triangles(*_one_block([((total, 3), np.int32), ((total, 3), np.int32),
                                  ((total, 3), np.float64), ((total, 3, 3), np.float64),
                                  ((total, 4), np.int32), ((total,), np.uint8),
                                  ((total,), np.int32), ((total,), np.int32),
                                  ((n_clip, 3, 3), np.float64)]))
    if small:
        _fill_range(0, len(faces), clip_pos, proj, faces, width, height, counts, clipped, offsets,
                    clip_offsets, tris, tris.clip_bary)
    else:
        _fill(clip_pos, proj, faces, width, height, counts, clipped, offsets, clip_offsets, tris,
              tris.clip_bary)
    if cull_backfaces and n_clip:
        # Clipped pieces were counted before their orientation was known.
        keep = (tris.flags & FLAG_FRONT) != 0
        tris = tris._replace(**{k: getattr(tris, k)[keep] for k in
                                ("fx", "fy", "z_plane", "w_plane", "bbox", "flags", "face", "clip_ref")})
    return tris


@njit_parallel
def _bin_walk(bbox, tiles_x, slots, indices, fill, chunk):
    """Walk every chunk's triangles (`chunk` each) over the tiles their boxes touch,
    incrementing slots[chunk, tile]: with fill=False slots are the counts (from zero); with
    fill=True they are the write cursors (_bin_offsets) and each triangle is also written to
    indices."""
    for c in prange(slots.shape[0]):
        for t in range(c * chunk, min((c + 1) * chunk, bbox.shape[0])):
            if bbox[t, 0] > bbox[t, 2] or bbox[t, 1] > bbox[t, 3]:
                continue
            for ty in range(bbox[t, 1] // TILE, bbox[t, 3] // TILE + 1):
                for tx in range(bbox[t, 0] // TILE, bbox[t, 2] // TILE + 1):
                    k = ty * tiles_x + tx
                    if fill:
                        indices[slots[c, k]] = t
                    slots[c, k] += 1


@njit
def _bin_offsets(counts, offsets, cursor):
    """offsets (tiles + 1,): each tile's slice of the index list; cursor (chunks, tiles): where
    each chunk writes in it, chunks in order (so each tile's list stays in triangle order)."""
    n_chunks, n_tiles = counts.shape
    total = 0
    for k in range(n_tiles):
        offsets[k] = total
        for c in range(n_chunks):
            cursor[c, k] = total
            total += counts[c, k]
    offsets[n_tiles] = total


def bin_triangles(tris, width, height):
    """(offsets (tiles + 1,) int64, indices int32): the triangles touching each tile, in
    triangle order; tiles row-major, TILE pixels square."""
    tiles_x = (width + TILE - 1) // TILE
    n_tiles = tiles_x * ((height + TILE - 1) // TILE)
    n_chunks = max(1, -(-len(tris.face) // BIN_CHUNK))
    if n_chunks > 1:
        # As many chunks per thread, of equal size: 5 chunks on 2 threads took 3 chunks' time.
        threads = numba.get_num_threads()
        n_chunks = -(-n_chunks // threads) * threads
    chunk = max(1, -(-len(tris.face) // n_chunks))
    counts = np.zeros((n_chunks, n_tiles), np.int64)
    _bin_walk(tris.bbox, tiles_x, counts, np.empty(0, np.int32), False, chunk)
    offsets = np.empty(n_tiles + 1, np.int64)
    cursor = np.empty_like(counts)
    _bin_offsets(counts, offsets, cursor)
    indices = np.empty(offsets[-1], np.int32)
    _bin_walk(tris.bbox, tiles_x, cursor, indices, True, chunk)
    return offsets, indices


@njit
def _is_top_left(dx, dy):
    # For an edge of a clockwise (on screen, y down) triangle: a top edge is horizontal and runs
    # in +x, a left edge runs upwards (dy < 0).
    return (dy == 0 and dx > 0) or dy < 0


@njit
def edge_terms(x0, y0, x1, y1, x2, y2):
    """Per edge i (opposite corner i) of the triangle with fixed-point corners (int64): the
    edge function at pixel (0, 0)'s centre oriented so that inside is e_i >= 0, its step per
    pixel in x and in y, and the fill-rule bias (0 or -1); and the positive doubled area.
    Returns (e, sx, sy, bias, area), int64 tuples."""
    area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
    s = np.int64(1) if area > 0 else np.int64(-1)
    half = SUBPIXEL // 2
    # e_i(cx, cy) = dx_i (cy - ya) - dy_i (cx - xa) for the edge a -> b opposite corner i.
    dx0, dy0 = x2 - x1, y2 - y1
    dx1, dy1 = x0 - x2, y0 - y2
    dx2, dy2 = x1 - x0, y1 - y0
    e0 = s * (dx0 * (half - y1) - dy0 * (half - x1))
    e1 = s * (dx1 * (half - y2) - dy1 * (half - x2))
    e2 = s * (dx2 * (half - y0) - dy2 * (half - x0))
    # A counter-clockwise triangle is the clockwise one traversed backwards: flip each edge.
    b0 = 0 if _is_top_left(s * dx0, s * dy0) else -1
    b1 = 0 if _is_top_left(s * dx1, s * dy1) else -1
    b2 = 0 if _is_top_left(s * dx2, s * dy2) else -1
    return ((e0, e1, e2), (-s * dy0 * SUBPIXEL, -s * dy1 * SUBPIXEL, -s * dy2 * SUBPIXEL),
            (s * dx0 * SUBPIXEL, s * dx1 * SUBPIXEL, s * dx2 * SUBPIXEL),
            (np.int64(b0), np.int64(b1), np.int64(b2)), s * area)


@njit_inline
def edge_setup(tris, t):
    """edge_terms of raster triangle t."""
    return edge_terms(np.int64(tris.fx[t, 0]), np.int64(tris.fy[t, 0]),
                      np.int64(tris.fx[t, 1]), np.int64(tris.fy[t, 1]),
                      np.int64(tris.fx[t, 2]), np.int64(tris.fy[t, 2]))


@njit_inline
def raster_triangle(tris, t, tx0, ty0, tx1, ty1, zbuf, tbuf):
    """Depth-test triangle t into one tile's buffers (TILE * TILE, row-major from (tx0, ty0)):
    zbuf float64 depth, tbuf int32 raster triangle. Every pixel of the triangle's box in the
    tile is tested against the three integer edge functions (exact: the fill rule's bias
    included) in a branch-free loop that vectorises; solving each row's covered span exactly
    instead (a division and a correction per edge and row) cost more than testing the box's
    extra pixels, whose tiles are small."""
    px0 = max(tris.bbox[t, 0], tx0)
    px1 = min(tris.bbox[t, 2], tx1)
    py0 = max(tris.bbox[t, 1], ty0)
    py1 = min(tris.bbox[t, 3], ty1)
    if px0 > px1 or py0 > py1:
        return
    e, sx, sy, bias, _ = edge_setup(tris, t)
    zc, zx, zy = tris.z_plane[t, 0], tris.z_plane[t, 1], tris.z_plane[t, 2]
    t32 = np.int32(t)
    for py in range(py0, py1 + 1):
        # Edge values (plus the fill-rule bias) at (px0, py), as exact integers.
        v0 = e[0] + sx[0] * px0 + sy[0] * py + bias[0]
        v1 = e[1] + sx[1] * px0 + sy[1] * py + bias[1]
        v2 = e[2] + sx[2] * px0 + sy[2] * py + bias[2]
        z_row = zc + zy * py
        # (Unsigned indices: no negative-index branch in the loop.)
        row = np.uint64((py - ty0) * TILE - tx0 + px0)
        for i in range(px1 - px0 + 1):
            inside = (v0 + sx[0] * i >= 0) & (v1 + sx[1] * i >= 0) & (v2 + sx[2] * i >= 0)
            z = z_row + zx * (px0 + i)
            j = row + np.uint64(i)
            closer = inside & (z < zbuf[j])
            zbuf[j] = z if closer else zbuf[j]
            tbuf[j] = t32 if closer else tbuf[j]


@njit_inline
def _depth_floor(tris, t, px0, py0, px1, py1):
    """A lower bound on every depth raster_triangle computes for triangle t in the pixel box:
    depth is affine in the pixel indices, so its least value over the box is at a corner; the
    margin (1e-14 of the terms' size, some 50 times their rounding) covers how the rasterizer
    and this sum round."""
    zc, zx, zy = tris.z_plane[t, 0], tris.z_plane[t, 1], tris.z_plane[t, 2]
    ax0, ax1, ay0, ay1 = zx * px0, zx * px1, zy * py0, zy * py1
    size = abs(zc) + max(abs(ax0), abs(ax1)) + max(abs(ay0), abs(ay1))
    return zc + min(ax0, ax1) + min(ay0, ay1) - 1e-14 * size


@njit_inline
def _deepest(zbuf, columns, rows):
    """The largest depth in the tile's buffer over its pixels in the frame (+inf if any pixel
    is still uncovered)."""
    deepest = -np.inf
    for r in range(rows):
        for c in range(columns):
            deepest = max(deepest, zbuf[r * TILE + c])
    return deepest


@njit_no_nrt
def raster_tile(tris, offsets, indices, tile, tiles_x, width, height, zbuf, tbuf):
    """Depth-test tile `tile`'s binned triangles into its buffers (zbuf float64 depth, tbuf
    int32 raster triangle, TILE * TILE each, cleared here; raster_triangle): the front-facing
    ones first, then the back-facing ones, each in triangle order. A back face whose depth
    bound (_depth_floor) lies at or beyond the deepest depth of a fully covered tile fails the
    depth test at every pixel, so it is skipped whole: the hidden far side of a closed mesh
    costs a bound per triangle instead of its spans. The order also decides ties of equal
    depth: a front face wins over a back face. Returns the tile's first pixel and size in the
    frame (x0, y0, columns, rows)."""
    tx0 = (tile % tiles_x) * TILE
    ty0 = (tile // tiles_x) * TILE
    tx1 = min(tx0 + TILE, width) - 1
    ty1 = min(ty0 + TILE, height) - 1
    for i in range(TILE * TILE):
        zbuf[i] = np.inf
        tbuf[i] = -1
    first, last = offsets[tile], offsets[tile + 1]
    deepest = np.inf
    # Pass 0 the front faces, pass 1 the back faces: one call site of the inlined
    # raster_triangle (a second copy added about 40% to this kernel's compile time).
    for back_pass in range(2):
        backs = 0
        for k in range(first, last):
            t = indices[k]
            front = (tris.flags[t] & FLAG_FRONT) != 0
            if back_pass == 0 and not front:
                backs += 1
                continue
            if back_pass == 1:
                if front:
                    continue
                if deepest < np.inf:
                    px0 = max(tris.bbox[t, 0], tx0)
                    px1 = min(tris.bbox[t, 2], tx1)
                    py0 = max(tris.bbox[t, 1], ty0)
                    py1 = min(tris.bbox[t, 3], ty1)
                    if (px0 > px1 or py0 > py1
                            or _depth_floor(tris, t, px0, py0, px1, py1) >= deepest):
                        continue
            raster_triangle(tris, t, tx0, ty0, tx1, ty1, zbuf, tbuf)
        if back_pass == 0:
            if backs == 0:
                break
            # Depths only decrease from here on, so the bound stays valid while back faces
            # are drawn.
            deepest = _deepest(zbuf, tx1 - tx0 + 1, ty1 - ty0 + 1)
    return tx0, ty0, tx1 - tx0 + 1, ty1 - ty0 + 1


@njit_inline
def perspective_bary(tris, t, px, py):
    """Perspective-correct barycentrics (of the raster triangle's corners) at pixel (px, py)."""
    wp = tris.w_plane
    q1 = wp[t, 0, 0] + wp[t, 0, 1] * px + wp[t, 0, 2] * py
    q2 = wp[t, 1, 0] + wp[t, 1, 1] * px + wp[t, 1, 2] * py
    w = wp[t, 2, 0] + wp[t, 2, 1] * px + wp[t, 2, 2] * py
    # 1/w > 0 at every corner and the l_i >= 0 at a covered pixel, so W > 0.
    inv = 1.0 / w
    b1 = q1 * inv
    b2 = q2 * inv
    return 1.0 - b1 - b2, b1, b2


@njit_inline
def source_bary(tris, t, px, py):
    """(s0, s1, s2): pixel (px, py)'s barycentrics in raster triangle t's source face (a
    clipped piece composes its corners' barycentrics). Floats only: a mixed int/float tuple
    made this several times slower when inlined."""
    b0, b1, b2 = perspective_bary(tris, t, px, py)
    c = tris.clip_ref[t]
    if c < 0:
        return b0, b1, b2
    sb = tris.clip_bary
    return (b0 * sb[c, 0, 0] + b1 * sb[c, 1, 0] + b2 * sb[c, 2, 0],
            b0 * sb[c, 0, 1] + b1 * sb[c, 1, 1] + b2 * sb[c, 2, 1],
            b0 * sb[c, 0, 2] + b1 * sb[c, 1, 2] + b2 * sb[c, 2, 2])


@njit
def _visibility_tile(tile, tris, offsets, indices, tiles_x, width, height, face_out, b1_out,
                     b2_out, depth_out):
    zbuf = np.empty(TILE * TILE)
    tbuf = np.empty(TILE * TILE, np.int32)
    tx0, ty0, columns, rows = raster_tile(tris, offsets, indices, tile, tiles_x, width, height,
                                          zbuf, tbuf)
    for py in range(ty0, ty0 + rows):
        for px in range(tx0, tx0 + columns):
            i = (py - ty0) * TILE + (px - tx0)
            t = tbuf[i]
            if t < 0:
                face_out[py, px] = -1
                b1_out[py, px] = 0.0
                b2_out[py, px] = 0.0
                depth_out[py, px] = np.inf
                continue
            _, s1, s2 = source_bary(tris, t, px, py)
            face_out[py, px] = tris.face[t]
            b1_out[py, px] = s1
            b2_out[py, px] = s2
            depth_out[py, px] = zbuf[i]


@njit_parallel
def _visibility_tiles(tris, offsets, indices, tiles_x, width, height, face_out, b1_out,
                      b2_out, depth_out):
    # One call per tile: the per-pixel helpers are inlined into the tile function, which
    # numba's parallel array analysis cannot do inside a prange body.
    for tile in prange(offsets.shape[0] - 1):
        _visibility_tile(tile, tris, offsets, indices, tiles_x, width, height, face_out, b1_out,
                         b2_out, depth_out)


def rasterize(tris, width, height, bins=None):
    """VisBuffer of Triangles (for outputs that need it and for tests; colour renders shade
    each tile directly, tiles.py)."""
    if bins is None:
        bins = bin_triangles(tris, width, height)
    vis = VisBuffer(np.empty((height, width), np.int32), np.empty((height, width), np.float32),
                    np.empty((height, width), np.float32), np.empty((height, width), np.float32))
    _visibility_tiles(tris, bins[0], bins[1], (width + TILE - 1) // TILE, width, height, *vis)
    return vis
