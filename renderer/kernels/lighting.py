"""Blinn-Phong lighting: the material and light tables, and the terms that vertex lighting
(here), per-pixel lighting (pixels.py) and the split's error model (highlight/) all evaluate.

Conventions (README "Lighting"): per light,
    ambient  ka * Ia * albedo
  + Il * (kd * albedo * max(0, N.L) + ks * specular_color * max(0, N.H)^n),
specular only where N.L > 0; local viewer (V from the surface point to the eye), H = unit(L + V);
directional lights have no falloff, point lights have no distance attenuation.

Materials and lights are float64 tables, one row per material (M, MAT_COLUMNS) and per light
(L, LIGHT_COLUMNS), read through the column constants below. Kernels take them as two plain
arrays: numba reference-counts an array taken from a tuple at every access, and inside per-pixel
loops on several threads those atomic updates cost more than the lighting.
"""
import numpy as np

from numba import prange

from ..jit import njit, njit_inline, njit_parallel

LIGHT_DIRECTIONAL = 0
LIGHT_POINT = 1

# Which terms lighting evaluates (a bit mask): the effect plan (plan.py) picks one per scene and
# the kernels evaluate only those terms (the per-pixel passes for the others do not run); hybrid
# lights the specular term alone per pixel.
TERMS_AMBIENT = 1
TERMS_DIFFUSE = 2
TERMS_SPECULAR = 4
TERMS_AMBIENT_DIFFUSE = TERMS_AMBIENT | TERMS_DIFFUSE
TERMS_ALL = TERMS_AMBIENT | TERMS_DIFFUSE | TERMS_SPECULAR

# Columns of the material table: albedo (3, linear RGB), ka, kd, ks, shininess (Blinn-Phong
# exponent n >= 0), specular colour (3), the specular cutoff (specular_cutoffs; -inf: none) and
# two-sided (1.0 or 0.0).
MAT_ALBEDO, MAT_KA, MAT_KD, MAT_KS, MAT_SHININESS, MAT_SPECULAR, MAT_CUTOFF, MAT_TWO_SIDED = (
    0, 3, 4, 5, 6, 7, 10, 11)
MAT_COLUMNS = 12
# Columns of the light table: kind (LIGHT_DIRECTIONAL or LIGHT_POINT), vector (3: the unit vector
# towards a directional light, a point light's position), radiance (3: colour * intensity).
LIGHT_KIND, LIGHT_VECTOR, LIGHT_RADIANCE = 0, 1, 4
LIGHT_COLUMNS = 7


def make_materials(rows):
    """(M, MAT_COLUMNS) float64 from a list of dicts with keys albedo, ka, kd, ks, shininess,
    specular_color, two_sided; no specular cutoff."""
    table = np.zeros((len(rows), MAT_COLUMNS))
    for i, r in enumerate(rows):
        table[i, MAT_ALBEDO:MAT_ALBEDO + 3] = r["albedo"]
        table[i, MAT_KA] = r["ka"]
        table[i, MAT_KD] = r["kd"]
        table[i, MAT_KS] = r["ks"]
        table[i, MAT_SHININESS] = r["shininess"]
        table[i, MAT_SPECULAR:MAT_SPECULAR + 3] = r["specular_color"]
        table[i, MAT_CUTOFF] = -np.inf
        table[i, MAT_TWO_SIDED] = 1.0 if r["two_sided"] else 0.0
    return table


def make_lights(rows):
    """(L, LIGHT_COLUMNS) float64 from a list of dicts with keys kind ('directional'|'point'),
    vector, radiance. A directional light's vector is the direction it travels; it is stored
    negated and unit."""
    table = np.zeros((len(rows), LIGHT_COLUMNS))
    for i, r in enumerate(rows):
        v = np.asarray(r["vector"], np.float64)
        if r["kind"] == "directional":
            table[i, LIGHT_KIND] = LIGHT_DIRECTIONAL
            table[i, LIGHT_VECTOR:LIGHT_VECTOR + 3] = -v / np.linalg.norm(v)
        else:
            table[i, LIGHT_KIND] = LIGHT_POINT
            table[i, LIGHT_VECTOR:LIGHT_VECTOR + 3] = v
        table[i, LIGHT_RADIANCE:LIGHT_RADIANCE + 3] = r["radiance"]
    return table


# Per-pixel lighting skips the power where max(0, N.H)^n cannot reach this value (in linear
# pixel units, per light): a 40th of the smallest step of an 8-bit sRGB image (1/255/12.92).
SPECULAR_FLOOR = 2.0 ** -17


