"""Render the frame tile by tile: rasterize a tile's triangles into a tile-sized z-buffer, then
shade each visible pixel once and write the finished colour.

The tile's depth and triangle buffers (TILE x TILE) stay in the core's cache, no frame-sized
visibility buffer is written or read back unless an output asks for it (raster.rasterize), and
hidden fragments are never shaded (deferred shading per tile).
"""
import contextlib
import threading
from typing import NamedTuple

import numba
import numpy as np

from ..jit import fetch_add, njit, njit_argument, njit_inline, njit_no_nrt, on_threads
from .attributes import PHONG_ROWS, colour_planes, phong_planes
from .lighting import (MAT_TWO_SIDED, TERMS_AMBIENT, TERMS_DIFFUSE, TERMS_SPECULAR,
                       with_specular_cutoffs)
from .pixels import (MODE_FLAT, MODE_GOURAUD, MODE_HYBRID, MODE_PHONG, add_ambient, add_light,
                     add_specular, barycentrics, compose_clipped, face_of_pixels, flat_colours,
                     hybrid_base, interpolate_colours, interpolate_normals, interpolate_points,
                     material_runs, phong_inputs, plane_colour, plane_colours, write_pixels)
from .raster import TILE, bin_triangles, raster_tile
from .stream import store_fence, stream_copy

# Tiles per call of the chunk function (the arrays are passed once per call).
TILES_PER_CALL = 8
# Frames of at least this many bytes get their background with streaming stores (stream.py):
# well past the last-level cache, a frame's lines would be evicted before anything reads them
# again, and plain stores would read each line first.
STREAM_BYTES = 16 << 20


@njit
def background_band(ty, offsets, tiles_x, width, height, row_bg, stream, flat):
    """Write the background over the empty tiles (no triangle binned) of tile row ty, in the
    frame's flat view (x-major RGB): each pixel row's run of empty tiles is one contiguous copy
    from row_bg (>= 3 * width float32, the background repeated). A plain copy loop vectorises
    (three strided stores per pixel did not), and runs as long as the frame's rows keep the
    stores sequential. stream: streaming stores (stream.py; frames much larger than the
    cache)."""
    first = ty * tiles_x
    for py in range(ty * TILE, min((ty + 1) * TILE, height)):
        tx = 0
        while tx < tiles_x:
            if offsets[first + tx] != offsets[first + tx + 1]:
                tx += 1
                continue
            end = tx + 1
            while end < tiles_x and offsets[first + end] == offsets[first + end + 1]:
                end += 1
            x0 = tx * TILE
            count = np.uint64(3 * (min(end * TILE, width) - x0))
            # Unsigned indices: no negative-index wraparound branch in the copy loop.
            base = np.uint64(3 * (py * width + x0))
            if stream:
                stream_copy(flat, base, row_bg, count)
            else:
                for i in range(count):
                    flat[base + i] = row_bg[i]
            tx = end
    if stream:
        store_fence()


@njit
def raster_chunk(chunk, tris, offsets, indices, tiles_x, width, height, background, out,
                 tile_covered, zbuf, tbuf, xy, tri):
    """Rasterize the chunk's non-empty tiles one by one into a tile z-buffer (zbuf float64,
    tbuf int32, TILE * TILE each) and list the visible pixels: xy (2, >= n) and raster
    triangle tri (n). Returns n. Writes the background (its first 3 values, float32) at these
    tiles' pixels where nothing is drawn (so each pixel is written once; empty tiles are
    background_band's)."""
    n = 0
    first = chunk * TILES_PER_CALL
    for tile in range(first, min(first + TILES_PER_CALL, offsets.shape[0] - 1)):
        if offsets[tile] == offsets[tile + 1]:
            continue
        tx0, ty0, columns, rows = raster_tile(tris, offsets, indices, tile, tiles_x, width,
                                              height, zbuf, tbuf)
        covered = _list_visible(tbuf, tx0, ty0, columns, rows, n, xy, tri)
        if covered < columns * rows:
            _tile_background(tbuf, tx0, ty0, columns, rows, background, out)
        tile_covered[tile] = covered
        n += covered
    return n


