"""Blinn-Phong lighting: the one lighting function every shading mode calls.

Conventions (README "Lighting"): per light,
    ambient  ka * Ia * albedo
  + Il * (kd * albedo * max(0, N.L) + ks * specular_color * max(0, N.H)^n),
specular only where N.L > 0; local viewer (V from the surface point to the eye);
directional lights have no falloff, point lights have no distance attenuation.
"""
from typing import NamedTuple

import numpy as np

from numba import prange

from ..jit import njit, njit_inline, njit_parallel

LIGHT_DIRECTIONAL = 0
LIGHT_POINT = 1

# Which terms blinn_phong evaluates (a bit mask): the effect plan (plan.py) picks one per scene
# and the kernels evaluate only those terms (the per-pixel passes for the others do not run);
# hybrid lights the specular term alone per pixel.
TERMS_AMBIENT = 1
TERMS_DIFFUSE = 2
TERMS_SPECULAR = 4
TERMS_AMBIENT_DIFFUSE = TERMS_AMBIENT | TERMS_DIFFUSE
TERMS_ALL = TERMS_AMBIENT | TERMS_DIFFUSE | TERMS_SPECULAR


class Materials(NamedTuple):
    """Structure of arrays, one row per material (M rows)."""
    albedo: np.ndarray          # (M, 3) float64, linear RGB
    ka: np.ndarray              # (M,) float64
    kd: np.ndarray              # (M,) float64
    ks: np.ndarray              # (M,) float64
    shininess: np.ndarray       # (M,) float64, Blinn-Phong exponent n >= 0
    specular_color: np.ndarray  # (M, 3) float64, linear RGB
    two_sided: np.ndarray       # (M,) bool


class Lights(NamedTuple):
    """Structure of arrays, one row per light (L rows, L may be 0)."""
    kind: np.ndarray      # (L,) int32: LIGHT_DIRECTIONAL or LIGHT_POINT
    vector: np.ndarray    # (L, 3) float64: unit vector towards the light (directional) or position
    radiance: np.ndarray  # (L, 3) float64: color * intensity


def make_materials(rows):
    """Materials from a list of dicts with keys albedo, ka, kd, ks, shininess, specular_color,
    two_sided."""
    def col(key, dtype, shape=()):
        return np.array([r[key] for r in rows], dtype=dtype).reshape((len(rows),) + shape)
    return Materials(col("albedo", np.float64, (3,)), col("ka", np.float64), col("kd", np.float64),
                     col("ks", np.float64), col("shininess", np.float64),
                     col("specular_color", np.float64, (3,)), col("two_sided", np.bool_))


def make_lights(rows):
    """Lights from a list of dicts with keys kind ('directional'|'point'), vector, radiance.
    A directional light's vector is the direction it travels; it is stored negated and unit."""
    n = len(rows)
    kind = np.zeros(n, np.int32)
    vector = np.zeros((n, 3), np.float64)
    radiance = np.zeros((n, 3), np.float64)
    for i, r in enumerate(rows):
        v = np.asarray(r["vector"], np.float64)
        if r["kind"] == "directional":
            kind[i] = LIGHT_DIRECTIONAL
            vector[i] = -v / np.linalg.norm(v)
        else:
            kind[i] = LIGHT_POINT
            vector[i] = v
        radiance[i] = r["radiance"]
    return Lights(kind, vector, radiance)


@njit
def light_direction(lights, j, px, py, pz):
    """Unit vector from the point towards light j; (0, 0, 0) if the point sits on a point light."""
    if lights.kind[j] == LIGHT_DIRECTIONAL:
        return lights.vector[j, 0], lights.vector[j, 1], lights.vector[j, 2]
    lx = lights.vector[j, 0] - px
    ly = lights.vector[j, 1] - py
    lz = lights.vector[j, 2] - pz
    d = np.sqrt(lx * lx + ly * ly + lz * lz)
    if d < 1e-300:  # guarded: on the light itself there is no direction
        return 0.0, 0.0, 0.0
    return lx / d, ly / d, lz / d


@njit
def unit3(x, y, z):
    """(x, y, z) / |(x, y, z)|, and (0, 0, 0) for a zero or non-finite length (guarded)."""
    d = np.sqrt(x * x + y * y + z * z)
    if not (d > 1e-300) or not np.isfinite(d):
        return 0.0, 0.0, 0.0
    return x / d, y / d, z / d


@njit
def specular_power(cos_nh, shininess):
    """max(0, cos)^n with 0^0 = 1 and the cosine clamped to 1 (dot products of unit vectors can
    round above 1, which a large n would amplify)."""
    c = min(max(cos_nh, 0.0), 1.0)
    if shininess == 0.0:
        return 1.0
    if c == 0.0:
        return 0.0
    return c ** shininess


