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
from .lighting import (LIGHT_DIRECTIONAL, LIGHT_KIND, LIGHT_RADIANCE, LIGHT_VECTOR, MAT_ALBEDO,
                       MAT_CUTOFF, MAT_KA, MAT_KD, MAT_KS, MAT_SHININESS, MAT_SPECULAR,
                       MAT_TWO_SIDED, TERMS_AMBIENT, TERMS_DIFFUSE, TERMS_SPECULAR,
                       halfway_cosine, light_direction, unit3)
from .vecmath import unit_power

# Rows of a chunk's span table (tiles.raster_chunk, int64: a loop over an int32 range stays
# scalar): a span is a run of visible pixels of one raster triangle in one pixel row, pixels
# start..start of the next span of the pixel list.
SPAN_TRI, SPAN_Y, SPAN_X, SPAN_START = 0, 1, 2, 3
SPAN_ROWS = 4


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
        t = tri[k]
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
        t = tri[k]
        f = tri_face[t]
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
        v0, v1, v2 = faces[f, 0], faces[f, 1], faces[f, 2]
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
def add_ambient(n, fms, mat, ambient, rgb):
    for k in range(n):
        m = fms[1, k]
        for c in range(3):
            rgb[c, k] += mat[m, MAT_KA] * ambient[c] * mat[m, MAT_ALBEDO + c]


@njit
def add_light(n, fms, nrm, view, mat, light, j, with_diffuse, with_specular, face_flag,
              flagged_only, rgb, ndh_out):
    """Light j's diffuse term into rgb; its N.H into ndh_out where the specular term is to be
    added (lit, ks > 0, N.H at or above the material's cutoff, and for hybrid a flagged face),
    -inf elsewhere."""
    for k in range(n):
        m = fms[1, k]
        nx, ny, nz = nrm[0, k], nrm[1, k], nrm[2, k]
        lx, ly, lz = light_direction(light, j, view[0, k], view[1, k], view[2, k])
        ndl = nx * lx + ny * ly + nz * lz
        lit = ndl > 0.0
        ndl = min(ndl, 1.0) if lit else 0.0
        if with_diffuse:
            dr = mat[m, MAT_KD] * ndl
            for c in range(3):
                rgb[c, k] += light[j, LIGHT_RADIANCE + c] * dr * mat[m, MAT_ALBEDO + c]
        if with_specular:
            ndh = halfway_cosine(nx, ny, nz, lx, ly, lz, view[3, k], view[4, k], view[5, k])
            # Below the cutoff the power cannot reach a visible value (specular_cutoffs).
            use = lit and mat[m, MAT_KS] > 0.0 and ndh >= mat[m, MAT_CUTOFF]
            if flagged_only and not face_flag[fms[0, k]]:
                use = False
            ndh_out[k] = ndh if use else -np.inf


@njit
def add_specular(n, fms, ndh, mat, light, j, rgb):
    """Light j's specular term where add_light left N.H (the power vectorises: vecmath)."""
    for k in range(n):
        use = ndh[k] != -np.inf
        m = fms[1, k]
        sr = mat[m, MAT_KS] * unit_power(ndh[k] if use else 0.0, mat[m, MAT_SHININESS])
        sr = sr if use else 0.0
        for c in range(3):
            rgb[c, k] += light[j, LIGHT_RADIANCE + c] * sr * mat[m, MAT_SPECULAR + c]


@njit
def write_pixels(n, xy, rgb, out):
    """Store rgb (3, >= n) at pixels xy into out (H, W, 3); returns how many are non-finite
    (guarded code never makes any; the caller refuses the image if so)."""
    bad = 0
    for k in range(n):
        r, g, b = rgb[0, k], rgb[1, k], rgb[2, k]
        if not (abs(r) + abs(g) + abs(b) < np.inf):
            bad += 1
        y, x = xy[1, k], xy[0, k]
        out[y, x, 0] = r
        out[y, x, 1] = g
        out[y, x, 2] = b
    return bad


# ---- Span passes: the attribute-plane paths -------------------------------------------------
# Each span's triangle (its planes, material and the row's plane offsets) is read once into
# scalars; the loop over the span's pixels then reads x and writes separate 1-D colour arrays
# only, so LLVM packs it 4 or 8 pixels wide: no gathers, no division checks (jit.ERROR_MODEL),
# no libm call (vecmath.unit_power), guards as selects. Measured with inspect_asm: a loop that
# reads and writes the same array (rgb[k] += ...), or writes rows of one 2-D array, stays
# scalar, so the lights accumulate in two sets of arrays, read from one and written to the other.


