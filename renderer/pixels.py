"""The colour of one visible pixel: what each shading mode interpolates.

Flat takes one colour per face, Gouraud interpolates vertex colours, Phong interpolates position
and normal and lights every pixel with the same blinn_phong the vertices use, so the modes differ
only in what is interpolated, never in coverage. Hybrid (a benchmark baseline) is Gouraud's
ambient + diffuse plus the specular term lit per pixel on faces flagged as holding a highlight.
"""
import functools
from typing import NamedTuple

import numpy as np

from .jit import njit_inline
from .shading import TERMS_SPECULAR, blinn_phong_arrays, unit3

MODE_FLAT = 0
MODE_GOURAUD = 1
MODE_PHONG = 2
MODE_HYBRID = 3


class Surface(NamedTuple):
    """What the pixel stage reads about the mesh. The colour arrays have a leading side axis:
    [0] lights the front, [1] the back of two-sided faces (present only when some material is
    two-sided); arrays a mode does not read may be empty ((1, 0, 3))."""
    faces: np.ndarray          # (F, 3) int32
    face_material: np.ndarray  # (F,) int32
    face_rgb: np.ndarray       # (S, F, 3) float64: flat
    vertex_rgb: np.ndarray     # (S, V, 3) float64: the Gouraud family
    base_rgb: np.ndarray       # (S, V, 3) float64: hybrid's ambient + diffuse
    positions: np.ndarray      # (V, 3) float64
    normals: np.ndarray        # (V, 3) float64
    face_normal: np.ndarray    # (F, 3) float64: flat, and per-pixel lighting's fallback
    face_flag: np.ndarray      # (F,) bool: hybrid's highlight faces


def _make_shade_pixel(mode, terms):
    # Takes every array on its own, never a tuple of them, and indexes them in place: numba
    # reference-counts arrays taken from a tuple or bound to a local name, and per pixel, on
    # several threads, those atomic updates cost more than the shading (measured: passing the
    # Surface tuple made Phong 3x slower, reading materials.two_sided here Gouraud 5x).
    @njit_inline
    def shade_pixel(f, s0, s1, s2, front, faces, face_material, face_rgb, vertex_rgb,
                    base_rgb, positions, normals, face_normal, face_flag, two_sided, albedo, ka,
                    kd, ks, shininess, specular_color, spec_cutoff, light_kind, light_vector,
                    light_radiance, ambient, eye):
        """Linear RGB of face f seen at barycentrics (s0, s1, s2); front: the face is seen
        from its front side. The arrays are Surface's, Materials' and Lights' fields."""
        m = face_material[f]
        side = 0 if front or not two_sided[m] else 1
        if mode == MODE_FLAT:
            return (face_rgb[side, f, 0], face_rgb[side, f, 1],
                    face_rgb[side, f, 2])
        i0, i1, i2 = faces[f, 0], faces[f, 1], faces[f, 2]
        r = g = b = 0.0
        flagged = mode == MODE_HYBRID and face_flag[f]
        if mode == MODE_GOURAUD or (mode == MODE_HYBRID and not flagged):
            r = (s0 * vertex_rgb[side, i0, 0] + s1 * vertex_rgb[side, i1, 0]
                 + s2 * vertex_rgb[side, i2, 0])
            g = (s0 * vertex_rgb[side, i0, 1] + s1 * vertex_rgb[side, i1, 1]
                 + s2 * vertex_rgb[side, i2, 1])
            b = (s0 * vertex_rgb[side, i0, 2] + s1 * vertex_rgb[side, i1, 2]
                 + s2 * vertex_rgb[side, i2, 2])
            return r, g, b
        if flagged:
            # Ambient + diffuse from the vertices, specular per pixel below.
            r = (s0 * base_rgb[side, i0, 0] + s1 * base_rgb[side, i1, 0]
                 + s2 * base_rgb[side, i2, 0])
            g = (s0 * base_rgb[side, i0, 1] + s1 * base_rgb[side, i1, 1]
                 + s2 * base_rgb[side, i2, 1])
            b = (s0 * base_rgb[side, i0, 2] + s1 * base_rgb[side, i1, 2]
                 + s2 * base_rgb[side, i2, 2])
        # Phong: interpolate, renormalize (a zero-length blend falls back to the face normal).
        px = (s0 * positions[i0, 0] + s1 * positions[i1, 0]
              + s2 * positions[i2, 0])
        py = (s0 * positions[i0, 1] + s1 * positions[i1, 1]
              + s2 * positions[i2, 1])
        pz = (s0 * positions[i0, 2] + s1 * positions[i1, 2]
              + s2 * positions[i2, 2])
        nx, ny, nz = unit3(
            s0 * normals[i0, 0] + s1 * normals[i1, 0] + s2 * normals[i2, 0],
            s0 * normals[i0, 1] + s1 * normals[i1, 1] + s2 * normals[i2, 1],
            s0 * normals[i0, 2] + s1 * normals[i1, 2] + s2 * normals[i2, 2])
        if nx == 0.0 and ny == 0.0 and nz == 0.0:
            nx, ny, nz = face_normal[f, 0], face_normal[f, 1], face_normal[f, 2]
        if side == 1:
            nx, ny, nz = -nx, -ny, -nz
        if mode == MODE_HYBRID:
            lr, lg, lb = blinn_phong_arrays(px, py, pz, nx, ny, nz, m, albedo, ka, kd, ks,
                                            shininess, specular_color, spec_cutoff,
                                            light_kind, light_vector, light_radiance, ambient,
                                            eye, TERMS_SPECULAR)
        else:
            lr, lg, lb = blinn_phong_arrays(px, py, pz, nx, ny, nz, m, albedo, ka, kd, ks,
                                            shininess, specular_color, spec_cutoff,
                                            light_kind, light_vector, light_radiance, ambient,
                                            eye, terms)
        return r + lr, g + lg, b + lb
    return shade_pixel


@functools.lru_cache(maxsize=None)
def shade_pixel_function(mode, terms):
    """The per-pixel shading function for one MODE_* and TERMS_* mask, both closure constants:
    the other modes' code and the lighting terms a scene does not call for are folded out of
    the pixel loop. (With the mode a run-time value, the Phong branch's reference counting ran
    on every Gouraud pixel too: measured 10x slower.)"""
    return _make_shade_pixel(int(mode), int(terms))
