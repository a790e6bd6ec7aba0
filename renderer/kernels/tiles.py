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
from .pixels import (MODE_FLAT, MODE_GOURAUD, MODE_PHONG, add_ambient, add_light,
                     add_specular, barycentrics, compose_clipped, face_of_pixels, flat_colours,
                     hybrid_base, interpolate_colours, interpolate_normals, interpolate_points,
                     light_table, material_table, phong_inputs, plane_colours, write_pixels)
from .raster import TILE, bin_triangles, raster_triangle, set_tile_chunks
from .lighting import TERMS_AMBIENT, TERMS_DIFFUSE, TERMS_SPECULAR, specular_cutoffs

# Tiles per call of the chunk function (a row of tiles' worth: the buffers are allocated and
# the arrays passed once per call), and chunks handed to a thread at a time.
TILES_PER_CALL = 8
CHUNKS_PER_THREAD_GRAB = 1


@njit
def raster_chunk(chunk, tris, offsets, indices, tiles_x, width, height, background, out,
                 tile_covered, xy, tri):
    """Rasterize the chunk's tiles one by one into a tile z-buffer (writing the background of
    the tile first) and list the visible pixels: xy (2, >= n) and raster triangle tri (n).
    Returns n."""
    zbuf = np.empty(TILE * TILE)
    tbuf = np.empty(TILE * TILE, np.int32)
    n = 0
    n_tiles = offsets.shape[0] - 1
    for tile in range(chunk * TILES_PER_CALL, min((chunk + 1) * TILES_PER_CALL, n_tiles)):
        tx0 = (tile % tiles_x) * TILE
        ty0 = (tile // tiles_x) * TILE
        tx1 = min(tx0 + TILE, width) - 1
        ty1 = min(ty0 + TILE, height) - 1
        for py in range(ty0, ty1 + 1):
            for px in range(tx0, tx1 + 1):
                out[py, px, 0] = background[0]
                out[py, px, 1] = background[1]
                out[py, px, 2] = background[2]
        tile_covered[tile] = 0
        if offsets[tile] == offsets[tile + 1]:
            continue
        for i in range(TILE * TILE):
            zbuf[i] = np.inf
            tbuf[i] = -1
        for k in range(offsets[tile], offsets[tile + 1]):
            raster_triangle(tris, indices[k], tx0, ty0, tx1, ty1, zbuf, tbuf)
        start = n
        for i in range(TILE * TILE):
            if tbuf[i] >= 0:
                xy[0, n] = tx0 + i % TILE
                xy[1, n] = ty0 + i // TILE
                tri[n] = tbuf[i]
                n += 1
        tile_covered[tile] = n - start
    return n


# One parallel kernel per shading mode (the passes in between are the mode's; terms picks
# among them at run time): a first run compiles only its mode's kernel. Module-level
# functions, not closures: a closure capturing compiled functions was not found in numba's
# cache by a new process, so every run recompiled it.
CHUNK_PIXELS = TILES_PER_CALL * TILE * TILE
# Attribute planes pay off when a triangle covers this many pixels of the frame on average
# (building them costs about as much per triangle as vertex look-ups cost per 5 pixels); for
# denser meshes the pixels read their face's vertices instead (_tiles_*_by_vertices).
PIXELS_PER_TRIANGLE_FOR_PLANES = 5


@njit_parallel
def _tiles_gouraud(tris, offsets, indices, tiles_x, width, height, planes, background, out,
                   tile_covered, chunk_bad):
    for chunk in prange(chunk_bad.shape[0]):
        xy = np.empty((2, CHUNK_PIXELS), np.int32)
        tri = np.empty(CHUNK_PIXELS, np.int32)
        n = raster_chunk(chunk, tris, offsets, indices, tiles_x, width, height, background, out,
                         tile_covered, xy, tri)
        if n:
            # Colour planes: no barycentrics, no vertex look-ups (attributes.py).
            rgb = np.empty((3, n))
            plane_colours(n, xy, tri, tris.w_plane, planes, rgb)
            chunk_bad[chunk] = write_pixels(n, xy, rgb, out)
        else:
            chunk_bad[chunk] = 0


@njit_parallel
def _tiles_flat(tris, offsets, indices, tiles_x, width, height, surface, mat, background, out,
                tile_covered, chunk_bad):
    for chunk in prange(chunk_bad.shape[0]):
        xy = np.empty((2, CHUNK_PIXELS), np.int32)
        tri = np.empty(CHUNK_PIXELS, np.int32)
        n = raster_chunk(chunk, tris, offsets, indices, tiles_x, width, height, background, out,
                         tile_covered, xy, tri)
        if n:
            fms = np.empty((3, n), np.int32)
            rgb = np.empty((3, n))
            face_of_pixels(n, tri, tris.face, tris.flags, surface.face_material, mat, fms)
            flat_colours(n, fms, surface.face_rgb, rgb)
            chunk_bad[chunk] = write_pixels(n, xy, rgb, out)
        else:
            chunk_bad[chunk] = 0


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


@njit_parallel
def _tiles_phong(terms, tris, offsets, indices, tiles_x, width, height, surface, planes, mat,
                 light, ambient, eye, background, out, tile_covered, chunk_bad):
    for chunk in prange(chunk_bad.shape[0]):
        xy = np.empty((2, CHUNK_PIXELS), np.int32)
        tri = np.empty(CHUNK_PIXELS, np.int32)
        n = raster_chunk(chunk, tris, offsets, indices, tiles_x, width, height, background, out,
                         tile_covered, xy, tri)
        chunk_bad[chunk] = 0
        if n:
            fms = np.empty((3, n), np.int32)
            rgb = np.zeros((3, n))
            view = np.empty((6, n))
            nrm = np.empty((3, n))
            face_of_pixels(n, tri, tris.face, tris.flags, surface.face_material, mat, fms)
            phong_inputs(n, xy, tri, tris.w_plane, planes, eye, view, nrm)
            _phong_lighting(n, terms, fms, nrm, view, mat, light, ambient, surface.face_flag,
                            rgb)
            chunk_bad[chunk] = write_pixels(n, xy, rgb, out)


@njit
def _bary_of_pixels(n, tri, xy, tris, surface, mat, fms, bary):
    face_of_pixels(n, tri, tris.face, tris.flags, surface.face_material, mat, fms)
    barycentrics(n, xy, tri, tris.w_plane, bary)
    compose_clipped(n, tri, tris.clip_ref, tris.clip_bary, bary)


# Gouraud and Phong through each pixel's barycentrics and its face's vertices: for dense
# meshes, where most triangles cover a pixel or two and per-triangle planes would cost more
# than they save. Two kernels, so a Gouraud run never compiles the Phong passes.
@njit_parallel
def _tiles_gouraud_by_vertices(tris, offsets, indices, tiles_x, width, height, surface, mat,
                               background, out, tile_covered, chunk_bad):
    for chunk in prange(chunk_bad.shape[0]):
        xy = np.empty((2, CHUNK_PIXELS), np.int32)
        tri = np.empty(CHUNK_PIXELS, np.int32)
        n = raster_chunk(chunk, tris, offsets, indices, tiles_x, width, height, background, out,
                         tile_covered, xy, tri)
        chunk_bad[chunk] = 0
        if n:
            fms = np.empty((3, n), np.int32)
            rgb = np.empty((3, n))
            bary = np.empty((3, n))
            _bary_of_pixels(n, tri, xy, tris, surface, mat, fms, bary)
            interpolate_colours(n, fms, bary, surface.faces, surface.vertex_rgb, rgb)
            chunk_bad[chunk] = write_pixels(n, xy, rgb, out)


@njit_parallel
def _tiles_phong_by_vertices(terms, tris, offsets, indices, tiles_x, width, height, surface, mat,
                             light, ambient, eye, background, out, tile_covered, chunk_bad):
    for chunk in prange(chunk_bad.shape[0]):
        xy = np.empty((2, CHUNK_PIXELS), np.int32)
        tri = np.empty(CHUNK_PIXELS, np.int32)
        n = raster_chunk(chunk, tris, offsets, indices, tiles_x, width, height, background, out,
                         tile_covered, xy, tri)
        chunk_bad[chunk] = 0
        if n:
            fms = np.empty((3, n), np.int32)
            rgb = np.zeros((3, n))
            bary = np.empty((3, n))
            view = np.empty((6, n))
            nrm = np.empty((3, n))
            _bary_of_pixels(n, tri, xy, tris, surface, mat, fms, bary)
            interpolate_points(n, fms, bary, surface.faces, surface.positions, eye, view)
            interpolate_normals(n, fms, bary, surface.faces, surface.normals, surface.face_normal,
                                nrm)
            _phong_lighting(n, terms, fms, nrm, view, mat, light, ambient, surface.face_flag,
                            rgb)
            chunk_bad[chunk] = write_pixels(n, xy, rgb, out)


@njit_parallel
def _tiles_hybrid(terms, tris, offsets, indices, tiles_x, width, height, surface, mat, light,
                  eye, background, out, tile_covered, chunk_bad):
    # Hybrid (a benchmark baseline): through the face's barycentrics.
    for chunk in prange(chunk_bad.shape[0]):
        xy = np.empty((2, CHUNK_PIXELS), np.int32)
        tri = np.empty(CHUNK_PIXELS, np.int32)
        n = raster_chunk(chunk, tris, offsets, indices, tiles_x, width, height, background, out,
                         tile_covered, xy, tri)
        chunk_bad[chunk] = 0
        if n:
            fms = np.empty((3, n), np.int32)
            rgb = np.empty((3, n))
            bary = np.empty((3, n))
            view = np.empty((6, n))
            nrm = np.empty((3, n))
            _bary_of_pixels(n, tri, xy, tris, surface, mat, fms, bary)
            interpolate_colours(n, fms, bary, surface.faces, surface.vertex_rgb, rgb)
            hybrid_base(n, fms, bary, surface.faces, surface.face_flag, surface.base_rgb, rgb)
            if (terms & TERMS_SPECULAR) != 0:
                interpolate_points(n, fms, bary, surface.faces, surface.positions, eye, view)
                interpolate_normals(n, fms, bary, surface.faces, surface.normals,
                                    surface.face_normal, nrm)
                _light_pixels(n, terms, True, fms, nrm, view, mat, light, surface.face_flag,
                              rgb)
            chunk_bad[chunk] = write_pixels(n, xy, rgb, out)


def _planes(mode, tris, surface, materials):
    """The attribute planes the mode's pixels read (attributes.py); empty for the others."""
    if mode == MODE_GOURAUD:
        return colour_planes(tris, surface.faces, surface.face_material, materials.two_sided,
                             surface.vertex_rgb)
    if mode == MODE_PHONG:
        return phong_planes(tris, surface.faces, surface.face_material, materials.two_sided,
                            surface.positions, surface.normals, surface.face_normal)
    return np.zeros((0, 3, 3))


def render_image(mode, tris, width, height, surface, materials, lights, ambient, eye, terms,
                 background, bins=None, out=None):
    """((H, W, 3) float32 linear RGB, covered pixel count, non-finite pixel count). out: an
    (H, W, 3) float32 C-contiguous array to render into (a frame buffer reused across frames
    saves the page faults of a new one: 4 ms at 1920x1080, 16 ms at 3840x2160 here)."""
    if bins is None:
        bins = bin_triangles(tris, width, height)
    offsets, indices = bins
    tiles_x = (width + TILE - 1) // TILE
    if out is None:
        out = np.empty((height, width, 3), np.float32)
    elif out.shape != (height, width, 3) or out.dtype != np.float32 or not out.flags.c_contiguous:
        raise ValueError(f"out must be a C-contiguous ({height}, {width}, 3) float32 array")
    covered = np.empty(len(offsets) - 1, np.int64)
    bad = np.empty(-(-(len(offsets) - 1) // TILES_PER_CALL), np.int64)
    previous = set_tile_chunks(CHUNKS_PER_THREAD_GRAB)
    try:
        mat = material_table(materials, specular_cutoffs(materials, lights))
        light = light_table(lights)
        bg = np.asarray(background, np.float64)
        common = (tris, offsets, indices, tiles_x, width, height)
        dense = len(tris.face) * PIXELS_PER_TRIANGLE_FOR_PLANES > width * height
        if dense and mode == MODE_GOURAUD:
            _tiles_gouraud_by_vertices(*common, surface, mat, bg, out, covered, bad)
        elif dense and mode == MODE_PHONG:
            _tiles_phong_by_vertices(int(terms), *common, surface, mat, light, ambient, eye, bg,
                                     out, covered, bad)
        elif mode == MODE_GOURAUD:
            _tiles_gouraud(*common, _planes(mode, tris, surface, materials), bg, out, covered, bad)
        elif mode == MODE_FLAT:
            _tiles_flat(*common, surface, mat, bg, out, covered, bad)
        elif mode == MODE_PHONG:
            _tiles_phong(int(terms), *common, surface, _planes(mode, tris, surface, materials),
                         mat, light, ambient, eye, bg, out, covered, bad)
        else:
            _tiles_hybrid(int(terms), *common, surface, mat, light, eye, bg, out, covered, bad)
    finally:
        set_tile_chunks(previous)
    return out, int(covered.sum()), int(bad.sum())
