"""Classify and split triangles where the specular highlight crosses them (METHOD.md steps 1-5).

Conventions
-----------
- positions (V, 3) float64 world space; normals (V, 3) float64 unit; vertex_material (V,) int32;
  faces (F, 3) int32, counter-clockwise seen from the front; face_material (F,) int32.
- Edge k of a face (v0, v1, v2) runs from v_k to v_{(k+1) % 3}; its split point is m_k.
- Threshold q is in units of the specular term's contribution to the pixel value. For light j
  and material m the specular contribution at cosine c = N.H is
      S(c) = ks[m] * max_rgb(radiance[j] * specular_color[m]) * max(0, c)^shininess[m]
  (renderer.shading.specular_power), and S = 0 where N.L <= 0, as in shading.blinn_phong.
  A (light, material) pair whose scale ks * max_rgb(...) is 0 never splits anything.
- H = unit(L + V) with a local viewer, V = unit(eye - p), L = shading.light_direction at p.
- Two-sided materials are also tested with -N (blinn_phong lights a back side with -N).
- Paper mode (split_paper) follows METHOD.md as written, one level, per-triangle H taken at the
  centroid, new vertices per triangle (so neighbours can crack). With several lights an edge is
  crossed if it is crossed for any light, at the peak of the light with the largest peak value.
- Adaptive mode (split_adaptive) decides per undirected edge, from data both neighbours share,
  splits where Gouraud's specular error |S - lerp(S)| along the edge exceeds q (at the true edge
  peak, or at the worst overshoot beside a lit vertex), inserts interior peaks, and repeats up to
  max_depth passes.
- Two crossed edges leave a quadrilateral; both modes cut it along its shorter 3D diagonal
  (ties: the diagonal from the split point of the first crossed edge).
"""
from typing import NamedTuple

import numpy as np
from numba import prange

from .jit import njit, njit_parallel
from .shading import Lights, Materials, light_direction, specular_power, unit3

# Chosen by measurement: icospheres of 320 and 1280 faces, a directional and a point light,
# shininess 20, 200, 2000, q = 0.01 and 0.05, max_depth 0..8; error = max and area-weighted mean
# |Gouraud - Phong| of the specular term over random points of every piece (the twin
# tests/naive_highlight.py:gouraud_specular_error). By depth 4 every series is within ~10% of its
# converged error (e.g. 320 faces, n = 200, q = 0.01: max error 0.90 unsplit, 0.46/0.25/0.10/
# 0.033 at depths 1-4, 0.026 at 5-8) while depths 5-8 add 5-40% more triangles for no gain.
DEFAULT_MAX_DEPTH = 4

# A split point closer than this (in the edge parameter t, or in barycentric weight for interior
# peaks) to a vertex is not made: the vertex already sees the peak, the piece would be a sliver,
# and refusing guarantees progress, so recursion ends (METHOD.md shortfall 5).
T_EPS = 1e-6

# Gouraud's worst error along an edge is searched on EDGE_SAMPLES cell centres uniform in t and
# as many uniform in arc angle, then EDGE_REFINE_LEVELS times on EDGE_REFINE points around the
# best so far, each level within one step of the previous (final resolution: the best sample's
# bracket / 9 / 4.5).
EDGE_SAMPLES = 16
EDGE_REFINE = 8
EDGE_REFINE_LEVELS = 2

CLASS_UNSPLIT = 0
CLASS_INTERIOR = 5


class SplitResult(NamedTuple):
    positions: np.ndarray        # (V2, 3) float64, world space; input vertices first, unchanged
    normals: np.ndarray          # (V2, 3) float64, unit
    vertex_material: np.ndarray  # (V2,) int32
    faces: np.ndarray            # (F2, 3) int32, winding of the parent kept
    face_parent: np.ndarray      # (F2,) int32, input face each piece comes from
    face_class: np.ndarray       # (F2,) int8: first-level split of the parent, 0/2/3/4/5
    face_depth: np.ndarray       # (F2,) int8: pass that produced the piece (0 = original)
    stats: dict


# ---------------------------------------------------------------------------------------------
# Scalar helpers shared by both modes
# ---------------------------------------------------------------------------------------------

@njit
def _specular_scale(materials, lights, m, j):
    """ks[m] * max_rgb(radiance[j] * specular_color[m]): S at N.H = 1 for light j, material m."""
    s = 0.0
    for c in range(3):
        s = max(s, lights.radiance[j, c] * materials.specular_color[m, c])
    return materials.ks[m] * s


@njit
def _halfway(lights, j, px, py, pz, eye):
    """H and L for light j at point p (local viewer), exactly as blinn_phong forms them."""
    lx, ly, lz = light_direction(lights, j, px, py, pz)
    vx, vy, vz = unit3(eye[0] - px, eye[1] - py, eye[2] - pz)
    hx, hy, hz = unit3(lx + vx, ly + vy, lz + vz)
    return hx, hy, hz, lx, ly, lz


@njit
def _specular(scale, shininess, nx, ny, nz, hx, hy, hz, lx, ly, lz):
    """S for unit normal n; 0 where N.L <= 0 (blinn_phong lights no specular there)."""
    if nx * lx + ny * ly + nz * lz <= 0.0:
        return 0.0
    return scale * specular_power(nx * hx + ny * hy + nz * hz, shininess)


@njit
def _arc_peak_t(ax, ay, az, bx, by, bz, hx, hy, hz):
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
def _rot3(k, x0, x1, x2):
    """(x_k, x_{k+1}, x_{k+2}) with indices mod 3."""
    if k == 0:
        return x0, x1, x2
    if k == 1:
        return x1, x2, x0
    return x2, x0, x1