@njit
def shade_chunk_planes(chunk, tris, offsets, indices, tiles_x, width, height, background, out,
                       tile_covered, zbuf, tbuf, planes):
    """Gouraud from colour planes (attributes.colour_planes), tile by tile from the tile's
    buffers straight into the frame: raster_chunk, shade_gouraud's plane path and write_pixels
    in one, with no pixel list, colour buffer or scattered store. The same values, bit for
    bit. Returns the chunk's count of non-finite pixels."""
    bad = 0
    first = chunk * TILES_PER_CALL
    for tile in range(first, min(first + TILES_PER_CALL, offsets.shape[0] - 1)):
        if offsets[tile] == offsets[tile + 1]:
            continue
        tx0, ty0, columns, rows = raster_tile(tris, offsets, indices, tile, tiles_x, width,
                                              height, zbuf, tbuf)
        covered, tile_bad = _shade_tile_planes(tbuf, tx0, ty0, columns, rows, tris.w_plane,
                                               planes, background, out)
        tile_covered[tile] = covered
        bad += tile_bad
    return bad


@njit_no_nrt
def _shade_tile_planes(tbuf, tx0, ty0, columns, rows, w_plane, planes, background, out):
    """(covered, non-finite) pixels of one tile: each drawn pixel's colour from its triangle's
    colour planes (pixels.plane_colour) stored in the frame, the background
    elsewhere."""
    bg0, bg1, bg2 = background[0], background[1], background[2]
    covered = 0
    bad = 0
    for r in range(rows):
        py = np.uint64(ty0 + r)  # (unsigned indices: no negative-index branches)
        y = np.float64(ty0 + r)
        for i in range(columns):
            px = np.uint64(tx0 + i)
            t = tbuf[r * TILE + i]
            drawn = t >= 0
            # Both sides computed and selected, so the loop has no branch (the background
            # side reads triangle 0's planes, which every drawn tile has).
            red, green, blue = plane_colour(w_plane, planes, np.uint64(t if drawn else 0),
                                            np.float64(tx0 + i), y)
            covered += 1 if drawn else 0
            bad += 0 if (not drawn or abs(red) + abs(green) + abs(blue) < np.inf) else 1
            out[py, px, 0] = red if drawn else bg0
            out[py, px, 1] = green if drawn else bg1
            out[py, px, 2] = blue if drawn else bg2
    return covered, bad


@njit_no_nrt
def _list_visible(tbuf, tx0, ty0, columns, rows, n, xy, tri):
    """Append the tile's drawn pixels (tbuf >= 0), row by row, to xy and tri from index n;
    returns how many. Branch-free: every pixel is written at the next free index, which only
    a drawn one then takes (so partly covered tiles cost no mispredictions), through unsigned
    indices (no negative-index wraparound code)."""
    k = np.uint64(n)
    for r in range(rows):
        py = np.int32(ty0 + r)
        base = np.uint64(r * TILE)
        for i in range(columns):
            t = tbuf[base + np.uint64(i)]
            xy[0, k] = np.int32(tx0 + i)
            xy[1, k] = py
            tri[k] = t
            k += np.uint64(1) if t >= 0 else np.uint64(0)
    return np.int64(k) - n


@njit_no_nrt
def _tile_background(tbuf, tx0, ty0, columns, rows, background, out):
    """The background (float32, its first 3 values) at the tile's pixels nothing covers."""
    bg0, bg1, bg2 = background[0], background[1], background[2]
    for r in range(rows):
        for i in range(columns):
            if tbuf[r * TILE + i] < 0:
                out[ty0 + r, tx0 + i, 0] = bg0
                out[ty0 + r, tx0 + i, 1] = bg1
                out[ty0 + r, tx0 + i, 2] = bg2


CHUNK_PIXELS = TILES_PER_CALL * TILE * TILE


