"""Render the frame tile by tile: rasterize a tile's triangles into a tile-sized z-buffer, then
shade each visible pixel once and write the finished colour.

The tile's depth and triangle buffers (TILE x TILE) stay in the core's cache, no frame-sized
visibility buffer is written or read back unless an output asks for it (raster.rasterize), and
hidden fragments are never shaded (deferred shading per tile).
"""
import numpy as np
from numba import prange

from ..jit import njit, njit_parallel
from .attributes import colour_planes, phong_planes
from .lighting import (MAT_TWO_SIDED, TERMS_AMBIENT, TERMS_DIFFUSE, TERMS_SPECULAR,
                       with_specular_cutoffs)
from .pixels import (MODE_FLAT, MODE_GOURAUD, MODE_HYBRID, add_ambient, add_light, add_specular,
                     barycentrics, compose_clipped, face_of_pixels, flat_colours, hybrid_base,
                     interpolate_colours, interpolate_normals, interpolate_points, phong_inputs,
                     plane_colours, write_pixels)
from .raster import TILE, bin_triangles, raster_triangle, set_tile_chunks
from .stream import store_fence, stream_copy

# Tiles per call of the chunk function (a row of tiles' worth: the buffers are allocated and
# the arrays passed once per call), and chunks handed to a thread at a time.
TILES_PER_CALL = 8
CHUNKS_PER_THREAD_GRAB = 1
# Frames of at least this many bytes get their background with streaming stores (stream.py):
# well past the last-level cache, a frame's lines would be evicted before anything reads them
# again, and plain stores would read each line first.
STREAM_BYTES = 16 << 20


@njit
def background_tiles(first, last, tiles_x, width, height, row_bg, stream, flat):
    """Write the background over tiles first..last-1 (consecutive in row-major order) of the
    frame's flat view (x-major RGB): per tile row of the run, each pixel row's span is one
    contiguous copy from row_bg (>= 3 * TILE * (last - first) float32, the background
    repeated). A plain copy loop vectorises (three strided stores per pixel did not), and one
    long span per row instead of one per tile keeps the stores sequential. stream: write with
    streaming stores (stream.py; for frames much larger than the cache)."""
    tile = first
    while tile < last:
        ty = tile // tiles_x
        end = min(last, (ty + 1) * tiles_x)
        x0 = (tile % tiles_x) * TILE
        x1 = min(((end - 1) % tiles_x + 1) * TILE, width)
        count = np.uint64(3 * (x1 - x0))
        for py in range(ty * TILE, min((ty + 1) * TILE, height)):
            # Unsigned indices: no negative-index wraparound branch in the copy loop.
            base = np.uint64(3 * (py * width + x0))
            if stream:
                stream_copy(flat, base, row_bg, count)
            else:
                for i in range(count):
                    flat[base + i] = row_bg[i]
        tile = end
    if stream:
        store_fence()