@njit
def _dist2(positions, i, j):
    dx = positions[i, 0] - positions[j, 0]
    dy = positions[i, 1] - positions[j, 1]
    dz = positions[i, 2] - positions[j, 2]
    return dx * dx + dy * dy + dz * dz


@njit
def _put(out_faces, o, a, b, c):
    out_faces[o, 0] = a
    out_faces[o, 1] = b
    out_faces[o, 2] = c


@njit
def _emit_pieces(out_faces, o, v0, v1, v2, m0, m1, m2, centre, positions):
    """Write the pieces of face (v0, v1, v2) at out_faces[o:], METHOD.md step 5 (Fig. 4).

    m_k: vertex splitting edge k, or -1; centre: interior vertex (fan of 3), or -1. Every piece
    lists its corners in the parent's boundary order, so the winding is kept. Returns the count."""
    if centre >= 0:
        _put(out_faces, o, v0, v1, centre)
        _put(out_faces, o + 1, v1, v2, centre)
        _put(out_faces, o + 2, v2, v0, centre)
        return 3
    n_split = (m0 >= 0) + (m1 >= 0) + (m2 >= 0)
    if n_split == 0:
        _put(out_faces, o, v0, v1, v2)
        return 1
    if n_split == 3:
        _put(out_faces, o, v0, m0, m2)
        _put(out_faces, o + 1, m0, v1, m1)
        _put(out_faces, o + 2, m2, m1, v2)
        _put(out_faces, o + 3, m0, m1, m2)
        return 4
    if n_split == 1:
        # One crossed edge a-b at p: join p to the opposite vertex c.
        k = 0 if m0 >= 0 else (1 if m1 >= 0 else 2)
        a, b, c = _rot3(k, v0, v1, v2)
        p, _, _ = _rot3(k, m0, m1, m2)
        _put(out_faces, o, a, p, c)
        _put(out_faces, o + 1, p, b, c)
        return 2
    # Two crossed edges a-b (at p) and b-c (at r): corner triangle p-b-r and quadrilateral
    # a-p-r-c cut along its shorter diagonal (local to this face, so neighbours need not agree).
    missing = 0 if m0 < 0 else (1 if m1 < 0 else 2)
    k = (missing + 1) % 3
    a, b, c = _rot3(k, v0, v1, v2)
    p, r, _ = _rot3(k, m0, m1, m2)
    _put(out_faces, o, p, b, r)
    if _dist2(positions, p, c) <= _dist2(positions, a, r):
        _put(out_faces, o + 1, a, p, c)
        _put(out_faces, o + 2, p, r, c)
    else:
        _put(out_faces, o + 1, a, p, r)
        _put(out_faces, o + 2, a, r, c)
    return 3


@njit_parallel
def _unit_rows(vectors, out):
    """out[i] = unit3(vectors[i]); zero rows stay zero."""
    for i in prange(vectors.shape[0]):
        x, y, z = unit3(vectors[i, 0], vectors[i, 1], vectors[i, 2])
        out[i, 0] = x
        out[i, 1] = y
        out[i, 2] = z


@njit_parallel
def _fill_pieces(faces, edge_point, centre_point, offsets, positions, face_parent, face_class,
                 face_depth, level, set_class, out_faces, out_parent, out_class, out_depth):
    """Split every face into its pieces at its prefix-sum offset (count, scan, fill).

    edge_point (F, 3) int32: vertex on edge k or -1; centre_point (F,) int32 or -1; offsets (F,)
    int64. Pieces of a split face get depth `level`; set_class marks the first level, where the
    class (2/3/4 pieces, 5 interior) is recorded; later levels keep the original face's class."""
    for f in prange(faces.shape[0]):
        o = offsets[f]
        n = _emit_pieces(out_faces, o, faces[f, 0], faces[f, 1], faces[f, 2],
                         edge_point[f, 0], edge_point[f, 1], edge_point[f, 2], centre_point[f],
                         positions)
        cls = face_class[f]
        depth = face_depth[f]
        if n > 1:
            depth = level
            if set_class:
                cls = CLASS_INTERIOR if centre_point[f] >= 0 else n
        for i in range(n):
            out_parent[o + i] = face_parent[f]
            out_class[o + i] = cls
            out_depth[o + i] = depth


# ---------------------------------------------------------------------------------------------
# Paper mode
# ---------------------------------------------------------------------------------------------