class PixelScratch(NamedTuple):
    """One thread's working buffers for the tile pass (views of its two blocks, scratch_views),
    rows of N = SCRATCH_ROW >= CHUNK_PIXELS."""
    zbuf: np.ndarray     # (TILE * TILE,) float64: the tile's depths
    tbuf: np.ndarray     # (TILE * TILE,) int32: the tile's raster triangles
    xy: np.ndarray       # (2, N) int32: the listed pixels
    tri: np.ndarray      # (N,) int32: their raster triangles
    fms: np.ndarray      # (3, N) int32: face, material, side (pixels.face_of_pixels)
    rgb: np.ndarray      # (3, N) float64: the pixels' colours
    bary: np.ndarray     # (3, N) float64: barycentrics
    points: np.ndarray   # (6, N) float64: position and V (pixels.interpolate_points)
    nrm: np.ndarray      # (3, N) float64: unit normals
    ndh: np.ndarray      # (N,) float64: one light's N.H (pixels.add_light)
    runs: np.ndarray     # (N,) int32: where each run of one material starts (pixels.material_runs)


# A row of a thread's buffers: CHUNK_PIXELS plus 3 cache lines. At exactly CHUNK_PIXELS a
# float64 row is 64 KiB, so the rows a pixel pass reads and writes together (rgb, normal and
# position components) all map to the same L1 cache sets and evict each other.
SCRATCH_ROW = CHUNK_PIXELS + 24
# A thread's two blocks: float64 zbuf, rgb, bary, points, nrm, ndh; int32 tbuf, xy, tri, fms,
# runs.
SCRATCH_FLOATS = TILE * TILE + 16 * SCRATCH_ROW
SCRATCH_INTS = TILE * TILE + 7 * SCRATCH_ROW


@njit
def scratch_views(floats, ints):
    """A thread's PixelScratch: views of its blocks (SCRATCH_FLOATS float64, SCRATCH_INTS
    int32), rows SCRATCH_ROW long."""
    n = SCRATCH_ROW
    z = TILE * TILE
    return PixelScratch(floats[:z], ints[:z], ints[z:z + 2 * n].reshape((2, n)),
                        ints[z + 2 * n:z + 3 * n], ints[z + 3 * n:z + 6 * n].reshape((3, n)),
                        floats[z:z + 3 * n].reshape((3, n)),
                        floats[z + 3 * n:z + 6 * n].reshape((3, n)),
                        floats[z + 6 * n:z + 12 * n].reshape((6, n)),
                        floats[z + 12 * n:z + 15 * n].reshape((3, n)),
                        floats[z + 15 * n:z + 16 * n], ints[z + 6 * n:z + 7 * n])


# Attribute planes pay off when a triangle covers this many pixels of the frame on average
# (building them costs about as much per triangle as vertex look-ups cost per 5 pixels); for
# denser meshes the pixels read their face's vertices instead (the *_VERTICES kernels).
PIXELS_PER_TRIANGLE_FOR_PLANES = 5


def vertex_path(n_triangles, width, height):
    """Whether a frame of n_triangles (after culling and clipping) at width x height shades from
    the faces' vertices rather than from attribute planes."""
    return n_triangles * PIXELS_PER_TRIANGLE_FOR_PLANES > width * height