@njit
def raster_chunk(chunk, tris, offsets, indices, tiles_x, width, height, clear, row_bg, stream,
                 out, tile_covered, xy, tri):
    """Rasterize the chunk's tiles one by one into a tile z-buffer and list the visible pixels:
    xy (2, >= n) and raster triangle tri (n). Returns n. clear: write the background (row_bg's
    first three values) where nothing is drawn; each such pixel is written once, runs of empty
    tiles as long spans (background_tiles), the rest while listing."""
    zbuf = np.empty(TILE * TILE)
    tbuf = np.empty(TILE * TILE, np.int32)
    flat = out.reshape(-1)
    bg0, bg1, bg2 = row_bg[0], row_bg[1], row_bg[2]
    n = 0
    first = chunk * TILES_PER_CALL
    last = min(first + TILES_PER_CALL, offsets.shape[0] - 1)
    run = first  # the first empty tile whose background is not written yet
    for tile in range(first, last):
        tile_covered[tile] = 0
        if offsets[tile] == offsets[tile + 1]:
            continue
        if clear and run < tile:
            background_tiles(run, tile, tiles_x, width, height, row_bg, stream, flat)
        run = tile + 1
        tx0 = (tile % tiles_x) * TILE
        ty0 = (tile // tiles_x) * TILE
        tx1 = min(tx0 + TILE, width) - 1
        ty1 = min(ty0 + TILE, height) - 1
        for i in range(TILE * TILE):
            zbuf[i] = np.inf
            tbuf[i] = -1
        for k in range(offsets[tile], offsets[tile + 1]):
            raster_triangle(tris, indices[k], tx0, ty0, tx1, ty1, zbuf, tbuf)
        start = n
        for py in range(ty0, ty1 + 1):
            row = (py - ty0) * TILE - tx0
            for px in range(tx0, tx1 + 1):
                t = tbuf[row + px]
                if t >= 0:
                    xy[0, n] = px
                    xy[1, n] = py
                    tri[n] = t
                    n += 1
                elif clear:
                    out[py, px, 0] = bg0
                    out[py, px, 1] = bg1
                    out[py, px, 2] = bg2
        tile_covered[tile] = n - start
    if clear and run < last:
        background_tiles(run, last, tiles_x, width, height, row_bg, stream, flat)
    return n


CHUNK_PIXELS = TILES_PER_CALL * TILE * TILE
# Attribute planes pay off when a triangle covers this many pixels of the frame on average
# (building them costs about as much per triangle as vertex look-ups cost per 5 pixels); for
# denser meshes the pixels read their face's vertices instead (the *_VERTICES kernels).
PIXELS_PER_TRIANGLE_FOR_PLANES = 5

# How a chunk's visible pixels get their colour (render_image picks one per frame).
PIXELS_FLAT = 0              # the face's colour
PIXELS_GOURAUD_PLANES = 1    # per-triangle colour planes (attributes.colour_planes)
PIXELS_GOURAUD_VERTICES = 2  # barycentrics and the face's vertex colours
PIXELS_PHONG_PLANES = 3      # per-triangle position and normal planes, lit per pixel
PIXELS_PHONG_VERTICES = 4    # barycentrics and the face's vertices, lit per pixel
PIXELS_HYBRID = 5            # Gouraud, plus per-pixel specular on flagged faces


@njit_parallel
def _tiles(kernel, terms, tris, offsets, indices, tiles_x, width, height, surface, planes, mat,
           light, ambient, eye, clear, row_bg, stream, out, tile_covered, chunk_bad):
    """The tile pass: each chunk of tiles rasterized, its visible pixels shaded by `kernel`
    (PIXELS_*) and written, and with `clear` the background (row_bg, raster_chunk) written
    everywhere else. One module-level kernel with the variant as a run-time int: a closure
    per variant over compiled functions is not found in numba's disk cache by a new process.
    chunk_bad (chunks,) int64: non-finite pixels per chunk."""
    n_tiles = offsets.shape[0] - 1
    flat = out.reshape(-1)
    for chunk in prange(chunk_bad.shape[0]):
        chunk_bad[chunk] = 0
        first = chunk * TILES_PER_CALL
        last = min(first + TILES_PER_CALL, n_tiles)
        if offsets[first] == offsets[last]:
            # No triangle touches the chunk: no buffers, no raster, the background only.
            for tile in range(first, last):
                tile_covered[tile] = 0
            if clear:
                background_tiles(first, last, tiles_x, width, height, row_bg, stream, flat)
            continue
        xy = np.empty((2, CHUNK_PIXELS), np.int32)
        tri = np.empty(CHUNK_PIXELS, np.int32)
        n = raster_chunk(chunk, tris, offsets, indices, tiles_x, width, height, clear, row_bg,
                         stream, out, tile_covered, xy, tri)
        if n:
            rgb = _shade_chunk(kernel, terms, n, xy, tri, tris, surface, planes, mat, light,
                               ambient, eye)
            chunk_bad[chunk] = write_pixels(n, xy, rgb, out)


@njit
def _shade_chunk(kernel, terms, n, xy, tri, tris, surface, planes, mat, light, ambient, eye):
    """(3, n) float64 linear RGB of the visible pixels xy, tri (raster_chunk's list)."""
    if kernel == PIXELS_GOURAUD_PLANES:
        # Colour planes: no barycentrics, no vertex look-ups (attributes.py).
        rgb = np.empty((3, n))
        plane_colours(n, xy, tri, tris.w_plane, planes, rgb)
        return rgb
    fms = np.empty((3, n), np.int32)
    face_of_pixels(n, tri, tris.face, tris.flags, surface.face_material, mat, fms)
    if kernel == PIXELS_FLAT:
        rgb = np.empty((3, n))
        flat_colours(n, fms, surface.face_rgb, rgb)
        return rgb
    if kernel == PIXELS_PHONG_PLANES:
        rgb = np.zeros((3, n))
        view = np.empty((6, n))
        nrm = np.empty((3, n))
        phong_inputs(n, xy, tri, tris.w_plane, planes, eye, view, nrm)
        _phong_lighting(n, terms, fms, nrm, view, mat, light, ambient, surface.face_flag, rgb)
        return rgb
    bary = np.empty((3, n))
    barycentrics(n, xy, tri, tris.w_plane, bary)
    compose_clipped(n, tri, tris.clip_ref, tris.clip_bary, bary)
    if kernel == PIXELS_PHONG_VERTICES:
        rgb = np.zeros((3, n))
        view = np.empty((6, n))
        nrm = np.empty((3, n))
        interpolate_points(n, fms, bary, surface.faces, surface.positions, eye, view)
        interpolate_normals(n, fms, bary, surface.faces, surface.normals, surface.face_normal,
                            nrm)
        _phong_lighting(n, terms, fms, nrm, view, mat, light, ambient, surface.face_flag, rgb)
        return rgb
    rgb = np.empty((3, n))
    interpolate_colours(n, fms, bary, surface.faces, surface.vertex_rgb, rgb)
    if kernel == PIXELS_HYBRID:
        hybrid_base(n, fms, bary, surface.faces, surface.face_flag, surface.base_rgb, rgb)
        if (terms & TERMS_SPECULAR) != 0:
            view = np.empty((6, n))
            nrm = np.empty((3, n))
            interpolate_points(n, fms, bary, surface.faces, surface.positions, eye, view)
            interpolate_normals(n, fms, bary, surface.faces, surface.normals,
                                surface.face_normal, nrm)
            _light_pixels(n, terms, True, fms, nrm, view, mat, light, surface.face_flag, rgb)
    return rgb


@njit
def _light_pixels(n, terms, hybrid, fms, nrm, view, mat, light, face_flag, rgb):
    """Per-pixel lighting of rgb: every light's diffuse (Phong) and specular terms, as the
    TERMS_* mask says; hybrid: the specular term only, on flagged faces only."""
    with_diffuse = (terms & TERMS_DIFFUSE) != 0 and not hybrid
    with_specular = (terms & TERMS_SPECULAR) != 0
    if not (with_diffuse or with_specular):
        return
    ndh = np.empty(n)
    for j in range(light.shape[0]):
        add_light(n, fms, nrm, view, mat, light, j, with_diffuse, with_specular, face_flag,
                  hybrid, rgb, ndh)
        if with_specular:
            add_specular(n, fms, ndh, mat, light, j, rgb)


@njit
def _phong_lighting(n, terms, fms, nrm, view, mat, light, ambient, face_flag, rgb):
    """Phong's per-pixel lighting added to rgb: ambient, then every light's terms."""
    if (terms & TERMS_AMBIENT) != 0:
        add_ambient(n, fms, mat, ambient, rgb)
    _light_pixels(n, terms, False, fms, nrm, view, mat, light, face_flag, rgb)


def _pixel_kernel(mode, dense, tris, surface, mat):
    """(PIXELS_* kernel, the attribute planes it reads (attributes.py), empty for the others)
    for shading mode `mode` (MODE_*); dense: the mesh is dense enough for the vertex path."""
    none = np.zeros((0, 3, 3))
    if mode == MODE_FLAT:
        return PIXELS_FLAT, none
    if mode == MODE_HYBRID:
        return PIXELS_HYBRID, none
    two_sided = mat[:, MAT_TWO_SIDED] != 0.0
    if mode == MODE_GOURAUD:
        if dense:
            return PIXELS_GOURAUD_VERTICES, none
        return PIXELS_GOURAUD_PLANES, colour_planes(tris, surface.faces, surface.face_material,
                                                    two_sided, surface.vertex_rgb)
    if dense:
        return PIXELS_PHONG_VERTICES, none
    return PIXELS_PHONG_PLANES, phong_planes(tris, surface.faces, surface.face_material,
                                             two_sided, surface.positions, surface.normals,
                                             surface.face_normal)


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
        out, clear = new_frame(height, width, bg)
    elif out.shape != (height, width, 3) or out.dtype != np.float32 or not out.flags.c_contiguous:
        raise ValueError(f"out must be a C-contiguous ({height}, {width}, 3) float32 array")
    else:
        clear = True
    row_bg = np.empty((TILE * TILES_PER_CALL, 3), np.float32)
    row_bg[:] = bg
    row_bg = row_bg.reshape(-1)
    covered = np.empty(len(offsets) - 1, np.int64)
    bad = np.empty(-(-(len(offsets) - 1) // TILES_PER_CALL), np.int64)
    previous = set_tile_chunks(CHUNKS_PER_THREAD_GRAB)
    try:
        mat = with_specular_cutoffs(materials, lights)
        dense = len(tris.face) * PIXELS_PER_TRIANGLE_FOR_PLANES > width * height
        kernel, planes = _pixel_kernel(mode, dense, tris, surface, mat)
        _tiles(kernel, int(terms), tris, offsets, indices, tiles_x, width, height, surface,
               planes, mat, np.ascontiguousarray(lights, np.float64),
               np.ascontiguousarray(ambient, np.float64), np.ascontiguousarray(eye, np.float64),
               clear, row_bg, out.nbytes >= STREAM_BYTES, out, covered, bad)
    finally:
        set_tile_chunks(previous)
    return out, int(covered.sum()), int(bad.sum())


def new_frame(height, width, background):
    """(a new (H, W, 3) float32 frame, whether the tile pass must write its background).

    On a black background (+0.0 bits: what a fresh page holds) the frame comes from np.zeros:
    large allocations are fresh zeroed pages from the OS (calloc), not touched here, so the
    tile pass writes only the tiles something covers and the pages of empty tiles are never
    faulted in for writing (reading them maps the kernel's zero page). Any other background:
    np.empty, every pixel written once by the thread rendering its tile, so the first-touch
    faults are spread over the threads."""
    if not np.asarray(background, np.float32).view(np.uint32).any():
        return np.zeros((height, width, 3), np.float32), False
    return np.empty((height, width, 3), np.float32), True