@njit_parallel
def _paper_classify(faces, positions, normals, face_material, materials, lights, eye, q,
                    split_t):
    """split_t (F, 3) float64: parameter of the crossing on edge k (from v_k), or -1.

    METHOD.md as written: H constant from the centroid; test (1) on raw cosine differences;
    formula (7) on the edges whose inequality failed; crossed if S at the peak exceeds q."""
    for f in prange(faces.shape[0]):
        i0 = faces[f, 0]
        i1 = faces[f, 1]
        i2 = faces[f, 2]
        m = face_material[f]
        cx = (positions[i0, 0] + positions[i1, 0] + positions[i2, 0]) / 3.0
        cy = (positions[i0, 1] + positions[i1, 1] + positions[i2, 1]) / 3.0
        cz = (positions[i0, 2] + positions[i1, 2] + positions[i2, 2]) / 3.0
        n_sides = 2 if materials.two_sided[m] else 1
        for k in range(3):
            a = faces[f, k]
            b = faces[f, (k + 1) % 3]
            split_t[f, k] = -1.0
            best_value = -1.0
            for j in range(lights.kind.shape[0]):
                scale = _specular_scale(materials, lights, m, j)
                if not (scale > 0.0):
                    continue
                hx0, hy0, hz0, lx0, ly0, lz0 = _halfway(lights, j, cx, cy, cz, eye)
                for side in range(n_sides):
                    sg = 1.0 if side == 0 else -1.0
                    hx, hy, hz = sg * hx0, sg * hy0, sg * hz0
                    lx, ly, lz = sg * lx0, sg * ly0, sg * lz0
                    # Step 1, test (1): cos(gamma) = N_A.H, cos(beta) = N_B.H.
                    cos_a = normals[a, 0] * hx + normals[a, 1] * hy + normals[a, 2] * hz
                    cos_b = normals[b, 0] * hx + normals[b, 1] * hy + normals[b, 2] * hz
                    if abs(cos_a - cos_b) <= q:
                        continue
                    # Step 2, formula (7). A maximum needs (1 - cos phi)(cos b + cos a) > 0;
                    # this also guards 0/0 at equal normals and the sum going to 0.
                    cos_phi = (normals[a, 0] * normals[b, 0] + normals[a, 1] * normals[b, 1]
                               + normals[a, 2] * normals[b, 2])
                    den = (1.0 - cos_phi) * (cos_b + cos_a)
                    if not (den > 0.0):
                        continue
                    t = (cos_b - cos_a * cos_phi) / den
                    if not (t > 0.0 and t < 1.0):
                        continue
                    # Steps 3-4: S at the peak against q.
                    nx, ny, nz = unit3(normals[a, 0] + t * (normals[b, 0] - normals[a, 0]),
                                       normals[a, 1] + t * (normals[b, 1] - normals[a, 1]),
                                       normals[a, 2] + t * (normals[b, 2] - normals[a, 2]))
                    value = _specular(scale, materials.shininess[m], nx, ny, nz,
                                      hx, hy, hz, lx, ly, lz)
                    if value > q and value > best_value:
                        best_value = value
                        split_t[f, k] = t


@njit
def _face_unit_normal(positions, i0, i1, i2):
    ux = positions[i1, 0] - positions[i0, 0]
    uy = positions[i1, 1] - positions[i0, 1]
    uz = positions[i1, 2] - positions[i0, 2]
    vx = positions[i2, 0] - positions[i0, 0]
    vy = positions[i2, 1] - positions[i0, 1]
    vz = positions[i2, 2] - positions[i0, 2]
    return unit3(uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx)


@njit_parallel
def _paper_vertices(faces, split_t, vertex_offsets, n_vertices, positions, normals,
                    face_material, out_positions, out_normals, out_material, edge_point):
    """New per-triangle vertices at P_A + t (P_B - P_A), normal unit(N_A + t (N_B - N_A))
    (METHOD.md step 5, 3D form); a zero interpolated normal falls back to the face normal, then
    to N_A. Rows are local to the new-vertex block; edge_point gets global vertex indices."""
    for f in prange(faces.shape[0]):
        o = vertex_offsets[f]
        for k in range(3):
            edge_point[f, k] = -1
            t = split_t[f, k]
            if not (t > 0.0):
                continue
            a = faces[f, k]
            b = faces[f, (k + 1) % 3]
            for c in range(3):
                out_positions[o, c] = positions[a, c] + t * (positions[b, c] - positions[a, c])
            nx, ny, nz = unit3(normals[a, 0] + t * (normals[b, 0] - normals[a, 0]),
                               normals[a, 1] + t * (normals[b, 1] - normals[a, 1]),
                               normals[a, 2] + t * (normals[b, 2] - normals[a, 2]))
            if nx == 0.0 and ny == 0.0 and nz == 0.0:
                nx, ny, nz = _face_unit_normal(positions, faces[f, 0], faces[f, 1], faces[f, 2])
            if nx == 0.0 and ny == 0.0 and nz == 0.0:
                nx, ny, nz = normals[a, 0], normals[a, 1], normals[a, 2]
            out_normals[o, 0] = nx
            out_normals[o, 1] = ny
            out_normals[o, 2] = nz
            out_material[o] = face_material[f]
            edge_point[f, k] = n_vertices + o
            o += 1


# ---------------------------------------------------------------------------------------------
# Adaptive mode
# ---------------------------------------------------------------------------------------------

@njit
def _gouraud_error(t, ax, ay, az, bx, by, bz, s_a, s_b, scale, n_exp, hx, hy, hz, lx, ly, lz):
    """S(N(t)) - lerp(S_a, S_b, t): what plain Gouraud misses (> 0) or overshoots (< 0) at t."""
    nx, ny, nz = unit3(ax + t * (bx - ax), ay + t * (by - ay), az + t * (bz - az))
    s = _specular(scale, n_exp, nx, ny, nz, hx, hy, hz, lx, ly, lz)
    return s - ((1.0 - t) * s_a + t * s_b)


@njit
def _t_of_angle(psi, phi):
    """Chord parameter t whose direction unit(N(t)) is psi from A on the arc A->B of angle phi
    (law of sines in the triangle O, A, B); 1/2 when the arc is degenerate."""
    sa = np.sin(psi)
    sb = np.sin(phi - psi)
    if not (sa + sb > 0.0):
        return 0.5
    return sa / (sa + sb)