@njit
def _tiles(thread, shade, terms, tris, offsets, indices, tiles_x, width, height, surface, planes,
           mat, light, ambient, eye, row_bg, stream, busy, out, tile_covered, chunk_bad, floats,
           ints, handed):
    """The tile pass: the background (row_bg, background_band) over every empty tile, a band
    of tile rows at a time, and each chunk of tiles in busy (the chunks some triangle
    touches) rasterized, its visible pixels listed, shaded by `shade` (a mode's shade_*
    function, SHADE) and written: every pixel of the frame once, each thread taking rows, then
    chunks, as they come (_next_item), in its own buffers (scratch_views of its blocks; floats
    and ints: a block per thread, pixel_scratch). Numba compiles this kernel once per shade
    function it is given (each compiled function is a type of its own), so a render compiles
    its own mode's pixel passes only (jit.njit_argument keeps that in the disk cache).
    tile_covered (tiles,), chunk_bad (chunks,) int64, zero on entry: covered and non-finite
    pixels. thread: this worker's index (its scratch blocks), one of the threads jit.on_threads
    runs; handed (2,) int64, zero on entry: the work items handed out so far."""
    flat = out.reshape(-1)
    mine = scratch_views(floats[thread], ints[thread])
    xy = mine.xy
    tri = mine.tri
    _background_rows(handed, offsets, tiles_x, width, height, row_bg, stream, flat)
    j = _next_item(handed, 1, busy.shape[0])
    while j >= 0:
        chunk = busy[j]
        n = raster_chunk(chunk, tris, offsets, indices, tiles_x, width, height, row_bg, out,
                         tile_covered, mine.zbuf, mine.tbuf, xy, tri)
        if n:
            rgb = shade(terms, n, xy, tri, tris, surface, planes, mat, light, ambient, eye, mine)
            chunk_bad[chunk] = write_pixels(n, xy, rgb, out)
        j = _next_item(handed, 1, busy.shape[0])


@njit
def _background_rows(handed, offsets, tiles_x, width, height, row_bg, stream, flat):
    """This thread's share of the background: tile rows (background_band) as they come
    (_next_item, kind 0), until all are handed out."""
    rows = (offsets.shape[0] - 1) // tiles_x
    ty = _next_item(handed, 0, rows)
    while ty >= 0:
        background_band(ty, offsets, tiles_x, width, height, row_bg, stream, flat)
        ty = _next_item(handed, 0, rows)


@njit_inline
def _next_item(handed, kind, count):
    """The next of `count` work items of kind `kind` (0: background rows, 1: busy chunks) for
    this thread, first come first served, or -1 when all are handed out. Threads take items one
    at a time from an atomic counter (jit.fetch_add) rather than from Numba's dynamic
    scheduling, whose hand-out takes a lock: with OMP_WAIT_POLICY=PASSIVE (the command's
    setting) a thread waiting for it sleeps and is woken, which cost a 3840x2160 Phong tile pass
    on 2 threads a fifth of its time. Both kinds in one pass (jit.on_threads), with no barrier
    between them: they write disjoint pixels."""
    item = fetch_add(handed, kind, 1)
    return item if item < count else -1


@njit
def _tiles_colour_planes(thread, tris, offsets, indices, tiles_x, width, height, planes, row_bg,
                         stream, busy, out, tile_covered, chunk_bad, floats, ints, handed):
    """_tiles for Gouraud from colour planes: shade_chunk_planes, with no pixel list; its work
    handed out as _tiles hands out its own."""
    flat = out.reshape(-1)
    mine = scratch_views(floats[thread], ints[thread])
    _background_rows(handed, offsets, tiles_x, width, height, row_bg, stream, flat)
    j = _next_item(handed, 1, busy.shape[0])
    while j >= 0:
        chunk = busy[j]
        chunk_bad[chunk] = shade_chunk_planes(chunk, tris, offsets, indices, tiles_x, width,
                                              height, row_bg, out, tile_covered, mine.zbuf,
                                              mine.tbuf, planes)
        j = _next_item(handed, 1, busy.shape[0])


# The pixel pass of each mode (Mode.pixel_kernel): (3, >= n) float64 linear RGB of the visible
# pixels xy, tri (raster_chunk's list), in this thread's buffers (scratch: PixelScratch). One
# signature for all, as _tiles calls them; planes are the attribute planes the mode reads (attributes.py), or
# empty: the face's vertices instead.

@njit_argument
def shade_flat(terms, n, xy, tri, tris, surface, planes, mat, light, ambient, eye, scratch):
    """The face's colour."""
    fms = scratch.fms
    face_of_pixels(n, tri, tris.face, tris.flags, surface.face_material, mat, fms)
    rgb = scratch.rgb
    flat_colours(n, fms, surface.face_rgb, rgb)
    return rgb


