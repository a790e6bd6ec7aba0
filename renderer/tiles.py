"""Render the frame tile by tile: rasterize a tile's triangles into a tile-sized z-buffer, then
shade each visible pixel once and write the finished colour.

The tile's depth and triangle buffers (TILE x TILE) stay in the core's cache, no frame-sized
visibility buffer is written or read back unless an output asks for it (raster.rasterize), and
hidden fragments are never shaded (deferred shading per tile).
"""
import functools

import numpy as np
from numba import prange

from .jit import njit, njit_parallel
from .pixels import shade_pixel_function
from .shading import specular_cutoffs
from .raster import FLAG_FRONT, TILE, bin_triangles, raster_triangle, set_tile_chunks, source_bary

# Tiles handed to a thread at a time (see raster.set_tile_chunks).
TILES_PER_CHUNK = 4


def _make_render_tiles(mode, terms):
    shade_pixel = shade_pixel_function(mode, terms)

    @njit
    def render_tile(tile, tris, offsets, indices, tiles_x, width, height, faces,
                    face_material, face_rgb, vertex_rgb, base_rgb, positions, normals,
                    face_normal, face_flag, two_sided, albedo, ka, kd, ks, shininess,
                    specular_color, spec_cutoff, light_kind, light_vector, light_radiance,
                    ambient, eye, background, out, tile_covered, tile_bad):
        tx0 = (tile % tiles_x) * TILE
        ty0 = (tile // tiles_x) * TILE
        tx1 = min(tx0 + TILE, width) - 1
        ty1 = min(ty0 + TILE, height) - 1
        covered = 0
        bad = 0
        if offsets[tile] == offsets[tile + 1]:
            for py in range(ty0, ty1 + 1):
                for px in range(tx0, tx1 + 1):
                    out[py, px, 0] = background[0]
                    out[py, px, 1] = background[1]
                    out[py, px, 2] = background[2]
            tile_covered[tile] = 0
            tile_bad[tile] = 0
            return
        zbuf = np.full(TILE * TILE, np.inf)
        tbuf = np.full(TILE * TILE, -1, np.int32)
        for k in range(offsets[tile], offsets[tile + 1]):
            raster_triangle(tris, indices[k], tx0, ty0, tx1, ty1, zbuf, tbuf)
        for py in range(ty0, ty1 + 1):
            for px in range(tx0, tx1 + 1):
                t = tbuf[(py - ty0) * TILE + (px - tx0)]
                if t < 0:
                    out[py, px, 0] = background[0]
                    out[py, px, 1] = background[1]
                    out[py, px, 2] = background[2]
                    continue
                covered += 1
                s0, s1, s2 = source_bary(tris, t, px, py)
                r, g, b = shade_pixel(tris.face[t], s0, s1, s2,
                                      (tris.flags[t] & FLAG_FRONT) != 0, faces, face_material,
                                      face_rgb, vertex_rgb, base_rgb, positions, normals,
                                      face_normal, face_flag, two_sided, albedo, ka, kd, ks,
                                      shininess, specular_color, spec_cutoff, light_kind,
                                      light_vector, light_radiance, ambient, eye)
                # Guarded kernels never make these; counted so the caller can refuse the image.
                if not (abs(r) + abs(g) + abs(b) < np.inf):
                    bad += 1
                out[py, px, 0] = r
                out[py, px, 1] = g
                out[py, px, 2] = b
        tile_covered[tile] = covered
        tile_bad[tile] = bad

    @njit_parallel
    def render_tiles(tris, offsets, indices, tiles_x, width, height, surface, materials,
                     spec_cutoff, lights, ambient, eye, background, out, tile_covered,
                     tile_bad):
        # One call per tile (see raster._visibility_tiles).
        for tile in prange(offsets.shape[0] - 1):
            render_tile(tile, tris, offsets, indices, tiles_x, width, height,
                        surface.faces, surface.face_material, surface.face_rgb,
                        surface.vertex_rgb, surface.base_rgb, surface.positions,
                        surface.normals, surface.face_normal, surface.face_flag,
                        materials.two_sided, materials.albedo, materials.ka, materials.kd,
                        materials.ks, materials.shininess, materials.specular_color,
                        spec_cutoff, lights.kind, lights.vector, lights.radiance, ambient, eye, background,
                        out, tile_covered, tile_bad)

    return render_tiles


@functools.lru_cache(maxsize=None)
def render_tiles_kernel(mode, terms):
    """The tile kernel for one MODE_* and TERMS_* mask (see pixels.shade_pixel_function)."""
    return _make_render_tiles(int(mode), int(terms))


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
    bad = np.empty(len(offsets) - 1, np.int64)
    previous = set_tile_chunks(TILES_PER_CHUNK)
    try:
        render_tiles_kernel(mode, terms)(tris, offsets, indices, tiles_x, width, height, surface,
                                   materials, specular_cutoffs(materials, lights), lights,
                                   ambient, eye,
                                   np.asarray(background, np.float64), out, covered, bad)
    finally:
        set_tile_chunks(previous)
    return out, int(covered.sum()), int(bad.sum())