@njit
def _edge_worst(ax, ay, az, bx, by, bz, scale, n_exp, hx, hy, hz, lx, ly, lz, floor):
    """(|error|, t) of Gouraud's largest specular error along edge A->B for one light, or
    (floor, -1) when it cannot exceed floor.

    Candidates: the true peak of f (closed form, _arc_peak_t), where a highlight between dark
    vertices is lost; and the largest |S - lerp| elsewhere (Gouraud smearing a vertex's
    highlight along the edge, or the jump of S where N.L turns positive), searched on fixed
    samples (EDGE_SAMPLES and the refinement), so both neighbours of an edge get the same bits."""
    s_a = _specular(scale, n_exp, ax, ay, az, hx, hy, hz, lx, ly, lz)
    s_b = _specular(scale, n_exp, bx, by, bz, hx, hy, hz, lx, ly, lz)
    t_peak = _arc_peak_t(ax, ay, az, bx, by, bz, hx, hy, hz)
    has_peak = t_peak > T_EPS and t_peak < 1.0 - T_EPS
    # Largest N.H along the edge (the N.L cut ignored: S can jump up where N.L turns positive).
    f_max = max(ax * hx + ay * hy + az * hz, bx * hx + by * hy + bz * hz)
    peak_error = 0.0
    if has_peak:
        nx, ny, nz = unit3(ax + t_peak * (bx - ax), ay + t_peak * (by - ay),
                           az + t_peak * (bz - az))
        f_max = max(f_max, nx * hx + ny * hy + nz * hz)
        peak_error = _gouraud_error(t_peak, ax, ay, az, bx, by, bz, s_a, s_b, scale, n_exp,
                                    hx, hy, hz, lx, ly, lz)
    # S and its interpolation both lie in [0, scale f_max^n], so |error| is no larger: most
    # edges stop here.
    if not (scale * specular_power(f_max, n_exp) > floor):
        return floor, -1.0
    best = floor
    best_t = -1.0
    if has_peak and peak_error > best:
        best = peak_error
        best_t = t_peak
    # Coarse grids, uniform in t (where lerp is linear) and uniform in the angle psi from A
    # (where Phong's normal moves evenly; on a wide edge N(t) sweeps most of the arc in a short
    # stretch of t), then a finer grid in t twice around the worst sample.
    cross_x = ay * bz - az * by
    cross_y = az * bx - ax * bz
    cross_z = ax * by - ay * bx
    phi = np.arctan2(np.sqrt(cross_x * cross_x + cross_y * cross_y + cross_z * cross_z),
                     ax * bx + ay * by + az * bz)
    cell = 1.0 / EDGE_SAMPLES
    grid_best = -1.0
    grid_t = -1.0
    grid_lo = 0.0
    grid_hi = 1.0
    # Where N(t).L crosses 0, S jumps (no specular on the unlit side): the lit side of the
    # crossing is a candidate too, as a lit window can be narrower than any grid.
    l_a = ax * lx + ay * ly + az * lz
    l_b = bx * lx + by * ly + bz * lz
    t_cut = -1.0
    if (l_a > 0.0) != (l_b > 0.0):
        t_cut = l_a / (l_a - l_b)
        t_cut += 1e-9 if l_b > 0.0 else -1e-9
    for i in range(2 * EDGE_SAMPLES + 1):
        if i == 2 * EDGE_SAMPLES:
            if not (t_cut > T_EPS and t_cut < 1.0 - T_EPS):
                continue
            t = t_cut
            lo = t_cut - cell
            hi = t_cut + cell
        elif i < EDGE_SAMPLES:
            t = (i + 0.5) * cell
            lo = t - cell
            hi = t + cell
        else:
            psi = (i - EDGE_SAMPLES + 0.5) * cell * phi
            t = _t_of_angle(psi, phi)
            lo = _t_of_angle(max(psi - cell * phi, 0.0), phi)
            hi = _t_of_angle(min(psi + cell * phi, phi), phi)
        e = abs(_gouraud_error(t, ax, ay, az, bx, by, bz, s_a, s_b, scale, n_exp,
                               hx, hy, hz, lx, ly, lz))
        if e > grid_best:
            grid_best = e
            grid_t = t
            grid_lo = lo
            grid_hi = hi
    for level in range(EDGE_REFINE_LEVELS):
        step = (grid_hi - grid_lo) / (EDGE_REFINE + 1)
        start = grid_lo
        centre = grid_t
        for i in range(EDGE_REFINE):
            t = start + (i + 1) * step
            if not (t > T_EPS and t < 1.0 - T_EPS):
                continue
            e = abs(_gouraud_error(t, ax, ay, az, bx, by, bz, s_a, s_b, scale, n_exp,
                                   hx, hy, hz, lx, ly, lz))
            if e > grid_best:
                grid_best = e
                centre = t
        grid_t = centre
        grid_lo = centre - step
        grid_hi = centre + step
    if grid_best > best:
        best = grid_best
        best_t = grid_t
    return best, best_t