@njit_argument
def shade_gouraud(terms, n, xy, tri, tris, surface, planes, mat, light, ambient, eye, scratch):
    """Vertex colours interpolated: from the colour planes (no barycentrics, no vertex
    look-ups), else from barycentrics and the face's vertex colours."""
    rgb = scratch.rgb
    if planes.shape[0] > 0:
        plane_colours(n, xy, tri, tris.w_plane, planes, rgb)
        return rgb
    fms = scratch.fms
    face_of_pixels(n, tri, tris.face, tris.flags, surface.face_material, mat, fms)
    bary = _barycentrics(n, xy, tri, tris, scratch.bary)
    interpolate_colours(n, fms, bary, surface.faces, surface.vertex_rgb, rgb)
    return rgb


@njit_argument
def shade_phong(terms, n, xy, tri, tris, surface, planes, mat, light, ambient, eye, scratch):
    """Position and normal interpolated (from the planes, else from barycentrics and the
    face's vertices) and lit per pixel."""
    fms = scratch.fms
    face_of_pixels(n, tri, tris.face, tris.flags, surface.face_material, mat, fms)
    view = scratch.points
    nrm = scratch.nrm
    if planes.shape[0] > 0:
        phong_inputs(n, xy, tri, tris.w_plane, planes, eye, view, nrm)
    else:
        bary = _barycentrics(n, xy, tri, tris, scratch.bary)
        interpolate_points(n, fms, bary, surface.faces, surface.positions, eye, view)
        interpolate_normals(n, fms, bary, surface.faces, surface.normals, surface.face_normal,
                            nrm)
    rgb = scratch.rgb
    _zero_colours(n, rgb)
    runs = scratch.runs
    n_runs = material_runs(n, fms, runs)
    if (terms & TERMS_AMBIENT) != 0:
        add_ambient(n_runs, runs, fms, mat, ambient, rgb)
    _light_pixels(n_runs, runs, terms, False, fms, nrm, view, mat, light, surface.face_flag,
                  rgb, scratch.ndh)
    return rgb


@njit_argument
def shade_hybrid(terms, n, xy, tri, tris, surface, planes, mat, light, ambient, eye, scratch):
    """Gouraud, with hybrid's ambient + diffuse and a per-pixel specular term on flagged
    faces."""
    fms = scratch.fms
    face_of_pixels(n, tri, tris.face, tris.flags, surface.face_material, mat, fms)
    bary = _barycentrics(n, xy, tri, tris, scratch.bary)
    rgb = scratch.rgb
    interpolate_colours(n, fms, bary, surface.faces, surface.vertex_rgb, rgb)
    hybrid_base(n, fms, bary, surface.faces, surface.face_flag, surface.base_rgb, rgb)
    if (terms & TERMS_SPECULAR) != 0:
        view = scratch.points
        nrm = scratch.nrm
        interpolate_points(n, fms, bary, surface.faces, surface.positions, eye, view)
        interpolate_normals(n, fms, bary, surface.faces, surface.normals, surface.face_normal,
                            nrm)
        runs = scratch.runs
        _light_pixels(material_runs(n, fms, runs), runs, terms, True, fms, nrm, view, mat,
                      light, surface.face_flag, rgb, scratch.ndh)
    return rgb


# Each mode's pixel pass, by Mode.pixel_kernel.
SHADE = {MODE_FLAT: shade_flat, MODE_GOURAUD: shade_gouraud, MODE_PHONG: shade_phong,
         MODE_HYBRID: shade_hybrid}


@njit
def _zero_colours(n, rgb):
    for c in range(3):
        for k in range(n):
            rgb[c, k] = 0.0


@njit
def _barycentrics(n, xy, tri, tris, bary):
    """bary (3, >= n): barycentrics of the pixels in their source face (clipped pieces
    composed); returns bary."""
    barycentrics(n, xy, tri, tris.w_plane, bary)
    compose_clipped(n, tri, tris.clip_ref, tris.clip_bary, bary)
    return bary


