"""What both highlight methods share: the error model's specular term, the edge-peak formula,
thresholds and class codes, input coercion and thread choice.

Conventions
-----------
- positions (V, 3) float64 world space; normals (V, 3) float64 unit; vertex_material (V,) int32;
  faces (F, 3) int32, counter-clockwise seen from the front; face_material (F,) int32;
  materials, lights: the tables of kernels/lighting.py (MAT_*, LIGHT_* columns).
- Edge k of a face (v0, v1, v2) runs from v_k to v_{(k+1) % 3}; its split point is m_k.
- Threshold q is in units of the specular term's contribution to the pixel value. For light j
  and material m the specular contribution at cosine c = N.H is
      S(c) = ks[m] * max_rgb(radiance[j] * specular_color[m]) * max(0, c)^shininess[m]
  (lighting.specular_scale and lighting.specular_power), and S = 0 where N.L <= 0, as vertex
  and pixel lighting light it. A (light, material) pair whose scale is 0 never splits anything.
- H = unit(L + V) with a local viewer, V = unit(eye - p), L = lighting.light_direction at p.
- Two-sided materials are also tested with -N (lighting lights a back side with -N).
- Two crossed edges leave a quadrilateral; both methods cut it along its shorter 3D diagonal
  (ties: the diagonal from the split point of the first crossed edge).
"""
from contextlib import contextmanager

import numba
import numpy as np

from ..jit import njit, njit_inline
from ..kernels.lighting import (LIGHT_COLUMNS, MAT_COLUMNS, MAT_SHININESS, MAT_TWO_SIDED,
                                halfway, light_direction, specular_power, unit3, unit3_rows)

# Chosen by measurement (max and area-weighted mean |Gouraud - Phong| of the specular term over
# icospheres, lights, shininess and q; the twin tests/naive_highlight.py:gouraud_specular_error):
# by depth 4 every series is within ~10% of its converged error, while depths 5-8 add 5-40%
# more triangles for no gain.
DEFAULT_MAX_DEPTH = 4

# A split point closer than this (in the edge parameter t, or in barycentric weight for interior
# peaks) to a vertex is not made: the vertex already sees the peak, the piece would be a sliver,
# and refusing guarantees progress, so recursion ends (METHOD.md shortfall 5).
T_EPS = 1e-6

# face_class of SplitResult: the first-level split of the parent, 2/3/4 pieces, or these.
CLASS_UNSPLIT = 0
CLASS_INTERIOR = 5

# Waking the worker threads costs more than a small pass's whole work: below this estimated
# work a kernel runs on the calling thread. Every kernel gives the same bits for any thread
# count.
PARALLEL_MIN_WORK_NS = 200_000


@njit
def specular(scale, shininess, nx, ny, nz, hx, hy, hz, lx, ly, lz):
    """S for unit normal n; 0 where N.L <= 0 (lighting lights no specular there)."""
    if nx * lx + ny * ly + nz * lz <= 0.0:
        return 0.0
    return scale * specular_power(nx * hx + ny * hy + nz * hz, shininess)


@njit_inline
def halfway_at(light, j, px, py, pz, eye):
    """H and L for light j at point p (local viewer), as vertex lighting forms them."""
    lx, ly, lz = light_direction(light, j, px, py, pz)
    vx, vy, vz = unit3(eye[0] - px, eye[1] - py, eye[2] - pz)
    hx, hy, hz = halfway(lx, ly, lz, vx, vy, vz)
    return hx, hy, hz, lx, ly, lz


@njit_inline
def sides(mat, m):
    """2 for a two-sided material (tested with N and -N), else 1."""
    return 2 if mat[m, MAT_TWO_SIDED] != 0.0 else 1