@njit
def plane_colour_spans(n_spans, spans, xf, w_plane, planes, r, g, b):
    """r, g, b (>= n): colours from the triangles' colour planes (attributes.colour_planes) at
    the spans' pixels; xf (n,) float64 the pixels' x."""
    for s in range(n_spans):
        t = spans[SPAN_TRI, s]
        y = np.float64(spans[SPAN_Y, s])
        w0 = w_plane[t, 2, 0] + w_plane[t, 2, 2] * y
        wx = w_plane[t, 2, 1]
        r0 = planes[t, 0, 0] + planes[t, 0, 2] * y
        g0 = planes[t, 1, 0] + planes[t, 1, 2] * y
        b0 = planes[t, 2, 0] + planes[t, 2, 2] * y
        rx, gx, bx = planes[t, 0, 1], planes[t, 1, 1], planes[t, 2, 1]
        for k in range(spans[SPAN_START, s], spans[SPAN_START, s + 1]):
            x = xf[k]
            # 1/w > 0 at every corner and the l_i >= 0 at a covered pixel, so W > 0.
            inv = 1.0 / (w0 + wx * x)
            r[k] = (r0 + rx * x) * inv
            g[k] = (g0 + gx * x) * inv
            b[k] = (b0 + bx * x) * inv


@njit_inline
def _unit_or(x, y, z, fx, fy, fz):
    """(x, y, z) / |(x, y, z)|, or (fx, fy, fz) where the length is zero or non-finite
    (branch-free: selects)."""
    d = np.sqrt(x * x + y * y + z * z)
    ok = (d > 1e-300) & (d < np.inf)
    inv = 1.0 / (d if ok else 1.0)
    return (x * inv if ok else fx), (y * inv if ok else fy), (z * inv if ok else fz)


@njit_inline
def _phong_light_run(k0, k1, xf, w0, wx, p0, px, n0, nx, fallback, eye, light_vector, point,
                     kd, ks, shininess, cutoff, radiance, specular, albedo, r_in, g_in, b_in,
                     r_out, g_out, b_out):
    """One light's diffuse and specular terms added to (r, g, b)_in at a span's pixels, into
    (r, g, b)_out. The pixel's position and normal come from the Phong planes (their values at
    the span's row, p0 and n0, and their x slopes, over w0 + wx x); the unit normal falls back
    to the face normal where the interpolated one has zero (or non-finite) length; V = 0 at
    the eye itself, L = 0 at a point light's own position."""
    ex, ey, ez = eye
    lvx, lvy, lvz = light_vector
    for k in range(k0, k1):
        x = xf[k]
        inv = 1.0 / (w0 + wx * x)  # W > 0 at a covered pixel (plane_colour_spans)
        qx = (p0[0] + px[0] * x) * inv
        qy = (p0[1] + px[1] * x) * inv
        qz = (p0[2] + px[2] * x) * inv
        # W > 0, so the normal plane's value has the interpolated normal's direction.
        ux, uy, uz = _unit_or(n0[0] + nx[0] * x, n0[1] + nx[1] * x, n0[2] + nx[2] * x,
                              fallback[0], fallback[1], fallback[2])
        vx, vy, vz = _unit_or(ex - qx, ey - qy, ez - qz, 0.0, 0.0, 0.0)
        plx, ply, plz = _unit_or(lvx - qx, lvy - qy, lvz - qz, 0.0, 0.0, 0.0)
        lx = plx if point else lvx
        ly = ply if point else lvy
        lz = plz if point else lvz
        ndl = ux * lx + uy * ly + uz * lz
        lit = ndl > 0.0
        d = kd * (min(ndl, 1.0) if lit else 0.0)
        ndh = halfway_cosine(ux, uy, uz, lx, ly, lz, vx, vy, vz)
        # Below the cutoff the power cannot reach a visible value (specular_cutoffs).
        use = lit & (ks > 0.0) & (ndh >= cutoff)
        sp = ks * unit_power(ndh if use else 0.0, shininess)
        sp = sp if use else 0.0
        r_out[k] = r_in[k] + radiance[0] * (d * albedo[0] + sp * specular[0])
        g_out[k] = g_in[k] + radiance[1] * (d * albedo[1] + sp * specular[1])
        b_out[k] = b_in[k] + radiance[2] * (d * albedo[2] + sp * specular[2])