# Per-pixel lighting skips the power where max(0, N.H)^n cannot reach this value (in linear
# pixel units, per light): a 40th of the smallest step of an 8-bit sRGB image (1/255/12.92).
SPECULAR_FLOOR = 2.0 ** -17


def specular_cutoffs(materials, lights):
    """(M,) float64: per material, the cosine below which ks * specular_color * radiance *
    cos^n < SPECULAR_FLOOR for every light, so per-pixel lighting may skip the power; -inf
    where nothing may be skipped (n = 0: cos^0 = 1), 2 where the term is never visible."""
    peak = (materials.ks * materials.specular_color.max(axis=1)
            * (lights.radiance.max() if len(lights.kind) else 0.0))
    out = np.full(len(materials.ks), -np.inf)
    for m in range(len(out)):
        n = materials.shininess[m]
        if n == 0.0:
            continue
        out[m] = 2.0 if peak[m] <= SPECULAR_FLOOR else (SPECULAR_FLOOR / peak[m]) ** (1.0 / n)
    return out


@njit_inline
def blinn_phong_arrays(px, py, pz, nx, ny, nz, m, albedo, ka, kd, ks, shininess, specular_color,
                       spec_cutoff, light_kind, light_vector, light_radiance, ambient, eye,
                       terms):
    """blinn_phong with the Materials and Lights fields passed one by one: the form per-pixel
    code calls (a tuple's fields read per pixel cost reference counting, see pixels.py).
    spec_cutoff (M,): specular_cutoffs, or -inf for the exact power everywhere."""
    with_ambient = (terms & TERMS_AMBIENT) != 0
    with_diffuse = (terms & TERMS_DIFFUSE) != 0
    with_specular = (terms & TERMS_SPECULAR) != 0
    ar = albedo[m, 0]
    ag = albedo[m, 1]
    ab = albedo[m, 2]
    r = g = b = 0.0
    if with_ambient:
        r = ka[m] * ambient[0] * ar
        g = ka[m] * ambient[1] * ag
        b = ka[m] * ambient[2] * ab
    if not (with_diffuse or with_specular):
        return r, g, b
    kd_m = kd[m] if with_diffuse else 0.0
    ks_m = ks[m]
    n_exp = shininess[m]
    vx, vy, vz = unit3(eye[0] - px, eye[1] - py, eye[2] - pz)
    for j in range(light_kind.shape[0]):
        if light_kind[j] == LIGHT_DIRECTIONAL:
            lx, ly, lz = light_vector[j, 0], light_vector[j, 1], light_vector[j, 2]
        else:
            lx, ly, lz = unit3(light_vector[j, 0] - px, light_vector[j, 1] - py,
                               light_vector[j, 2] - pz)
        ndl = nx * lx + ny * ly + nz * lz
        if ndl <= 0.0:
            continue
        ndl = min(ndl, 1.0)
        dr = kd_m * ndl
        sr = 0.0
        if with_specular and ks_m > 0.0:
            hx, hy, hz = unit3(lx + vx, ly + vy, lz + vz)
            ndh = nx * hx + ny * hy + nz * hz
            if ndh >= spec_cutoff[m]:
                sr = ks_m * specular_power(ndh, n_exp)
        r += light_radiance[j, 0] * (dr * ar + sr * specular_color[m, 0])
        g += light_radiance[j, 1] * (dr * ag + sr * specular_color[m, 1])
        b += light_radiance[j, 2] * (dr * ab + sr * specular_color[m, 2])
    return r, g, b


@njit
def blinn_phong(px, py, pz, nx, ny, nz, m, materials, lights, ambient, eye, terms):
    """Linear RGB at point p with unit normal n, material row m.

    ambient: (3,) float64 = ambient color * intensity; eye: (3,) float64.
    terms: TERMS_* mask of the terms to evaluate (the others count as zero)."""
    return blinn_phong_arrays(px, py, pz, nx, ny, nz, m, materials.albedo, materials.ka,
                              materials.kd, materials.ks, materials.shininess,
                              materials.specular_color, np.full(materials.ks.shape[0], -np.inf),
                              lights.kind, lights.vector, lights.radiance, ambient, eye, terms)