@njit_parallel
def _decide_edges(edge_lo, edge_hi, positions, normals, vertex_material, materials, lights, eye,
                  q, split_t, split_error):
    """split_t (E,) float64: where to split edge lo->hi (canonical orientation), or -1;
    split_error (E,) float64: Gouraud's specular error there (q when not split).

    Decided from the edge alone (endpoints, their normals and materials, H at the edge's 3D
    midpoint), so both faces sharing it agree bit for bit. Split where Gouraud's largest error
    along the edge exceeds q for any light, at the point of the largest error (METHOD.md
    shortfalls 1, 3, 4): the true peak, or the worst overshoot next to a lit vertex."""
    for e in prange(edge_lo.shape[0]):
        a = edge_lo[e]
        b = edge_hi[e]
        best_error = q
        best_t = -1.0
        if _dist2(positions, a, b) > 0.0:  # zero-length edge: nothing to split
            ax, ay, az = normals[a, 0], normals[a, 1], normals[a, 2]
            bx, by, bz = normals[b, 0], normals[b, 1], normals[b, 2]
            mx = 0.5 * (positions[a, 0] + positions[b, 0])
            my = 0.5 * (positions[a, 1] + positions[b, 1])
            mz = 0.5 * (positions[a, 2] + positions[b, 2])
            for j in range(lights.kind.shape[0]):
                hx0, hy0, hz0, lx0, ly0, lz0 = _halfway(lights, j, mx, my, mz, eye)
                for end in range(2):
                    m = vertex_material[a] if end == 0 else vertex_material[b]
                    if end == 1 and m == vertex_material[a]:
                        continue
                    scale = _specular_scale(materials, lights, m, j)
                    if not (scale > 0.0):
                        continue
                    n_sides = 2 if materials.two_sided[m] else 1
                    for side in range(n_sides):
                        sg = 1.0 if side == 0 else -1.0
                        error, t = _edge_worst(ax, ay, az, bx, by, bz, scale,
                                               materials.shininess[m], sg * hx0, sg * hy0,
                                               sg * hz0, sg * lx0, sg * ly0, sg * lz0,
                                               best_error)
                        if t >= 0.0 and error > best_error:
                            best_error = error
                            best_t = t
        split_t[e] = best_t
        split_error[e] = best_error


@njit_parallel
def _edge_points(edge_lo, edge_hi, split_t, split_edges, positions, normals, vertex_material,
                 out_positions, out_normals, out_material):
    """One shared vertex per split edge, from the canonical orientation lo->hi only; a zero
    interpolated normal falls back to N_lo. Material: the lower-index endpoint's."""
    for i in prange(split_edges.shape[0]):
        e = split_edges[i]
        a = edge_lo[e]
        b = edge_hi[e]
        t = split_t[e]
        for c in range(3):
            out_positions[i, c] = positions[a, c] + t * (positions[b, c] - positions[a, c])
        nx, ny, nz = unit3(normals[a, 0] + t * (normals[b, 0] - normals[a, 0]),
                           normals[a, 1] + t * (normals[b, 1] - normals[a, 1]),
                           normals[a, 2] + t * (normals[b, 2] - normals[a, 2]))
        if nx == 0.0 and ny == 0.0 and nz == 0.0:
            nx, ny, nz = normals[a, 0], normals[a, 1], normals[a, 2]
        out_normals[i, 0] = nx
        out_normals[i, 1] = ny
        out_normals[i, 2] = nz
        out_material[i] = vertex_material[a]


@njit
def _interior_peak(i0, i1, i2, positions, normals, m, materials, lights, eye, q):
    """Barycentric weights (w0, w1, w2, error) of the interior highlight with the largest Gouraud
    error above q, or error -1 (METHOD.md shortfall 2).

    H (at the centroid) is inside the spherical triangle of the normals iff
    H = b0 N0 + b1 N1 + b2 N2 with all b > 0 (Cramer: b_k ~ H.(N_{k+1} x N_{k+2}) / det). The
    piece vertex there gets normal unit(N(b)), and Gouraud's error is S there minus the
    barycentric mix of the corner S values."""
    best_error = q
    w0b, w1b, w2b = -1.0, -1.0, -1.0
    # Zero-area face: nothing inside to show.
    ux = positions[i1, 0] - positions[i0, 0]
    uy = positions[i1, 1] - positions[i0, 1]
    uz = positions[i1, 2] - positions[i0, 2]
    vx = positions[i2, 0] - positions[i0, 0]
    vy = positions[i2, 1] - positions[i0, 1]
    vz = positions[i2, 2] - positions[i0, 2]
    cx_, cy_, cz_ = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    if not (cx_ * cx_ + cy_ * cy_ + cz_ * cz_ > 0.0):
        return w0b, w1b, w2b, -1.0
    ax, ay, az = normals[i0, 0], normals[i0, 1], normals[i0, 2]
    bx, by, bz = normals[i1, 0], normals[i1, 1], normals[i1, 2]
    qx, qy, qz = normals[i2, 0], normals[i2, 1], normals[i2, 2]
    # Cross products of the normals: n12 = N1 x N2, n20 = N2 x N0, n01 = N0 x N1.
    n12x, n12y, n12z = by * qz - bz * qy, bz * qx - bx * qz, bx * qy - by * qx
    n20x, n20y, n20z = qy * az - qz * ay, qz * ax - qx * az, qx * ay - qy * ax
    n01x, n01y, n01z = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    det = ax * n12x + ay * n12y + az * n12z
    if det == 0.0:
        return w0b, w1b, w2b, -1.0  # coplanar normals: the cone is flat, edges cover it
    px = (positions[i0, 0] + positions[i1, 0] + positions[i2, 0]) / 3.0
    py = (positions[i0, 1] + positions[i1, 1] + positions[i2, 1]) / 3.0
    pz = (positions[i0, 2] + positions[i1, 2] + positions[i2, 2]) / 3.0
    n_exp = materials.shininess[m]
    n_sides = 2 if materials.two_sided[m] else 1
    for j in range(lights.kind.shape[0]):
        scale = _specular_scale(materials, lights, m, j)
        if not (scale > 0.0):
            continue
        hx0, hy0, hz0, lx0, ly0, lz0 = _halfway(lights, j, px, py, pz, eye)
        for side in range(n_sides):
            sg = 1.0 if side == 0 else -1.0
            hx, hy, hz = sg * hx0, sg * hy0, sg * hz0
            lx, ly, lz = sg * lx0, sg * ly0, sg * lz0
            # Signed so that positive means the weight of +H (not -H) is positive.
            b0 = (hx * n12x + hy * n12y + hz * n12z) * det
            b1 = (hx * n20x + hy * n20y + hz * n20z) * det
            b2 = (hx * n01x + hy * n01y + hz * n01z) * det
            if not (b0 > 0.0 and b1 > 0.0 and b2 > 0.0):
                continue
            total = b0 + b1 + b2
            w0 = b0 / total
            w1 = b1 / total
            w2 = b2 / total
            if not (w0 > T_EPS and w1 > T_EPS and w2 > T_EPS):
                continue  # on (or a hair from) an edge or vertex: the edge test covers it
            nx, ny, nz = unit3(w0 * ax + w1 * bx + w2 * qx, w0 * ay + w1 * by + w2 * qy,
                               w0 * az + w1 * bz + w2 * qz)
            peak = _specular(scale, n_exp, nx, ny, nz, hx, hy, hz, lx, ly, lz)
            s0 = _specular(scale, n_exp, ax, ay, az, hx, hy, hz, lx, ly, lz)
            s1 = _specular(scale, n_exp, bx, by, bz, hx, hy, hz, lx, ly, lz)
            s2 = _specular(scale, n_exp, qx, qy, qz, hx, hy, hz, lx, ly, lz)
            error = peak - (w0 * s0 + w1 * s1 + w2 * s2)
            if error > best_error:
                best_error = error
                w0b, w1b, w2b = w0, w1, w2
    if w0b < 0.0:
        return w0b, w1b, w2b, -1.0
    return w0b, w1b, w2b, best_error