def specular_cutoffs(mat, light):
    """(M,) float64: per material, the cosine below which ks * specular_color * radiance *
    cos^n < SPECULAR_FLOOR for every light, so lighting may skip the power; -inf where nothing
    may be skipped (n = 0: cos^0 = 1), 2 where the term is never visible."""
    # Plain floats: the tables have a few rows, and numpy's per-call costs on them were most of
    # an empty frame's shading set-up. The same operations in the same order as numpy's.
    radiance = max((max(row[LIGHT_RADIANCE:LIGHT_RADIANCE + 3]) for row in light.tolist()),
                   default=0.0)
    out = np.full(len(mat), -np.inf)
    for m, row in enumerate(mat.tolist()):
        n = row[MAT_SHININESS]
        if n == 0.0:
            continue
        peak = row[MAT_KS] * max(row[MAT_SPECULAR:MAT_SPECULAR + 3]) * radiance
        out[m] = 2.0 if peak <= SPECULAR_FLOOR else (SPECULAR_FLOOR / peak) ** (1.0 / n)
    return out


def with_specular_cutoffs(mat, light):
    """A copy of the material table with its MAT_CUTOFF column from specular_cutoffs."""
    out = np.array(mat, np.float64)
    out[:, MAT_CUTOFF] = specular_cutoffs(out, light)
    return out


def unit_rows(v, fallback=None):
    """(N, 3) rows of v scaled to unit length as numpy rounds v / |v|, for stages that run in
    numpy; rows of zero length take fallback's row, or stay zero. (Kernels normalise with
    unit3, which rounds differently: unit3_rows.)"""
    n = np.linalg.norm(v, axis=1, keepdims=True)
    out = np.zeros_like(v) if fallback is None else np.array(fallback, np.float64)
    ok = n[:, 0] > 0.0
    out[ok] = v[ok] / n[ok]
    return out


@njit
def unit3(x, y, z):
    """(x, y, z) / |(x, y, z)|, and (0, 0, 0) for a zero or non-finite length (guarded)."""
    d = np.sqrt(x * x + y * y + z * z)
    if not (d > 1e-300) or not np.isfinite(d):
        return 0.0, 0.0, 0.0
    return x / d, y / d, z / d


@njit_parallel
def unit3_rows(vectors, out):
    """out[i] = unit3(vectors[i]) (V, 3) float64: rows normalised with the kernels' rounding."""
    for i in prange(vectors.shape[0]):
        x, y, z = unit3(vectors[i, 0], vectors[i, 1], vectors[i, 2])
        out[i, 0] = x
        out[i, 1] = y
        out[i, 2] = z


@njit_inline
def light_direction(light, j, px, py, pz):
    """L: unit vector from point p towards light j; (0, 0, 0) if p sits on a point light."""
    if light[j, LIGHT_KIND] == LIGHT_DIRECTIONAL:
        return light[j, LIGHT_VECTOR], light[j, LIGHT_VECTOR + 1], light[j, LIGHT_VECTOR + 2]
    return unit3(light[j, LIGHT_VECTOR] - px, light[j, LIGHT_VECTOR + 1] - py,
                 light[j, LIGHT_VECTOR + 2] - pz)


@njit
def halfway(lx, ly, lz, vx, vy, vz):
    """H = unit(L + V) for unit L and V; (0, 0, 0) where they cancel."""
    return unit3(lx + vx, ly + vy, lz + vz)


@njit
def halfway_cosine(nx, ny, nz, lx, ly, lz, vx, vy, vz):
    """N.H without forming H: N.(L + V) / |L + V| (0 where L and V cancel), one multiply per
    pixel instead of three. It rounds differently from N.halfway(...) in the last bit; the
    per-pixel passes use this form, vertex lighting and the split the other."""
    hx = lx + vx
    hy = ly + vy
    hz = lz + vz
    d = np.sqrt(hx * hx + hy * hy + hz * hz)
    ih = 1.0 / d if (d > 1e-300 and d < np.inf) else 0.0
    return (nx * hx + ny * hy + nz * hz) * ih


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


# Whole exponents up to this go by repeated squaring in specular_power_squaring.
SQUARING_MAX_EXPONENT = 1024


@njit_inline
def specular_power_squaring(cos_nh, shininess):
    """specular_power's value by repeated squaring where the exponent is a whole number up to
    SQUARING_MAX_EXPONENT (libm's pow otherwise): a handful of multiplies, where the adaptive
    split's estimates evaluate the power a dozen times per face and pow was a seventh of the
    split's time. Within a few ulps of specular_power, not bit-equal to it, so only the split's
    estimates use it (never a pixel or a vertex colour)."""
    c = min(max(cos_nh, 0.0), 1.0)
    if shininess == 0.0:
        return 1.0
    if c == 0.0:
        return 0.0
    if not (shininess == np.floor(shininess) and shininess <= SQUARING_MAX_EXPONENT):
        return c ** shininess
    k = np.int64(shininess)
    value = 1.0
    while k:
        if k & 1:
            value *= c
        k >>= 1
        if k:
            c *= c
    return value


