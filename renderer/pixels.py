"""Resolve the visibility buffer into linear RGB: what each shading mode interpolates per pixel.

Flat takes one colour per face, Gouraud interpolates vertex colours, Phong interpolates position
and normal and lights every pixel with the same blinn_phong the vertices use, so the modes differ
only in what is interpolated, never in coverage. Hybrid (a benchmark baseline) is Gouraud's
ambient + diffuse plus the specular term lit per pixel on faces flagged as holding a highlight.
"""
import functools

import numpy as np
from numba import prange

from .jit import njit_parallel
from .shading import TERMS_SPECULAR, blinn_phong, unit3

MODE_FLAT = 0
MODE_GOURAUD = 1
MODE_PHONG = 2
MODE_HYBRID = 3


def _make_resolve(terms):
    @njit_parallel
    def resolve(mode, tri, b1, b2, corner, front, source_face, source_bary, faces, face_material,
                 face_rgb_front, face_rgb_back, vertex_rgb_front, vertex_rgb_back, base_rgb_front,
                 base_rgb_back, positions, normals,
                 face_normal, face_flag, materials, lights, ambient, eye, background, out):
        height, width = tri.shape
        for y in prange(height):
            for x in range(width):
                t = tri[y, x]
                if t < 0:
                    out[y, x, 0] = background[0]
                    out[y, x, 1] = background[1]
                    out[y, x, 2] = background[2]
                    continue
                # Barycentrics of the source face: compose the raster triangle's (in setup's
                # corner order) with the clip stage's corner barycentrics.
                lb1 = np.float64(b1[y, x])
                lb2 = np.float64(b2[y, x])
                lb0 = 1.0 - lb1 - lb2
                c0, c1, c2 = corner[t, 0], corner[t, 1], corner[t, 2]
                sb = source_bary[t]
                s0 = lb0 * sb[c0, 0] + lb1 * sb[c1, 0] + lb2 * sb[c2, 0]
                s1 = lb0 * sb[c0, 1] + lb1 * sb[c1, 1] + lb2 * sb[c2, 1]
                s2 = lb0 * sb[c0, 2] + lb1 * sb[c1, 2] + lb2 * sb[c2, 2]
                f = source_face[t]
                m = face_material[f]
                back = (not front[t]) and materials.two_sided[m]
                if mode == MODE_FLAT:
                    rgb = face_rgb_back if back else face_rgb_front
                    out[y, x, 0] = rgb[f, 0]
                    out[y, x, 1] = rgb[f, 1]
                    out[y, x, 2] = rgb[f, 2]
                    continue
                i0, i1, i2 = faces[f, 0], faces[f, 1], faces[f, 2]
                r = g = b = 0.0
                if mode == MODE_GOURAUD or mode == MODE_HYBRID:
                    rgb = vertex_rgb_back if back else vertex_rgb_front
                    if mode == MODE_HYBRID and face_flag[f]:
                        # Flagged: ambient + diffuse from the vertices, specular per pixel below.
                        rgb = base_rgb_back if back else base_rgb_front
                    r = s0 * rgb[i0, 0] + s1 * rgb[i1, 0] + s2 * rgb[i2, 0]
                    g = s0 * rgb[i0, 1] + s1 * rgb[i1, 1] + s2 * rgb[i2, 1]
                    b = s0 * rgb[i0, 2] + s1 * rgb[i1, 2] + s2 * rgb[i2, 2]
                    if mode == MODE_GOURAUD or not face_flag[f]:
                        out[y, x, 0] = r
                        out[y, x, 1] = g
                        out[y, x, 2] = b
                        continue
                # Phong: interpolate, renormalize (a zero-length blend falls back to the face normal).
                px = s0 * positions[i0, 0] + s1 * positions[i1, 0] + s2 * positions[i2, 0]
                py = s0 * positions[i0, 1] + s1 * positions[i1, 1] + s2 * positions[i2, 1]
                pz = s0 * positions[i0, 2] + s1 * positions[i1, 2] + s2 * positions[i2, 2]
                nx, ny, nz = unit3(s0 * normals[i0, 0] + s1 * normals[i1, 0] + s2 * normals[i2, 0],
                                   s0 * normals[i0, 1] + s1 * normals[i1, 1] + s2 * normals[i2, 1],
                                   s0 * normals[i0, 2] + s1 * normals[i1, 2] + s2 * normals[i2, 2])
                if nx == 0.0 and ny == 0.0 and nz == 0.0:
                    nx, ny, nz = face_normal[f, 0], face_normal[f, 1], face_normal[f, 2]
                if back:
                    nx, ny, nz = -nx, -ny, -nz
                if mode == MODE_HYBRID:
                    lr, lg, lb = blinn_phong(px, py, pz, nx, ny, nz, m, materials, lights, ambient,
                                             eye, TERMS_SPECULAR)
                else:
                    lr, lg, lb = blinn_phong(px, py, pz, nx, ny, nz, m, materials, lights, ambient,
                                             eye, terms)
                out[y, x, 0] = r + lr
                out[y, x, 1] = g + lg
                out[y, x, 2] = b + lb
    return resolve


@functools.lru_cache(maxsize=None)
def resolve_kernel(terms):
    """The pixel-resolve kernel specialised for one TERMS_* mask: `terms` is a closure constant,
    so the lighting terms a scene does not call for are folded out of the pixel loop (and each
    specialisation is cached on disk like any kernel)."""
    return _make_resolve(int(terms))


def resolve_pixels(mode, vis, setup, raster_tris, mesh_faces, face_material, face_rgb,
                   vertex_rgb, base_rgb, positions, normals, face_normal, face_flag, materials,
                   lights, ambient, eye, terms, background):
    """(H, W, 3) float32 linear RGB. face_rgb / vertex_rgb / base_rgb: (front, back) pairs of
    (N, 3) float64 arrays (back is the same array as front when no material is two-sided); the
    arrays a mode does not read may be empty. base_rgb: hybrid's ambient + diffuse vertex
    colours for faces flagged in face_flag (F,) bool. terms: the TERMS_* mask per-pixel
    lighting evaluates (Phong)."""
    h, w = vis.triangle.shape
    out = np.empty((h, w, 3), np.float32)
    resolve_kernel(terms)(mode, vis.triangle, vis.b1, vis.b2, setup.corner, setup.front,
             raster_tris.source_face, raster_tris.source_bary, mesh_faces, face_material,
             face_rgb[0], face_rgb[1], vertex_rgb[0], vertex_rgb[1], base_rgb[0], base_rgb[1],
             positions, normals,
             face_normal, face_flag, materials, lights, ambient, eye,
             np.asarray(background, np.float64), out)
    return out