@njit
def phong_spans(n_spans, spans, xf, w_plane, planes, tri_face, face_material, mat, light, ambient,
                eye, terms, r, g, b, r2, g2, b2):
    """Blinn-Phong at the spans' pixels from the Phong planes (attributes.phong_planes): the
    TERMS_* mask's ambient, then every light's diffuse and specular terms. Light j reads the
    colour set j % 2 ((r, g, b) or (r2, g2, b2)) and writes the other; returns the set that
    holds the result (the number of lights, mod 2)."""
    with_ambient = (terms & TERMS_AMBIENT) != 0
    with_diffuse = (terms & TERMS_DIFFUSE) != 0
    with_specular = (terms & TERMS_SPECULAR) != 0
    n_lights = light.shape[0] if (with_diffuse or with_specular) else 0
    eye3 = (eye[0], eye[1], eye[2])
    for s in range(n_spans):
        t = spans[SPAN_TRI, s]
        k0, k1 = spans[SPAN_START, s], spans[SPAN_START, s + 1]
        m = face_material[tri_face[t]]
        # The albedo is the material's here; a per-vertex colour would be a plane like the
        # position's, evaluated per pixel in _phong_light_run.
        albedo = (mat[m, MAT_ALBEDO], mat[m, MAT_ALBEDO + 1], mat[m, MAT_ALBEDO + 2])
        ka = mat[m, MAT_KA] if with_ambient else 0.0
        ar, ag, ab = ka * ambient[0] * albedo[0], ka * ambient[1] * albedo[1], ka * ambient[2] * albedo[2]
        for k in range(k0, k1):
            r[k] = ar
            g[k] = ag
            b[k] = ab
        if n_lights == 0:
            continue
        y = np.float64(spans[SPAN_Y, s])
        w0 = w_plane[t, 2, 0] + w_plane[t, 2, 2] * y
        wx = w_plane[t, 2, 1]
        p0 = (planes[t, 0, 0] + planes[t, 0, 2] * y, planes[t, 1, 0] + planes[t, 1, 2] * y,
              planes[t, 2, 0] + planes[t, 2, 2] * y)
        px = (planes[t, 0, 1], planes[t, 1, 1], planes[t, 2, 1])
        n0 = (planes[t, 3, 0] + planes[t, 3, 2] * y, planes[t, 4, 0] + planes[t, 4, 2] * y,
              planes[t, 5, 0] + planes[t, 5, 2] * y)
        nx = (planes[t, 3, 1], planes[t, 4, 1], planes[t, 5, 1])
        fallback = (planes[t, 6, 0], planes[t, 6, 1], planes[t, 6, 2])
        kd = mat[m, MAT_KD] if with_diffuse else 0.0
        ks = mat[m, MAT_KS] if with_specular else 0.0
        shininess, cutoff = mat[m, MAT_SHININESS], mat[m, MAT_CUTOFF]
        specular = (mat[m, MAT_SPECULAR], mat[m, MAT_SPECULAR + 1], mat[m, MAT_SPECULAR + 2])
        for j in range(n_lights):
            vector = (light[j, LIGHT_VECTOR], light[j, LIGHT_VECTOR + 1], light[j, LIGHT_VECTOR + 2])
            radiance = (light[j, LIGHT_RADIANCE], light[j, LIGHT_RADIANCE + 1],
                        light[j, LIGHT_RADIANCE + 2])
            point = light[j, LIGHT_KIND] != LIGHT_DIRECTIONAL
            if j % 2 == 0:
                _phong_light_run(k0, k1, xf, w0, wx, p0, px, n0, nx, fallback, eye3, vector,
                                 point, kd, ks, shininess, cutoff, radiance, specular, albedo,
                                 r, g, b, r2, g2, b2)
            else:
                _phong_light_run(k0, k1, xf, w0, wx, p0, px, n0, nx, fallback, eye3, vector,
                                 point, kd, ks, shininess, cutoff, radiance, specular, albedo,
                                 r2, g2, b2, r, g, b)
    return n_lights % 2


@njit
def write_spans(n_spans, spans, r, g, b, out):
    """Store (r, g, b) (>= n each) at the spans' pixels into out (H, W, 3); returns how many
    are non-finite (guarded code never makes any; the caller refuses the image if so)."""
    bad = 0
    for s in range(n_spans):
        y, x0 = spans[SPAN_Y, s], spans[SPAN_X, s]
        k0 = spans[SPAN_START, s]
        for k in range(k0, spans[SPAN_START, s + 1]):
            rk, gk, bk = r[k], g[k], b[k]
            bad += 0 if abs(rk) + abs(gk) + abs(bk) < np.inf else 1
            x = x0 + (k - k0)
            out[y, x, 0] = rk
            out[y, x, 1] = gk
            out[y, x, 2] = bk
    return bad