@njit
def _light_pixels(n_runs, runs, terms, hybrid, fms, nrm, view, mat, light, face_flag, rgb, ndh):
    """Per-pixel lighting of rgb: every light's diffuse (Phong) and specular terms, as the
    TERMS_* mask says; hybrid: the specular term only, on flagged faces only. runs: the
    pixels' runs of one material (pixels.material_runs); ndh: (>= n) float64 scratch."""
    with_diffuse = (terms & TERMS_DIFFUSE) != 0 and not hybrid
    with_specular = (terms & TERMS_SPECULAR) != 0
    if not (with_diffuse or with_specular):
        return
    for j in range(light.shape[0]):
        add_light(n_runs, runs, fms, nrm, view, mat, light, j, with_diffuse, with_specular,
                  face_flag, hybrid, rgb, ndh)
        if with_specular:
            add_specular(n_runs, runs, fms, ndh, mat, light, j, rgb)


def _pixel_pass(mode, dense, tris, surface, mat):
    """(shade function, the attribute planes it reads (attributes.py), or empty) for shading
    mode `mode` (MODE_*); dense: the mesh is dense enough for the vertex path."""
    shade = SHADE[mode]
    none = np.zeros((0, 3, 3))
    if dense or mode not in (MODE_GOURAUD, MODE_PHONG):
        return shade, none
    two_sided = mat[:, MAT_TWO_SIDED] != 0.0
    if mode == MODE_GOURAUD:
        return shade, colour_planes(
            tris, surface.faces, surface.face_material, two_sided, surface.vertex_rgb,
            _planes_buffer(len(tris.face), 3))
    return shade, phong_planes(
        tris, surface.faces, surface.face_material, two_sided, surface.positions,
        surface.normals, surface.face_normal, _planes_buffer(len(tris.face), PHONG_ROWS))


# The attribute planes are rebuilt every frame. Written into a new array each time, their
# kernel first touched its pages: for 81,920 triangles at 3840x2160 phong on 2 threads, 12-18 ms
# (292 page faults) against 4 ms into a buffer kept from the last frame. One buffer per thread
# (renders on several threads must not share one), kept up to PLANES_KEEP_BYTES; render_image
# is done with it before it returns.
PLANES_KEEP_BYTES = 256 << 20
# Gouraud from planes needs no pixel list (shade_chunk_planes); off only for the tests'
# comparison with the list, shade and write passes.
DIRECT_PLANES = True
_scratch = threading.local()


# The tile pass's buffers, kept across renders. Allocated per chunk instead, they made glibc's
# malloc map and return their pages over and over once it trimmed its heap, so whether a frame
# paid a page fault per buffer page and chunk depended on the process's allocation history
# (figures in the commit that brought these buffers). One pair of blocks per
# thread, each its own allocation: views of one shared block would share its reference count,
# which every call passing a buffer updates atomically, and two threads updating one count
# cost the second thread most of its speed-up.


def pixel_scratch():
    """(floats, ints): a float64 block of SCRATCH_FLOATS and an int32 block of SCRATCH_INTS
    for each thread Numba may start (numba.config.NUMBA_NUM_THREADS: a team never has more),
    kept for this (Python) thread's renders, which are done with them before they return."""
    scratch = getattr(_scratch, "pixels", None)
    threads = numba.config.NUMBA_NUM_THREADS
    if scratch is None or len(scratch[0]) != threads:
        scratch = _scratch.pixels = (tuple(np.empty(SCRATCH_FLOATS) for _ in range(threads)),
                                     tuple(np.empty(SCRATCH_INTS, np.int32)
                                           for _ in range(threads)))
    return scratch


def _planes_buffer(n, rows):
    """A (n, rows, 3) float64 C-contiguous array, this thread's kept buffer where it fits."""
    need = n * rows * 3
    buffer = getattr(_scratch, "planes", None)
    if buffer is None or buffer.size < need:
        buffer = np.empty(need)
        if buffer.nbytes <= PLANES_KEEP_BYTES:
            _scratch.planes = buffer
    return buffer[:need].reshape(n, rows, 3)