@njit
def arc_peak_t(ax, ay, az, bx, by, bz, hx, hy, hz):
    """Linear parameter t in (0, 1) of the maximum of f(t) = N(t).H / |N(t)|, N(t) = A + t (B - A),
    for unit A, B, H; -1.0 when f has no interior maximum (it then peaks at a vertex).

    Well-conditioned form of METHOD.md step 2. Write the projection of H onto the plane of the
    arc A->B as alpha A + beta B; it lies between A and B (the peak sqrt(1 - (H.m)^2),
    m = unit(A x B), is on the arc) iff alpha, beta > 0, and the chord point in that direction
    is t = beta / (alpha + beta). Up to the common factor (1 - cos^2 phi),
        beta  ~ p = H.B - cos(phi) H.A = H.(B - A) + (1 - cos phi) H.A
        alpha ~ r = H.A - cos(phi) H.B = (1 - cos phi) H.B - H.(B - A),
    with 1 - cos(phi) = |B - A|^2 / 2 and H.(B - A) taken from the difference vector, so nothing
    cancels when A and B are close. Equal normals give p = r = 0 (f constant); antiparallel ones
    give p = r = 0 too (N(t) flips through zero, the maximum is at a vertex); p / (p + r) is
    formula (7), and p + r = (1 - cos phi)(H.A + H.B) > 0 is its maximum condition."""
    dx = bx - ax
    dy = by - ay
    dz = bz - az
    one_minus_cos = 0.5 * (dx * dx + dy * dy + dz * dz)
    h_d = hx * dx + hy * dy + hz * dz
    h_a = hx * ax + hy * ay + hz * az
    h_b = hx * bx + hy * by + hz * bz
    p = h_d + one_minus_cos * h_a
    r = one_minus_cos * h_b - h_d
    # A p or r at the rounding level of its terms has a meaningless sign: the peak is at a
    # vertex (H = A gives p = 0), or the normals are antiparallel to rounding and f is flat.
    noise = 1e-15 * (abs(h_d) + one_minus_cos * (abs(h_a) + abs(h_b)))
    if not (p > noise and r > noise):
        return -1.0
    return p / (p + r)


@njit
def dist2(positions, i, j):
    """|p_i - p_j|^2."""
    dx = positions[i, 0] - positions[j, 0]
    dy = positions[i, 1] - positions[j, 1]
    dz = positions[i, 2] - positions[j, 2]
    return dx * dx + dy * dy + dz * dz


@contextmanager
def threads_for(items, ns_per_item):
    """Run the kernels inside on one thread when items * ns_per_item < PARALLEL_MIN_WORK_NS."""
    before = numba.get_num_threads()
    if before == 1 or items * ns_per_item >= PARALLEL_MIN_WORK_NS:
        yield
        return
    numba.set_num_threads(1)
    try:
        yield
    finally:
        numba.set_num_threads(before)


def coerce_inputs(positions, normals, vertex_material, faces, face_material, materials, lights,
                  eye, q, mesh_checked=False):
    """Validate and coerce the inputs to the one dtype/layout every kernel sees. mesh_checked:
    these positions, normals and faces passed before (the O(V + F) checks are skipped)."""
    positions = np.ascontiguousarray(positions, np.float64).reshape(-1, 3)
    normals = np.ascontiguousarray(normals, np.float64).reshape(-1, 3)
    vertex_material = np.ascontiguousarray(vertex_material, np.int32).reshape(-1)
    faces = np.ascontiguousarray(faces, np.int32).reshape(-1, 3)
    face_material = np.ascontiguousarray(face_material, np.int32).reshape(-1)
    eye = np.ascontiguousarray(eye, np.float64).reshape(3)
    materials = np.ascontiguousarray(materials, np.float64).reshape(-1, MAT_COLUMNS)
    lights = np.ascontiguousarray(lights, np.float64).reshape(-1, LIGHT_COLUMNS)
    n_v, n_f, n_m = positions.shape[0], faces.shape[0], materials.shape[0]
    if normals.shape[0] != n_v or vertex_material.shape[0] != n_v:
        raise ValueError("positions, normals and vertex_material must have one row per vertex")
    if face_material.shape[0] != n_f:
        raise ValueError("face_material must have one entry per face")
    if not mesh_checked and n_f and (faces.min() < 0 or faces.max() >= n_v):
        raise ValueError("faces index a vertex out of range")
    for name, idx in (("vertex_material", vertex_material), ("face_material", face_material)):
        if idx.size and (idx.min() < 0 or idx.max() >= n_m):
            raise ValueError(f"{name} indexes a material out of range")
    for name, x in (("positions", positions), ("normals", normals), ("eye", eye)):
        if not (mesh_checked and name != "eye") and not np.isfinite(x).all():
            raise ValueError(f"{name} must be finite")
    shininess = materials[:, MAT_SHININESS]
    if np.isnan(shininess).any() or (shininess < 0).any():
        raise ValueError("shininess must be >= 0")
    q = float(q)
    if not q >= 0.0:
        raise ValueError("q must be >= 0")
    return positions, normals, vertex_material, faces, face_material, materials, lights, eye, q


def unit_copy(normals):
    """(V, 3) normals made unit as the kernels round (lighting.unit3_rows)."""
    out = np.empty_like(normals)
    unit3_rows(normals, out)
    return out