@njit
def face_unit_normal(positions, i0, i1, i2):
    """Unit geometric normal of triangle (i0, i1, i2), counter-clockwise front; (0, 0, 0) for a
    zero-area one."""
    ux = positions[i1, 0] - positions[i0, 0]
    uy = positions[i1, 1] - positions[i0, 1]
    uz = positions[i1, 2] - positions[i0, 2]
    vx = positions[i2, 0] - positions[i0, 0]
    vy = positions[i2, 1] - positions[i0, 1]
    vz = positions[i2, 2] - positions[i0, 2]
    cx = uy * vz - uz * vy
    cy = uz * vx - ux * vz
    cz = ux * vy - uy * vx
    # Relative guard: with fused multiply-add, u x u rounds to ~1e-16 |u|^2, not 0; a normal
    # from that would be noise, so such faces count as zero-area.
    scale = (ux * ux + uy * uy + uz * uz) * (vx * vx + vy * vy + vz * vz)
    if cx * cx + cy * cy + cz * cz <= 1e-24 * scale:
        return 0.0, 0.0, 0.0
    return unit3(cx, cy, cz)


@njit_parallel
def oriented_face_normals(positions, normals, faces, out):
    """out (F, 3) float64: unit geometric face normals, turned to agree with the face's vertex
    normals (so flat shading of inconsistently wound faces is not dark); zero for zero area."""
    for f in prange(faces.shape[0]):
        i0, i1, i2 = faces[f, 0], faces[f, 1], faces[f, 2]
        nx, ny, nz = face_unit_normal(positions, i0, i1, i2)
        mx = normals[i0, 0] + normals[i1, 0] + normals[i2, 0]
        my = normals[i0, 1] + normals[i1, 1] + normals[i2, 1]
        mz = normals[i0, 2] + normals[i1, 2] + normals[i2, 2]
        sign = -1.0 if nx * mx + ny * my + nz * mz < 0.0 else 1.0
        out[f, 0] = sign * nx
        out[f, 1] = sign * ny
        out[f, 2] = sign * nz


VERTEX_CHUNK = 4096


@njit
def _shade_range(v0, v1, positions, normals, vertex_material, albedo, ka, kd, ks, shininess,
                 specular_color, exact, light_kind, light_vector, light_radiance, ambient, eye,
                 terms, sign, out):
    for i in range(v0, v1):
        r, g, b = blinn_phong_arrays(positions[i, 0], positions[i, 1], positions[i, 2],
                                     sign * normals[i, 0], sign * normals[i, 1],
                                     sign * normals[i, 2], vertex_material[i], albedo, ka, kd, ks,
                                     shininess, specular_color, exact, light_kind, light_vector,
                                     light_radiance, ambient, eye, terms)
        out[i, 0] = r
        out[i, 1] = g
        out[i, 2] = b


@njit_parallel
def _shade_vertices(positions, normals, vertex_material, materials, lights, ambient, eye, terms,
                    flip_normals, out):
    # In parallel over chunks of vertices, the Materials and Lights fields passed one by one
    # (see blinn_phong_arrays): a call per vertex with the tuples cost more than the lighting.
    # terms is a run-time value (closures specialised per mask were not found in numba's cache
    # by a new process, so every run recompiled them); the terms a scene does not call for are
    # still never evaluated.
    sign = -1.0 if flip_normals else 1.0
    exact = np.full(materials.ks.shape[0], -np.inf)
    n = positions.shape[0]
    for chunk in prange((n + VERTEX_CHUNK - 1) // VERTEX_CHUNK):
        _shade_range(chunk * VERTEX_CHUNK, min((chunk + 1) * VERTEX_CHUNK, n), positions,
                     normals, vertex_material, materials.albedo, materials.ka, materials.kd,
                     materials.ks, materials.shininess, materials.specular_color, exact,
                     lights.kind, lights.vector, lights.radiance, ambient, eye, terms, sign, out)


def shade_vertices(positions, normals, vertex_material, materials, lights, ambient, eye,
                   terms, flip_normals, out):
    """Gouraud's per-vertex lighting. positions, normals: (V, 3) float64; vertex_material: (V,)
    int32; out: (V, 3) float64. flip_normals lights with -N (the back side of two-sided faces).
    terms: TERMS_* mask; the terms it leaves out are not evaluated."""
    if len(positions) <= VERTEX_CHUNK:
        # One chunk: no parallel launch (waking the worker threads costs more than this).
        _shade_range(0, len(positions), positions, normals, vertex_material, materials.albedo,
                     materials.ka, materials.kd, materials.ks, materials.shininess,
                     materials.specular_color, np.full(len(materials.ks), -np.inf), lights.kind,
                     lights.vector, lights.radiance, ambient, eye, int(terms),
                     -1.0 if flip_normals else 1.0, out)
    else:
        _shade_vertices(positions, normals, vertex_material, materials, lights, ambient, eye,
                        int(terms), bool(flip_normals), out)