@njit_inline
def specular_scale(mat, light, m, j):
    """ks * max_rgb(radiance * specular_color) for material m and light j: the largest
    contribution of the specular term to a pixel channel, at N.H = 1."""
    s = 0.0
    for c in range(3):
        s = max(s, light[j, LIGHT_RADIANCE + c] * mat[m, MAT_SPECULAR + c])
    return mat[m, MAT_KS] * s


@njit_inline
def blinn_phong(px, py, pz, nx, ny, nz, m, mat, light, ambient, eye, terms):
    """Linear RGB at point p with unit normal n, material row m of mat, every light of light.

    ambient: (3,) float64 = ambient color * intensity; eye: (3,) float64. terms: TERMS_* mask of
    the terms to evaluate (the others count as zero). The specular power is skipped where N.H
    is below the material's MAT_CUTOFF."""
    with_ambient = (terms & TERMS_AMBIENT) != 0
    with_diffuse = (terms & TERMS_DIFFUSE) != 0
    with_specular = (terms & TERMS_SPECULAR) != 0
    ar = mat[m, MAT_ALBEDO]
    ag = mat[m, MAT_ALBEDO + 1]
    ab = mat[m, MAT_ALBEDO + 2]
    r = g = b = 0.0
    if with_ambient:
        ka = mat[m, MAT_KA]
        r = ka * ambient[0] * ar
        g = ka * ambient[1] * ag
        b = ka * ambient[2] * ab
    if not (with_diffuse or with_specular):
        return r, g, b
    kd_m = mat[m, MAT_KD] if with_diffuse else 0.0
    ks_m = mat[m, MAT_KS]
    n_exp = mat[m, MAT_SHININESS]
    vx, vy, vz = unit3(eye[0] - px, eye[1] - py, eye[2] - pz)
    for j in range(light.shape[0]):
        lx, ly, lz = light_direction(light, j, px, py, pz)
        ndl = nx * lx + ny * ly + nz * lz
        if ndl <= 0.0:
            continue
        ndl = min(ndl, 1.0)
        dr = kd_m * ndl
        sr = 0.0
        if with_specular and ks_m > 0.0:
            hx, hy, hz = halfway(lx, ly, lz, vx, vy, vz)
            ndh = nx * hx + ny * hy + nz * hz
            if ndh >= mat[m, MAT_CUTOFF]:
                sr = ks_m * specular_power(ndh, n_exp)
        r += light[j, LIGHT_RADIANCE] * (dr * ar + sr * mat[m, MAT_SPECULAR])
        g += light[j, LIGHT_RADIANCE + 1] * (dr * ag + sr * mat[m, MAT_SPECULAR + 1])
        b += light[j, LIGHT_RADIANCE + 2] * (dr * ab + sr * mat[m, MAT_SPECULAR + 2])
    return r, g, b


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
def _shade_range(v0, v1, positions, normals, vertex_material, mat, light, ambient, eye, terms,
                 sign, out):
    for i in range(v0, v1):
        r, g, b = blinn_phong(positions[i, 0], positions[i, 1], positions[i, 2],
                              sign * normals[i, 0], sign * normals[i, 1], sign * normals[i, 2],
                              vertex_material[i], mat, light, ambient, eye, terms)
        out[i, 0] = r
        out[i, 1] = g
        out[i, 2] = b


@njit_parallel
def _shade_vertices(positions, normals, vertex_material, mat, light, ambient, eye, terms,
                    flip_normals, out):
    # terms is a run-time value: kernels specialised per mask as closures were not found in
    # numba's cache by a new process; the terms a scene does not call for are still never
    # evaluated.
    sign = -1.0 if flip_normals else 1.0
    n = positions.shape[0]
    for chunk in prange((n + VERTEX_CHUNK - 1) // VERTEX_CHUNK):
        _shade_range(chunk * VERTEX_CHUNK, min((chunk + 1) * VERTEX_CHUNK, n), positions,
                     normals, vertex_material, mat, light, ambient, eye, terms, sign, out)


def shade_vertices(positions, normals, vertex_material, mat, light, ambient, eye, terms,
                   flip_normals, out):
    """Gouraud's per-vertex lighting. positions, normals: (V, 3) float64; vertex_material: (V,)
    int32; mat, light: the material and light tables; out: (V, 3) float64. flip_normals lights
    with -N (the back side of two-sided faces). terms: TERMS_* mask; the terms it leaves out are
    not evaluated."""
    if len(positions) <= VERTEX_CHUNK:
        # One chunk: no parallel launch (waking the worker threads costs more than this).
        _shade_range(0, len(positions), positions, normals, vertex_material, mat, light,
                     ambient, eye, int(terms), -1.0 if flip_normals else 1.0, out)
    else:
        _shade_vertices(positions, normals, vertex_material, mat, light, ambient, eye,
                        int(terms), bool(flip_normals), out)
