"""The colour of visible pixels: what each shading mode interpolates.

Flat takes one colour per face, Gouraud interpolates vertex colours, Phong interpolates position
and normal and lights every pixel with the Blinn-Phong terms the vertices use (lighting.py), so
the modes differ only in what is interpolated, never in coverage. Hybrid (a benchmark baseline)
is Gouraud's ambient + diffuse plus the specular term lit per pixel on faces flagged as holding
a highlight.

The work runs in passes over a list of visible pixels (a few tiles' worth, tiles.py), each pass
a small function with a plain loop over a few arrays, which the compiler turns into tight (in
part vectorised) code; the one call that cannot vectorise, the specular power, runs in its own
pass over only the pixels that need it. Small functions with few arrays also matter for a
numba-specific reason: arrays taken from a tuple or bound to a name in a large per-pixel loop
are reference-counted per pixel, and on several threads those atomic updates cost more than
the shading.
"""
from typing import NamedTuple

import numpy as np

from ..jit import njit, njit_inline
from ..modes import MODE_FLAT, MODE_GOURAUD, MODE_HYBRID, MODE_PHONG  # noqa: F401
from .lighting import (LIGHT_RADIANCE, MAT_ALBEDO, MAT_CUTOFF, MAT_KA, MAT_KD, MAT_KS,
                       MAT_SHININESS, MAT_SPECULAR, MAT_TWO_SIDED, halfway_cosine,
                       light_direction, unit3)
from .vecmath import unit_power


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


@njit
def barycentrics(n, xy, tri, w_plane, bary):
    """bary (3, >= n): perspective-correct barycentrics of the raster triangles tri[:n] at
    pixels xy (2, >= n) (x, y), from the triangles' planes (raster.Triangles.w_plane)."""
    for k in range(n):
        t = np.uint64(tri[k])  # (unsigned indices: see phong_inputs)
        x = np.float64(xy[0, k])
        y = np.float64(xy[1, k])
        q1 = w_plane[t, 0, 0] + w_plane[t, 0, 1] * x + w_plane[t, 0, 2] * y
        q2 = w_plane[t, 1, 0] + w_plane[t, 1, 1] * x + w_plane[t, 1, 2] * y
        w = w_plane[t, 2, 0] + w_plane[t, 2, 1] * x + w_plane[t, 2, 2] * y
        # 1/w > 0 at every corner and the l_i >= 0 at a covered pixel, so W > 0.
        inv = 1.0 / w
        bary[1, k] = q1 * inv
        bary[2, k] = q2 * inv
        bary[0, k] = 1.0 - q1 * inv - q2 * inv


@njit
def compose_clipped(n, tri, clip_ref, clip_bary, bary):
    """Barycentrics of clipped pieces (rare) composed into their source face's."""
    for k in range(n):
        c = clip_ref[tri[k]]
        if c < 0:
            continue
        b0, b1, b2 = bary[0, k], bary[1, k], bary[2, k]
        for j in range(3):
            bary[j, k] = b0 * clip_bary[c, 0, j] + b1 * clip_bary[c, 1, j] + b2 * clip_bary[c, 2, j]


@njit
def face_of_pixels(n, tri, tri_face, tri_flags, face_material, mat, fms):
    """fms (3, >= n) int32: source face, material and side (1: the back of a two-sided face,
    lit with -N) of each pixel."""
    for k in range(n):
        t = np.uint64(tri[k])  # (unsigned indices: see phong_inputs)
        f = np.uint64(tri_face[t])
        m = face_material[f]
        fms[0, k] = f
        fms[1, k] = m
        fms[2, k] = 1 if ((tri_flags[t] & 1) == 0 and mat[m, MAT_TWO_SIDED] != 0.0) else 0


@njit
def flat_colours(n, fms, face_rgb, rgb):
    for k in range(n):
        f, side = fms[0, k], fms[2, k]
        for c in range(3):
            rgb[c, k] = face_rgb[side, f, c]


@njit
def interpolate(n, fms, bary, faces, values, face_mask, out, row0):
    """out rows row0..row0+2 (of (>= row0 + 3, >= n)): the per-vertex values (S, V, 3)
    interpolated at each pixel, from the side fms[2] (side 0 where values has one side); only
    on faces where face_mask (F,) is set, or everywhere if face_mask is empty."""
    masked = face_mask.shape[0] > 0
    one_side = values.shape[0] == 1
    for k in range(n):
        f = fms[0, k]
        if masked and not face_mask[f]:
            continue
        side = 0 if one_side else fms[2, k]
        f = np.uint64(f)  # (unsigned indices: see phong_inputs)
        v0, v1, v2 = np.uint64(faces[f, 0]), np.uint64(faces[f, 1]), np.uint64(faces[f, 2])
        for c in range(3):
            out[row0 + c, k] = (bary[0, k] * values[side, v0, c] + bary[1, k] * values[side, v1, c]
                                + bary[2, k] * values[side, v2, c])