def tile_kernel(mode, vertices):
    """The tile kernel render_image calls for pixel pass `mode` (MODE_*) from the faces'
    vertices (or with no triangle) or from attribute planes: _tiles_colour_planes, or _tiles
    (given SHADE[mode])."""
    return _tiles_colour_planes if DIRECT_PLANES and mode == MODE_GOURAUD and not vertices \
        else _tiles


@contextlib.contextmanager
def tile_kernels_after(wait):
    """Within the block, this thread's next tile pass calls wait() just before its tile
    kernel: warmup.warm_up waits there for a child process compiling that kernel into the disk
    cache, having compiled every kernel before it meanwhile."""
    _scratch.gate = wait
    try:
        yield
    finally:
        _scratch.gate = None


def render_image(mode, tris, width, height, surface, materials, lights, ambient, eye, terms,
                 background, bins=None, out=None):
    """((H, W, 3) float32 linear RGB, covered pixel count, non-finite pixel count).

    mode: pixels.MODE_*; materials, lights: lighting.py's tables (the specular cutoffs are
    filled here); out: an (H, W, 3) float32 C-contiguous array to render into (a frame buffer
    reused across frames saves the page faults of a new one)."""
    if bins is None:
        bins = bin_triangles(tris, width, height)
    offsets, indices = bins
    tiles_x = (width + TILE - 1) // TILE
    bg = np.asarray(background, np.float64).astype(np.float32)
    if out is None:
        # Not np.zeros on a black background, to skip writing it: the pages would then be
        # faulted in by whatever reads the frame next (the 8-bit encode), one 4 KiB zero page
        # at a time, which cost more than writing them here.
        out = np.empty((height, width, 3), np.float32)
    elif out.shape != (height, width, 3) or out.dtype != np.float32 or not out.flags.c_contiguous:
        raise ValueError(f"out must be a C-contiguous ({height}, {width}, 3) float32 array")
    row_bg = np.empty((width, 3), np.float32)
    row_bg[:] = bg
    row_bg = row_bg.reshape(-1)
    n_tiles = len(offsets) - 1
    covered = np.zeros(n_tiles, np.int64)
    # The chunks some triangle touches: only these are rasterized (an empty chunk would cost
    # its scheduling alone).
    n_chunks = -(-n_tiles // TILES_PER_CALL)
    edges = offsets[np.minimum(np.arange(n_chunks + 1) * TILES_PER_CALL, n_tiles)]
    busy = np.flatnonzero(edges[1:] != edges[:-1])
    bad = np.zeros(n_chunks, np.int64)
    handed = np.zeros(2, np.int64)
    # One worker iteration per thread (the items are handed out inside, _next_item).
    workers = numba.get_num_threads()
    mat = with_specular_cutoffs(materials, lights)
    dense = vertex_path(len(tris.face), width, height)
    shade, planes = _pixel_pass(mode, dense, tris, surface, mat)
    stream = out.nbytes >= STREAM_BYTES
    floats, ints = pixel_scratch()
    gate = getattr(_scratch, "gate", None)
    if gate is not None:
        _scratch.gate = None
        gate()
    if tile_kernel(mode, planes.shape[0] == 0) is _tiles_colour_planes:
        on_threads(_tiles_colour_planes, workers, tris, offsets, indices, tiles_x, width, height,
                   planes, row_bg, stream, busy, out, covered, bad, floats, ints, handed)
    else:
        on_threads(_tiles, workers, shade, int(terms), tris, offsets, indices, tiles_x, width,
                   height, surface, planes, mat, np.ascontiguousarray(lights, np.float64),
                   np.ascontiguousarray(ambient, np.float64),
                   np.ascontiguousarray(eye, np.float64), row_bg, stream, busy, out, covered,
                   bad, floats, ints, handed)
    return out, int(covered.sum()), int(bad.sum())