@njit_parallel
def _decide_interior(faces, has_split_edge, positions, normals, face_material, materials, lights,
                     eye, q, weights):
    """weights (F, 3) float64: barycentric weights of an interior vertex to insert, or -1 rows.
    Only faces with no split edge in this pass qualify."""
    for f in prange(faces.shape[0]):
        weights[f, 0] = -1.0
        weights[f, 1] = -1.0
        weights[f, 2] = -1.0
        if has_split_edge[f]:
            continue
        w0, w1, w2, error = _interior_peak(faces[f, 0], faces[f, 1], faces[f, 2], positions,
                                           normals, face_material[f], materials, lights, eye, q)
        if error > q:
            weights[f, 0] = w0
            weights[f, 1] = w1
            weights[f, 2] = w2


@njit_parallel
def _interior_points(faces, weights, interior_faces, positions, normals, face_material,
                     out_positions, out_normals, out_material):
    """Interior vertex of face f at the b-weighted position, normal unit(N(b))."""
    for i in prange(interior_faces.shape[0]):
        f = interior_faces[i]
        i0 = faces[f, 0]
        i1 = faces[f, 1]
        i2 = faces[f, 2]
        w0 = weights[f, 0]
        w1 = weights[f, 1]
        w2 = weights[f, 2]
        for c in range(3):
            out_positions[i, c] = w0 * positions[i0, c] + w1 * positions[i1, c] + w2 * positions[i2, c]
        nx, ny, nz = unit3(w0 * normals[i0, 0] + w1 * normals[i1, 0] + w2 * normals[i2, 0],
                           w0 * normals[i0, 1] + w1 * normals[i1, 1] + w2 * normals[i2, 1],
                           w0 * normals[i0, 2] + w1 * normals[i1, 2] + w2 * normals[i2, 2])
        if nx == 0.0 and ny == 0.0 and nz == 0.0:
            nx, ny, nz = normals[i0, 0], normals[i0, 1], normals[i0, 2]
        out_normals[i, 0] = nx
        out_normals[i, 1] = ny
        out_normals[i, 2] = nz
        out_material[i] = face_material[f]