@njit
def interpolate_colours(n, fms, bary, faces, vertex_rgb, rgb):
    """rgb (3, >= n): vertex colours interpolated (Gouraud)."""
    interpolate(n, fms, bary, faces, vertex_rgb, np.zeros(0, np.bool_), rgb, 0)


@njit
def hybrid_base(n, fms, bary, faces, face_flag, base_rgb, rgb):
    """On faces flagged for per-pixel specular, hybrid's ambient + diffuse replaces rgb."""
    interpolate(n, fms, bary, faces, base_rgb, face_flag, rgb, 0)


@njit
def interpolate_points(n, fms, bary, faces, positions, eye, view):
    """view (6, >= n): rows 0-2 the interpolated position p, rows 3-5 V = unit(eye - p) (0 at
    the eye itself)."""
    interpolate(n, fms, bary, faces, positions.reshape((1,) + positions.shape),
                np.zeros(0, np.bool_), view, 0)
    view_vectors(n, eye, view)


@njit
def view_vectors(n, eye, view):
    """view rows 3-5 = V = unit(eye - p) from the positions p in rows 0-2 (0 at the eye)."""
    for k in range(n):
        view[3, k], view[4, k], view[5, k] = unit3(eye[0] - view[0, k], eye[1] - view[1, k],
                                                   eye[2] - view[2, k])


@njit
def interpolate_normals(n, fms, bary, faces, normals, face_normal, nrm):
    """nrm (3, >= n): interpolated and renormalised normals; a zero-length (or non-finite)
    blend falls back to the face normal; -N on the back of two-sided faces."""
    interpolate(n, fms, bary, faces, normals.reshape((1,) + normals.shape),
                np.zeros(0, np.bool_), nrm, 0)
    for k in range(n):
        nx, ny, nz = nrm[0, k], nrm[1, k], nrm[2, k]
        d = np.sqrt(nx * nx + ny * ny + nz * nz)
        s = -1.0 if fms[2, k] == 1 else 1.0
        if d > 1e-300 and d < np.inf:
            inv = s / d
            nrm[0, k] = nx * inv
            nrm[1, k] = ny * inv
            nrm[2, k] = nz * inv
        else:
            f = fms[0, k]
            nrm[0, k] = s * face_normal[f, 0]
            nrm[1, k] = s * face_normal[f, 1]
            nrm[2, k] = s * face_normal[f, 2]


@njit
def material_runs(n, fms, runs):
    """runs (>= n + 1) int32: where each run of pixels of one material starts (fms[1]), then
    n; returns the count of runs. The lighting passes take a run's material as scalars, so
    their loops read no table per pixel and vectorise (a list from one chunk of tiles is
    mostly a single run)."""
    count = 0
    for k in range(n):
        if k == 0 or fms[1, k] != fms[1, k - 1]:
            runs[count] = k
            count += 1
    runs[count] = n
    return count


@njit
def add_ambient(n_runs, runs, fms, mat, ambient, rgb):
    for r in range(n_runs):
        m = fms[1, runs[r]]
        for c in range(3):
            term = mat[m, MAT_KA] * ambient[c] * mat[m, MAT_ALBEDO + c]
            for k in range(np.uint64(runs[r]), np.uint64(runs[r + 1])):
                rgb[c, k] += term


@njit_inline
def _three(table, row, column):
    """table[row, column:column + 3] as three scalars: a light's or a run's constants, held
    in registers through the pixel loop."""
    return table[row, column], table[row, column + 1], table[row, column + 2]


@njit
def add_light(n_runs, runs, fms, nrm, view, mat, light, j, with_diffuse, with_specular,
              face_flag, flagged_only, rgb, ndh_out):
    """Light j's diffuse term into rgb; its N.H into ndh_out where the specular term is to be
    added (lit, ks > 0, N.H at or above the material's cutoff, and for hybrid a flagged face),
    -inf elsewhere. Runs of one material (material_runs)."""
    radiance0, radiance1, radiance2 = _three(light, j, LIGHT_RADIANCE)
    for r in range(n_runs):
        m = fms[1, runs[r]]
        kd = mat[m, MAT_KD]
        albedo0, albedo1, albedo2 = _three(mat, m, MAT_ALBEDO)
        shiny = mat[m, MAT_KS] > 0.0
        cutoff = mat[m, MAT_CUTOFF]
        for k in range(np.uint64(runs[r]), np.uint64(runs[r + 1])):
            nx, ny, nz = nrm[0, k], nrm[1, k], nrm[2, k]
            lx, ly, lz = light_direction(light, j, view[0, k], view[1, k], view[2, k])
            ndl = nx * lx + ny * ly + nz * lz
            lit = ndl > 0.0
            ndl = min(ndl, 1.0) if lit else 0.0
            if with_diffuse:
                dr = kd * ndl
                rgb[0, k] += radiance0 * dr * albedo0
                rgb[1, k] += radiance1 * dr * albedo1
                rgb[2, k] += radiance2 * dr * albedo2
            if with_specular:
                ndh = halfway_cosine(nx, ny, nz, lx, ly, lz, view[3, k], view[4, k], view[5, k])
                # Below the cutoff the power cannot reach a visible value (specular_cutoffs).
                use = lit and shiny and ndh >= cutoff
                ndh_out[k] = ndh if use else -np.inf
    if with_specular and flagged_only:
        # (A pass of its own: the face look-up would keep the loop above scalar.)
        for k in range(np.uint64(runs[n_runs])):
            ndh_out[k] = ndh_out[k] if face_flag[fms[0, k]] else -np.inf