def _unique_edges(faces, n_vertices):
    """Unique undirected edges of faces (F, 3) int32, canonical lower -> higher index.
    Returns edge_lo (E,) int32, edge_hi (E,) int32, face_edge (F, 3) int32 (edge k of face f)."""
    a = faces.astype(np.int64)
    b = np.roll(a, -1, axis=1)
    key = np.minimum(a, b) * n_vertices + np.maximum(a, b)
    unique, inverse = np.unique(key.ravel(), return_inverse=True)
    edge_lo = (unique // n_vertices).astype(np.int32)
    edge_hi = (unique % n_vertices).astype(np.int32)
    return edge_lo, edge_hi, inverse.reshape(-1, 3).astype(np.int32)


# ---------------------------------------------------------------------------------------------
# Python wrappers
# ---------------------------------------------------------------------------------------------

def _coerce(positions, normals, vertex_material, faces, face_material, materials, lights, eye,
            q):
    """Validate and coerce the inputs to the one dtype/layout every kernel sees."""
    positions = np.ascontiguousarray(positions, np.float64).reshape(-1, 3)
    normals = np.ascontiguousarray(normals, np.float64).reshape(-1, 3)
    vertex_material = np.ascontiguousarray(vertex_material, np.int32).reshape(-1)
    faces = np.ascontiguousarray(faces, np.int32).reshape(-1, 3)
    face_material = np.ascontiguousarray(face_material, np.int32).reshape(-1)
    eye = np.ascontiguousarray(eye, np.float64).reshape(3)
    materials = Materials(
        np.ascontiguousarray(materials.albedo, np.float64).reshape(-1, 3),
        np.ascontiguousarray(materials.ka, np.float64).reshape(-1),
        np.ascontiguousarray(materials.kd, np.float64).reshape(-1),
        np.ascontiguousarray(materials.ks, np.float64).reshape(-1),
        np.ascontiguousarray(materials.shininess, np.float64).reshape(-1),
        np.ascontiguousarray(materials.specular_color, np.float64).reshape(-1, 3),
        np.ascontiguousarray(materials.two_sided, np.bool_).reshape(-1))
    lights = Lights(np.ascontiguousarray(lights.kind, np.int32).reshape(-1),
                    np.ascontiguousarray(lights.vector, np.float64).reshape(-1, 3),
                    np.ascontiguousarray(lights.radiance, np.float64).reshape(-1, 3))
    n_v, n_f, n_m = positions.shape[0], faces.shape[0], materials.ks.shape[0]
    if normals.shape[0] != n_v or vertex_material.shape[0] != n_v:
        raise ValueError("positions, normals and vertex_material must have one row per vertex")
    if face_material.shape[0] != n_f:
        raise ValueError("face_material must have one entry per face")
    if n_f and (faces.min() < 0 or faces.max() >= n_v):
        raise ValueError("faces index a vertex out of range")
    for name, idx in (("vertex_material", vertex_material), ("face_material", face_material)):
        if idx.size and (idx.min() < 0 or idx.max() >= n_m):
            raise ValueError(f"{name} indexes a material out of range")
    for name, x in (("positions", positions), ("normals", normals), ("eye", eye)):
        if not np.isfinite(x).all():
            raise ValueError(f"{name} must be finite")
    if np.isnan(materials.shininess).any() or (materials.shininess < 0).any():
        raise ValueError("shininess must be >= 0")
    q = float(q)
    if not q >= 0.0:
        raise ValueError("q must be >= 0")
    return positions, normals, vertex_material, faces, face_material, materials, lights, eye, q


def _unit_copy(normals):
    out = np.empty_like(normals)
    _unit_rows(normals, out)
    return out


def _first_level_stats(pieces_per_face, centre_mask):
    return {"split_2": int(np.count_nonzero((pieces_per_face == 2) & ~centre_mask)),
            "split_3": int(np.count_nonzero((pieces_per_face == 3) & ~centre_mask)),
            "split_4": int(np.count_nonzero(pieces_per_face == 4)),
            "interior": int(np.count_nonzero(centre_mask))}


def split_paper(positions, normals, vertex_material, faces, face_material, materials, lights,
                eye, q) -> SplitResult:
    """The paper's method exactly as written (METHOD.md steps 1-5), blind spots included: one
    level, per-triangle H at the centroid, per-triangle new vertices (neighbours can crack).

    Shapes and units: see the module docstring; q in units of the specular contribution."""
    (positions, normals, vertex_material, faces, face_material, materials, lights, eye,
     q) = _coerce(positions, normals, vertex_material, faces, face_material, materials, lights,
                  eye, q)
    n_v, n_f = positions.shape[0], faces.shape[0]
    unit_normals = _unit_copy(normals)

    # Classify: where does each face's highlight cross its edges?
    split_t = np.empty((n_f, 3), np.float64)
    _paper_classify(faces, positions, unit_normals, face_material, materials, lights, eye, q,
                    split_t)

    # New vertices, per triangle, at prefix-sum offsets.
    n_new = np.count_nonzero(split_t > 0.0, axis=1)
    vertex_offsets = (np.cumsum(n_new) - n_new).astype(np.int64)
    total_new = int(n_new.sum())
    new_positions = np.empty((total_new, 3), np.float64)
    new_normals = np.empty((total_new, 3), np.float64)
    new_material = np.empty(total_new, np.int32)
    edge_point = np.empty((n_f, 3), np.int32)
    _paper_vertices(faces, split_t, vertex_offsets, n_v, positions, unit_normals, face_material,
                    new_positions, new_normals, new_material, edge_point)
    all_positions = np.concatenate([positions, new_positions])

    # Split faces into pieces at prefix-sum offsets.
    pieces = n_new + 1
    offsets = (np.cumsum(pieces) - pieces).astype(np.int64)
    n_out = int(pieces.sum())
    out_faces = np.empty((n_out, 3), np.int32)
    out_parent = np.empty(n_out, np.int32)
    out_class = np.empty(n_out, np.int8)
    out_depth = np.empty(n_out, np.int8)
    _fill_pieces(faces, edge_point, np.full(n_f, -1, np.int32), offsets, all_positions,
                 np.arange(n_f, dtype=np.int32), np.zeros(n_f, np.int8), np.zeros(n_f, np.int8),
                 1, True, out_faces, out_parent, out_class, out_depth)

    stats = _first_level_stats(pieces, np.zeros(n_f, np.bool_))
    stats.update(depth_reached=int(total_new > 0), vertices_added=total_new,
                 triangles_out=n_out)
    return SplitResult(all_positions, np.concatenate([normals, new_normals]),
                       np.concatenate([vertex_material, new_material]), out_faces, out_parent,
                       out_class, out_depth, stats)


def split_adaptive(positions, normals, vertex_material, faces, face_material, materials, lights,
                   eye, q, max_depth=DEFAULT_MAX_DEPTH) -> SplitResult:
    """The robust method: per-edge decisions shared by both neighbours (no T-junctions), true
    edge peaks (the symmetric case included), interior peaks, error-based threshold, and up to
    max_depth passes (METHOD.md shortfalls 1-5).

    Each pass looks only at the pieces the previous pass made: a face left whole sees the same
    edges next pass, and the per-edge decision is a pure function of the edge, so it stays whole.
    Shapes and units: see the module docstring; q in units of the specular contribution."""
    (positions, normals, vertex_material, faces, face_material, materials, lights, eye,
     q) = _coerce(positions, normals, vertex_material, faces, face_material, materials, lights,
                  eye, q)
    max_depth = int(max_depth)
    if max_depth < 0 or max_depth > 127:
        raise ValueError("max_depth must be in 0..127 (face_depth is int8)")
    n_v0, n_f0 = positions.shape[0], faces.shape[0]
    cur_positions = positions
    cur_unit_normals = _unit_copy(normals)
    new_normal_blocks = []
    cur_material = vertex_material
    cur_faces = faces
    cur_parent = np.arange(n_f0, dtype=np.int32)
    cur_class = np.zeros(n_f0, np.int8)
    cur_depth = np.zeros(n_f0, np.int8)
    active = np.arange(n_f0)  # faces made by the previous pass (all, at first)
    stats = _first_level_stats(np.ones(n_f0, np.int64), np.zeros(n_f0, np.bool_))
    depth_reached = 0

    for level in range(1, max_depth + 1):
        if active.size == 0:
            break
        n_v, n_f = cur_positions.shape[0], cur_faces.shape[0]
        act_faces = np.ascontiguousarray(cur_faces[active])
        act_material = np.ascontiguousarray(face_material[cur_parent[active]])

        # Decide per unique edge, then per face for interior peaks.
        edge_lo, edge_hi, face_edge = _unique_edges(act_faces, n_v)
        split_t = np.empty(edge_lo.shape[0], np.float64)
        split_error = np.empty(edge_lo.shape[0], np.float64)
        _decide_edges(edge_lo, edge_hi, cur_positions, cur_unit_normals, cur_material, materials,
                      lights, eye, q, split_t, split_error)
        edge_split = split_t > 0.0
        split_count = np.count_nonzero(edge_split[face_edge], axis=1)
        weights = np.empty((act_faces.shape[0], 3), np.float64)
        _decide_interior(act_faces, split_count > 0, cur_positions, cur_unit_normals,
                         act_material, materials, lights, eye, q, weights)
        has_centre = weights[:, 0] >= 0.0
        split_edges = np.flatnonzero(edge_split).astype(np.int32)
        interior_faces = np.flatnonzero(has_centre).astype(np.int32)
        if split_edges.size == 0 and interior_faces.size == 0:
            break
        depth_reached = level

        # New vertices: one per split edge (shared), then one per interior peak.
        n_edge_new, n_centre_new = split_edges.size, interior_faces.size
        n_new = n_edge_new + n_centre_new
        new_positions = np.empty((n_new, 3), np.float64)
        new_normals = np.empty((n_new, 3), np.float64)
        new_material = np.empty(n_new, np.int32)
        _edge_points(edge_lo, edge_hi, split_t, split_edges, cur_positions, cur_unit_normals,
                     cur_material, new_positions[:n_edge_new], new_normals[:n_edge_new],
                     new_material[:n_edge_new])
        _interior_points(act_faces, weights, interior_faces, cur_positions, cur_unit_normals,
                         act_material, new_positions[n_edge_new:], new_normals[n_edge_new:],
                         new_material[n_edge_new:])
        edge_vertex = np.full(edge_lo.shape[0], -1, np.int32)
        edge_vertex[split_edges] = n_v + np.arange(n_edge_new, dtype=np.int32)
        centre_act = np.full(act_faces.shape[0], -1, np.int32)
        centre_act[interior_faces] = n_v + n_edge_new + np.arange(n_centre_new, dtype=np.int32)
        cur_positions = np.concatenate([cur_positions, new_positions])
        cur_unit_normals = np.concatenate([cur_unit_normals, new_normals])
        cur_material = np.concatenate([cur_material, new_material])
        new_normal_blocks.append(new_normals)

        # Split every face at prefix-sum offsets (faces outside `active` are copied whole).
        pieces_act = np.where(has_centre, 3, split_count + 1)
        pieces = np.ones(n_f, np.int64)
        pieces[active] = pieces_act
        edge_point = np.full((n_f, 3), -1, np.int32)
        edge_point[active] = edge_vertex[face_edge]
        centre_point = np.full(n_f, -1, np.int32)
        centre_point[active] = centre_act
        offsets = (np.cumsum(pieces) - pieces).astype(np.int64)
        n_out = int(pieces.sum())
        out_faces = np.empty((n_out, 3), np.int32)
        out_parent = np.empty(n_out, np.int32)
        out_class = np.empty(n_out, np.int8)
        out_depth = np.empty(n_out, np.int8)
        _fill_pieces(cur_faces, edge_point, centre_point, offsets, cur_positions, cur_parent,
                     cur_class, cur_depth, level, level == 1, out_faces, out_parent, out_class,
                     out_depth)
        if level == 1:
            stats = _first_level_stats(pieces, centre_point >= 0)
        cur_faces, cur_parent, cur_class, cur_depth = out_faces, out_parent, out_class, out_depth
        active = np.flatnonzero(out_depth == level)

    stats.update(depth_reached=depth_reached, vertices_added=cur_positions.shape[0] - n_v0,
                 triangles_out=cur_faces.shape[0])
    out_normals = np.concatenate([normals] + new_normal_blocks)
    return SplitResult(cur_positions, out_normals, cur_material, cur_faces, cur_parent,
                       cur_class, cur_depth, stats)