@njit
def add_specular(n_runs, runs, fms, ndh, mat, light, j, rgb):
    """Light j's specular term where add_light left N.H (vecmath.unit_power: the power in
    straight-line code, so the loop vectorises; 0 added where add_light left -inf)."""
    radiance0, radiance1, radiance2 = _three(light, j, LIGHT_RADIANCE)
    for r in range(n_runs):
        m = fms[1, runs[r]]
        ks = mat[m, MAT_KS]
        shininess = mat[m, MAT_SHININESS]
        specular0, specular1, specular2 = _three(mat, m, MAT_SPECULAR)
        for k in range(np.uint64(runs[r]), np.uint64(runs[r + 1])):
            use = ndh[k] > -np.inf
            sr = ks * unit_power(ndh[k] if use else 0.0, shininess)
            sr = sr if use else 0.0
            rgb[0, k] += radiance0 * sr * specular0
            rgb[1, k] += radiance1 * sr * specular1
            rgb[2, k] += radiance2 * sr * specular2


@njit
def write_pixels(n, xy, rgb, out):
    """Store rgb (3, >= n) at pixels xy into out (H, W, 3); returns how many are non-finite
    (guarded code never makes any; the caller refuses the image if so)."""
    bad = 0
    for k in range(n):
        r, g, b = rgb[0, k], rgb[1, k], rgb[2, k]
        if not (abs(r) + abs(g) + abs(b) < np.inf):
            bad += 1
        y, x = np.uint64(xy[1, k]), np.uint64(xy[0, k])  # (unsigned: see phong_inputs)
        out[y, x, 0] = r
        out[y, x, 1] = g
        out[y, x, 2] = b
    return bad


@njit_inline
def _plane_at(planes, t, c, x, y):
    """Plane c of raster triangle t at pixel (x, y): an attribute plane's A, whose attribute
    there is A / W (attributes.py; _over_w)."""
    return planes[t, c, 0] + planes[t, c, 1] * x + planes[t, c, 2] * y


@njit_inline
def _over_w(w_plane, t, x, y):
    """1 / W at pixel (x, y) of raster triangle t (W: row 2 of w_plane, raster.Triangles)."""
    return 1.0 / _plane_at(w_plane, t, 2, x, y)


@njit_inline
def plane_colour(w_plane, planes, t, x, y):
    """(r, g, b) of raster triangle t at pixel (x, y) from its colour planes
    (attributes.colour_planes)."""
    inv = _over_w(w_plane, t, x, y)
    return (_plane_at(planes, t, 0, x, y) * inv, _plane_at(planes, t, 1, x, y) * inv,
            _plane_at(planes, t, 2, x, y) * inv)


@njit
def plane_colours(n, xy, tri, w_plane, planes, rgb):
    """rgb (3, >= n): colours from the triangles' colour planes (plane_colour)."""
    for k in range(n):
        rgb[0, k], rgb[1, k], rgb[2, k] = plane_colour(w_plane, planes, np.uint64(tri[k]),
                                                       np.float64(xy[0, k]),
                                                       np.float64(xy[1, k]))


@njit
def phong_inputs(n, xy, tri, w_plane, planes, eye, view, nrm):
    """From the Phong planes (attributes.phong_planes): view (6, >= n) rows 0-2 the position,
    rows 3-5 V = unit(eye - p) (0 at the eye itself); nrm (3, >= n) the unit normal, the face
    normal where the interpolated one has zero (or non-finite) length."""
    for k in range(n):
        # (Unsigned: a listed triangle is >= 0, and a signed index costs each look-up a
        # negative-index branch, which keeps the loop scalar.)
        t = np.uint64(tri[k])
        x = np.float64(xy[0, k])
        y = np.float64(xy[1, k])
        inv = _over_w(w_plane, t, x, y)
        view[0, k] = _plane_at(planes, t, 0, x, y) * inv
        view[1, k] = _plane_at(planes, t, 1, x, y) * inv
        view[2, k] = _plane_at(planes, t, 2, x, y) * inv
        # W > 0, so the normal plane's value has the interpolated normal's direction.
        nx = _plane_at(planes, t, 3, x, y)
        ny = _plane_at(planes, t, 4, x, y)
        nz = _plane_at(planes, t, 5, x, y)
        d = np.sqrt(nx * nx + ny * ny + nz * nz)
        usable = d > 1e-300 and d < np.inf
        inv_d = 1.0 / d if usable else 0.0
        nrm[0, k] = nx * inv_d if usable else planes[t, 6, 0]
        nrm[1, k] = ny * inv_d if usable else planes[t, 6, 1]
        nrm[2, k] = nz * inv_d if usable else planes[t, 6, 2]
    view_vectors(n, eye, view)
