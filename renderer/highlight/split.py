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
  max_depth passes. Conservative filters (rigorous bounds, never a different answer) pass only
  the edges and faces that might split to the decision kernels; the first pass keeps only the
  split faces' pieces, and the whole faces are merged back in order at the end. mesh_edges
  (view-independent) can be computed once per mesh and passed in as edges=.
- Two crossed edges leave a quadrilateral; both modes cut it along its shorter 3D diagonal
  (ties: the diagonal from the split point of the first crossed edge).
"""
from contextlib import contextmanager
from typing import NamedTuple

import numba
import numpy as np
from numba import prange

from ..jit import njit, njit_parallel
from ..kernels.lighting import (LIGHT_DIRECTIONAL, Lights, Materials, face_unit_normal, light_direction,
                      specular_power, unit3)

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

# Waking the worker threads costs ~50-80 us per parallel kernel on the 2-core test machine (OpenMP,
# passive waiting), more than a small pass's whole work: below this estimated work a kernel runs
# on the calling thread. Every kernel gives the same bits for any thread count.
PARALLEL_MIN_WORK_NS = 200_000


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
                nx, ny, nz = face_unit_normal(positions, faces[f, 0], faces[f, 1], faces[f, 2])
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


# ---------------------------------------------------------------------------------------------
# Adaptive mode: conservative filters in front of the decision kernels
#
# Most edges and faces of a large mesh are nowhere near a highlight. The filters below reject
# those with bounds that hold whatever the last bits of H are, and _decide_edges /
# _decide_interior (unchanged) decide the rest, so every decision is the one they would make on
# the whole mesh, bit for bit. (Moving their arithmetic around instead would let LLVM contract
# it into FMAs differently and change last bits.)
# ---------------------------------------------------------------------------------------------

# Why the filters' H is close to the decision kernels' H: the point p (a midpoint or centroid),
# eye - p and light - p come from the same additions and multiplications there and here, which
# IEEE arithmetic rounds identically (only a multiply followed by an add may be contracted into
# an FMA, and only there can the two differ); the normalisations may then differ by a few ulps
# in length, not direction. So the two H differ by < 8 eps / |L + V| + 3 eps < 3e-12 wherever
# |L + V| > FILTER_MIN_LV; FILTER_MARGIN is far above that and far below any useful decision.
FILTER_MARGIN = 1e-6
FILTER_MIN_LV = 1e-3
# The filters pass on (count as candidates) distances below this, where squares lose precision
# in the subnormal range, and normals' determinants at rounding level.
FILTER_MIN_DIST = 1e-140
FILTER_MIN_DET = 1e-13


@njit
def _split_thresholds(materials, lights, q, out):
    """out (M, L) float64: a bound c_mj such that N.H < c_mj guarantees
    scale * specular_power(N.H, n) <= q for material m and light j (so _edge_worst stops at its
    first test); +inf where scale <= 0 (never split), -inf where n is too small to bound.

    c = (q / scale)^(1/n) (1 - 1e-6): the factor (1 - 1e-6)^n outweighs the few ulps of error in
    c, in c^n and in the products for every n >= 1e-6."""
    for m in range(out.shape[0]):
        n_exp = materials.shininess[m]
        for j in range(out.shape[1]):
            scale = _specular_scale(materials, lights, m, j)
            if not (scale > 0.0):
                out[m, j] = np.inf
            elif not (n_exp >= 1e-6):
                out[m, j] = -np.inf
            else:
                out[m, j] = (q / scale) ** (1.0 / n_exp) * (1.0 - 1e-6)


@njit
def _guarded_halfway(lights, j, px, py, pz, eye):
    """(ok, H, L) for light j at p, as _halfway forms them; ok is False where the filters cannot
    bound the difference (see FILTER_MARGIN), and the caller must pass on."""
    vx = eye[0] - px
    vy = eye[1] - py
    vz = eye[2] - pz
    dv = np.sqrt(vx * vx + vy * vy + vz * vz)
    if not (FILTER_MIN_DIST < dv < np.inf):
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    if lights.kind[j] == LIGHT_DIRECTIONAL:
        lx, ly, lz = lights.vector[j, 0], lights.vector[j, 1], lights.vector[j, 2]
    else:
        lx = lights.vector[j, 0] - px
        ly = lights.vector[j, 1] - py
        lz = lights.vector[j, 2] - pz
        dl = np.sqrt(lx * lx + ly * ly + lz * lz)
        if not (FILTER_MIN_DIST < dl < np.inf):
            return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        lx, ly, lz = lx / dl, ly / dl, lz / dl
    sx = lx + vx / dv
    sy = ly + vy / dv
    sz = lz + vz / dv
    ds = np.sqrt(sx * sx + sy * sy + sz * sz)
    if not (FILTER_MIN_LV < ds < np.inf):
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    return True, sx / ds, sy / ds, sz / ds, lx, ly, lz


@njit
def _lerp_error_bound(f_a, f_b, l_a, l_b, half_chord2, scale, n_exp):
    """An upper bound on |S(N(t)) - lerp(S_a, S_b, t)| over the whole edge for one light, material
    and side (f = N.H, l = N.L at the ends), or inf where none is derived: both ends lit, f > 0.

    With D = B - A: N(t).H = u(t) / w(t), u = f_a + t (f_b - f_a) linear and
    w^2 = 1 - |D|^2 t (1 - t); both l > 0 keeps the whole arc lit (a minor arc cannot leave and
    re-enter the half-circle where N.L > 0), so S = scale u^n w^-n and
        S - lerp = scale u^n (w^-n - 1) + scale (u^n - lerp(u^n)),
    a term >= 0 plus one <= 0 (for n >= 1: x^n is convex), so |S - lerp| is at most the larger
    of their extremes. First: w^-n - 1 = (1 - |D|^2 tau)^(-n/2) - 1, convex in tau = t (1 - t)
    in [0, 1/4], is below 4 tau ((1 - |D|^2 / 4)^(-n/2) - 1), and t (1 - t) (x0 + t dx)^n peaks
    at the root of (n + 2) dx t^2 - ((n + 1) dx - 2 x0) t - x0 in (0, 1). Second: the largest
    gap between x^n and its chord on [x0, x1] = [min f, max f], at the mean-value point (for
    n < 2 the curvature bound (x1 - x0)^2 / 8 n (n - 1) x0^(n - 2))."""
    if not (n_exp >= 1.0 and min(f_a, f_b) > 1e-9 and min(l_a, l_b) > 1e-12):
        return np.inf
    x0 = min(f_a, f_b)
    x1 = max(f_a, f_b)
    dx = x1 - x0
    # Largest t (1 - t) u(t)^n (u rising from x0; a falling u is the same mirrored).
    t_star = 0.5
    if dx > 0.0:
        qa = (n_exp + 2.0) * dx
        qb = 2.0 * x0 - (n_exp + 1.0) * dx
        root = np.sqrt(qb * qb + 4.0 * qa * x0)
        t_star = 2.0 * x0 / (qb + root) if qb > 0.0 else (root - qb) / (2.0 * qa)
        t_star = min(max(t_star, 0.0), 1.0)
    peak = t_star * (1.0 - t_star) * (x0 + t_star * dx) ** n_exp
    arch = 4.0 * peak * np.expm1(-0.5 * n_exp * np.log1p(-half_chord2))
    dev = 0.0
    if dx > 0.0:
        if n_exp < 2.0:
            dev = dx * dx / 8.0 * n_exp * (n_exp - 1.0) * x0 ** (n_exp - 2.0)
        else:
            p0 = x0 ** n_exp
            slope = (x1 ** n_exp - p0) / dx
            x_star = min(max((slope / n_exp) ** (1.0 / (n_exp - 1.0)), x0), x1)
            dev = p0 + (x_star - x0) * slope - x_star ** n_exp
    return scale * max(arch, dev)


@njit_parallel
def _vertex_halfways(positions, lights, eye, out):
    """out (V, L, 5) float64: per vertex v and light j, H_v = H(p_v) (x, y, z), kappa_v and rho_v
    such that the decision kernels' H at any point p they form is within
    kappa_v |p - p_v|_1 + rho_v of H_v (kappa_v = inf where no such bound is derived).

    |unit(x) - unit(y)| <= 2 |x - y| / |y| gives |V(p) - V_v| <= 2 |p - p_v| / |eye - p_v|, the
    same for a point light's L, and |H(p) - H_v| <= 2 (|dL| + |dV|) / |L_v + V_v|; so
    kappa_v = 4 (1 / |eye - p_v| + 1 / |light - p_v|) / |L_v + V_v|. rho_v covers rounding
    (H_v, and the kernels' H, are within a few eps / |L + V| of exact)."""
    for v in prange(positions.shape[0]):
        px, py, pz = positions[v, 0], positions[v, 1], positions[v, 2]
        for j in range(lights.kind.shape[0]):
            vx = eye[0] - px
            vy = eye[1] - py
            vz = eye[2] - pz
            dv = np.sqrt(vx * vx + vy * vy + vz * vz)
            inv_dl = 0.0
            if lights.kind[j] == LIGHT_DIRECTIONAL:
                lx, ly, lz = lights.vector[j, 0], lights.vector[j, 1], lights.vector[j, 2]
            else:
                lx = lights.vector[j, 0] - px
                ly = lights.vector[j, 1] - py
                lz = lights.vector[j, 2] - pz
                dl = np.sqrt(lx * lx + ly * ly + lz * lz)
                inv_dl = 1.0 / dl
                lx, ly, lz = lx * inv_dl, ly * inv_dl, lz * inv_dl
            sx = lx + vx / dv
            sy = ly + vy / dv
            sz = lz + vz / dv
            ds = np.sqrt(sx * sx + sy * sy + sz * sz)
            kappa = 4.0 * (1.0 / dv + inv_dl) / ds * (1.0 + 1e-12)
            if not (FILTER_MIN_DIST < dv < np.inf and FILTER_MIN_LV < ds < np.inf
                    and kappa < np.inf):
                kappa = np.inf
            out[v, j, 0] = sx / ds
            out[v, j, 1] = sy / ds
            out[v, j, 2] = sz / ds
            out[v, j, 3] = kappa
            out[v, j, 4] = 1e-13 * (1.0 + 1.0 / ds)


@njit_parallel
def _edge_candidates(edge_lo, edge_hi, n_old, positions, normals, vertex_material, materials,
                     lights, eye, q, thresholds, vertex_h, out):
    """out (E,) bool: False only where _decide_edges certainly leaves the edge whole; edges with
    both ends below n_old are False without a test (see _adaptive_pass).

    A (light, material, side) cannot split the edge if _edge_worst stops at its first test,
    scale * S(f_max) <= q (f_max the largest N.H on the arc A->B), or if Gouraud's error is
    below q everywhere on it (_lerp_error_bound). Along the great circle N.H = R cos(s - s0),
    so if the maximum is inside the arc, the nearer end is within half the arc angle delta of
    it: f_max <= max(A.H, B.H) / cos(delta / 2) (when that max is positive; else f_max is it),
    1 / cos(delta / 2) = 1 / sqrt(1 - |B - A|^2 / 4) <= 1 + |B - A|^2 / 4 for arcs up to 90
    degrees. Coarse test first, with H_a, H_b from vertex_h (edges with both ends in it):
    A.H <= A.H_a + kappa_a |m - p_a|_1 + rho_a; then the fine test with H at the midpoint."""
    n_h = vertex_h.shape[0]
    for e in prange(edge_lo.shape[0]):
        a = edge_lo[e]
        b = edge_hi[e]
        if b < n_old:
            out[e] = False
            continue
        ax, ay, az = normals[a, 0], normals[a, 1], normals[a, 2]
        bx, by, bz = normals[b, 0], normals[b, 1], normals[b, 2]
        half_chord2 = 0.25 * ((bx - ax) ** 2 + (by - ay) ** 2 + (bz - az) ** 2)
        if not (half_chord2 < 0.5):  # arc wider than 90 degrees: no useful bound
            out[e] = True
            continue
        m_a = vertex_material[a]
        m_b = vertex_material[b]

        # Coarse test: no square root.
        candidate = True
        if b < n_h:
            candidate = False
            # |m - p_a|_1 = |p_b - p_a|_1 / 2, plus the rounding of m (a few eps of |p|_1).
            reach_a = (0.5 * (abs(positions[b, 0] - positions[a, 0])
                              + abs(positions[b, 1] - positions[a, 1])
                              + abs(positions[b, 2] - positions[a, 2]))
                       + 4.4e-16 * (abs(positions[a, 0]) + abs(positions[a, 1])
                                    + abs(positions[a, 2]) + abs(positions[b, 0])
                                    + abs(positions[b, 1]) + abs(positions[b, 2])))
            for j in range(lights.kind.shape[0]):
                h_a = (ax * vertex_h[a, j, 0] + ay * vertex_h[a, j, 1]
                       + az * vertex_h[a, j, 2])
                h_b = (bx * vertex_h[b, j, 0] + by * vertex_h[b, j, 1]
                       + bz * vertex_h[b, j, 2])
                r_a = vertex_h[a, j, 3] * reach_a + vertex_h[a, j, 4]
                r_b = vertex_h[b, j, 3] * reach_a + vertex_h[b, j, 4]
                for end in range(2):
                    m = m_a if end == 0 else m_b
                    if end == 1 and m_b == m_a:
                        continue
                    for side in range(2 if materials.two_sided[m] else 1):
                        sg = 1.0 if side == 0 else -1.0
                        reach = max(sg * h_a + r_a, sg * h_b + r_b)
                        reach = (reach * (1.0 + half_chord2) if reach > 0.0 else reach)
                        if not (reach + FILTER_MARGIN < thresholds[m, j]):
                            candidate = True
                if candidate:
                    break
        if not candidate:
            out[e] = False
            continue

        # Fine test: H at the midpoint, as _decide_edges forms it.
        widen = 1.0 / np.sqrt(1.0 - half_chord2)
        mx = 0.5 * (positions[a, 0] + positions[b, 0])
        my = 0.5 * (positions[a, 1] + positions[b, 1])
        mz = 0.5 * (positions[a, 2] + positions[b, 2])
        candidate = False
        for j in range(lights.kind.shape[0]):
            ok, hx, hy, hz, lx, ly, lz = _guarded_halfway(lights, j, mx, my, mz, eye)
            if not ok:
                candidate = True
                break
            h_a = ax * hx + ay * hy + az * hz
            h_b = bx * hx + by * hy + bz * hz
            l_a = ax * lx + ay * ly + az * lz
            l_b = bx * lx + by * ly + bz * lz
            for end in range(2):
                m = m_a if end == 0 else m_b
                if end == 1 and m_b == m_a:
                    continue
                for side in range(2 if materials.two_sided[m] else 1):
                    sg = 1.0 if side == 0 else -1.0
                    reach = max(sg * h_a, sg * h_b)
                    reach = (reach * widen if reach > 0.0 else reach) + FILTER_MARGIN
                    if reach < thresholds[m, j]:
                        continue  # _edge_worst stops at its first test
                    scale = _specular_scale(materials, lights, m, j)
                    n_exp = materials.shininess[m]
                    bound = _lerp_error_bound(sg * h_a, sg * h_b, sg * l_a, sg * l_b, half_chord2,
                                              scale, n_exp)
                    # Margins: H's error moves S by < n scale 1e-11; rounding in the bound and
                    # in the kernel's samples is far below 1e-12 scale.
                    if not (bound * (1.0 + 1e-9) + scale * (n_exp * 1e-9 + 1e-12) < q):
                        candidate = True
            if candidate:
                break
        out[e] = candidate


@njit_parallel
def _classify_faces(faces, face_edge, split_t, positions, normals, face_material, materials,
                    lights, eye, vertex_h, out):
    """out (F,) int8: how many of the face's edges split (split_t > 0), or -1 where none does
    and _decide_interior could still find an interior peak (0: it certainly finds none).

    _interior_peak needs b_k = (H.n_k) det > 0 for k = 0, 1, 2 for some light and side; a face
    where, for every light and side, some H.n_k has the wrong sign by more than the margin
    cannot pass (n_12 = N1 x N2 and so on, det = N0.n_12, as there). Coarse tests first, with
    H_0 from vertex_h (faces with all vertices in it) widened by kappa_0 |centroid - p_0|_1 +
    rho_0; then the fine test with H at the centroid."""
    n_h = vertex_h.shape[0]
    for f in prange(faces.shape[0]):
        n_split = ((split_t[face_edge[f, 0]] > 0.0) + (split_t[face_edge[f, 1]] > 0.0)
                   + (split_t[face_edge[f, 2]] > 0.0))
        if n_split > 0:
            out[f] = n_split
            continue
        i0 = faces[f, 0]
        i1 = faces[f, 1]
        i2 = faces[f, 2]
        ax, ay, az = normals[i0, 0], normals[i0, 1], normals[i0, 2]
        bx, by, bz = normals[i1, 0], normals[i1, 1], normals[i1, 2]
        qx, qy, qz = normals[i2, 0], normals[i2, 1], normals[i2, 2]
        n_sides = 2 if materials.two_sided[face_material[f]] else 1
        coarse = max(i0, max(i1, i2)) < n_h
        if coarse:
            spread = ((abs(positions[i1, 0] - positions[i0, 0])
                       + abs(positions[i1, 1] - positions[i0, 1])
                       + abs(positions[i1, 2] - positions[i0, 2])
                       + abs(positions[i2, 0] - positions[i0, 0])
                       + abs(positions[i2, 1] - positions[i0, 1])
                       + abs(positions[i2, 2] - positions[i0, 2])) / 3.0
                      + 6.7e-16 * (abs(positions[i0, 0]) + abs(positions[i0, 1])
                                   + abs(positions[i0, 2]) + abs(positions[i1, 0])
                                   + abs(positions[i1, 1]) + abs(positions[i1, 2])
                                   + abs(positions[i2, 0]) + abs(positions[i2, 1])
                                   + abs(positions[i2, 2])))
        n12x, n12y, n12z = by * qz - bz * qy, bz * qx - bx * qz, bx * qy - by * qx
        det = ax * n12x + ay * n12y + az * n12z
        if not (abs(det) > FILTER_MIN_DET):
            out[f] = -1
            continue
        if coarse and abs(det) > 1e-7:
            # Quickest test: b > 0 means H = sum beta_k N_k with beta > 0 (Cramer), and then
            # N0.H >= mu = min(N0.N1, N0.N2) when that is positive. Rounding (~1.5e-15 in each
            # H.n_k) lets the kernel accept betas down to -1.5e-15 / |det|, and N0.H >= mu -
            # 2 sum(negative betas) then: at most 1e-14 / |det| less.
            mu = min(ax * bx + ay * by + az * bz, ax * qx + ay * qy + az * qz)
            if mu > 0.0:
                near = False
                for j in range(lights.kind.shape[0]):
                    g = ax * vertex_h[i0, j, 0] + ay * vertex_h[i0, j, 1] + az * vertex_h[i0, j, 2]
                    r = (vertex_h[i0, j, 3] * spread + vertex_h[i0, j, 4] + FILTER_MARGIN
                         + 1e-14 / abs(det))
                    if g >= mu - r or (n_sides == 2 and -g >= mu - r):
                        near = True
                if not near:
                    out[f] = 0
                    continue
        n20x, n20y, n20z = qy * az - qz * ay, qz * ax - qx * az, qx * ay - qy * ax
        n01x, n01y, n01z = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
        sign = 1.0 if det > 0.0 else -1.0
        # Margins: H's error times |n_k|, plus the rounding of n_k itself (absolute, ~1e-15).
        size0 = abs(n12x) + abs(n12y) + abs(n12z)
        size1 = abs(n20x) + abs(n20y) + abs(n20z)
        size2 = abs(n01x) + abs(n01y) + abs(n01z)

        # Coarse test: H_0 widened to cover H at the centroid.
        if coarse:
            possible = False
            for j in range(lights.kind.shape[0]):
                hx, hy, hz = vertex_h[i0, j, 0], vertex_h[i0, j, 1], vertex_h[i0, j, 2]
                r = vertex_h[i0, j, 3] * spread + vertex_h[i0, j, 4] + FILTER_MARGIN
                c0 = sign * (hx * n12x + hy * n12y + hz * n12z)
                c1 = sign * (hx * n20x + hy * n20y + hz * n20z)
                c2 = sign * (hx * n01x + hy * n01y + hz * n01z)
                for side in range(n_sides):
                    sg = 1.0 if side == 0 else -1.0
                    if (sg * c0 >= -(r * size0 + 1e-14) and sg * c1 >= -(r * size1 + 1e-14)
                            and sg * c2 >= -(r * size2 + 1e-14)):
                        possible = True
            if not possible:
                out[f] = 0
                continue

        # Fine test: H at the centroid, as _interior_peak forms it.
        px = (positions[i0, 0] + positions[i1, 0] + positions[i2, 0]) / 3.0
        py = (positions[i0, 1] + positions[i1, 1] + positions[i2, 1]) / 3.0
        pz = (positions[i0, 2] + positions[i1, 2] + positions[i2, 2]) / 3.0
        tol0 = FILTER_MARGIN * size0 + 1e-14
        tol1 = FILTER_MARGIN * size1 + 1e-14
        tol2 = FILTER_MARGIN * size2 + 1e-14
        possible = False
        for j in range(lights.kind.shape[0]):
            ok, hx, hy, hz, _, _, _ = _guarded_halfway(lights, j, px, py, pz, eye)
            c0 = sign * (hx * n12x + hy * n12y + hz * n12z)
            c1 = sign * (hx * n20x + hy * n20y + hz * n20z)
            c2 = sign * (hx * n01x + hy * n01y + hz * n01z)
            for side in range(n_sides):
                sg = 1.0 if side == 0 else -1.0
                if not ok or (sg * c0 >= -tol0 and sg * c1 >= -tol1 and sg * c2 >= -tol2):
                    possible = True
        out[f] = -1 if possible else 0


@njit
def _unique_edges(faces, n_vertices):
    """Unique undirected edges of faces (F, 3) int32 (indices < n_vertices), sorted by
    (lower, higher) index. Returns edge_lo (E,) int32, edge_hi (E,) int32, face_edge (F, 3) int32
    (edge k of face f). A counting sort on the lower index, then a sort of each bucket; a few
    faces among many vertices are first renumbered 0..U-1 in index order (which keeps the order
    of the edges), so the work is O(F + U), not O(V)."""
    n_f = faces.shape[0]
    if 12 * n_f < n_vertices:
        used = np.zeros(n_vertices, np.bool_)
        for f in range(n_f):
            for k in range(3):
                used[faces[f, k]] = True
        local = np.empty(n_vertices, np.int32)
        ids = np.empty(3 * n_f, np.int32)  # local -> global vertex index
        n_u = 0
        for v in range(n_vertices):
            if used[v]:
                local[v] = n_u
                ids[n_u] = v
                n_u += 1
        renamed = np.empty((n_f, 3), np.int32)
        for f in range(n_f):
            for k in range(3):
                renamed[f, k] = local[faces[f, k]]
        # np.int64(): a plain int variable may be typed as a literal here, compiling a second
        # signature of _edge_table next to the one Python calls.
        edge_lo, edge_hi, face_edge = _edge_table(renamed, np.int64(n_u))
        for e in range(edge_lo.shape[0]):
            edge_lo[e] = ids[edge_lo[e]]
            edge_hi[e] = ids[edge_hi[e]]
        return edge_lo, edge_hi, face_edge
    return _edge_table(faces, n_vertices)


@njit
def _edge_table(faces, n_vertices):
    """_unique_edges by a counting sort over all n_vertices buckets."""
    n_f = faces.shape[0]
    start = np.zeros(n_vertices + 1, np.int64)
    for f in range(n_f):
        for k in range(3):
            start[min(faces[f, k], faces[f, (k + 1) % 3]) + 1] += 1
    for v in range(n_vertices):
        start[v + 1] += start[v]
    fill = start[:-1].copy()
    other = np.empty(3 * n_f, np.int32)
    half = np.empty(3 * n_f, np.int64)  # 3 f + k
    for f in range(n_f):
        for k in range(3):
            a = faces[f, k]
            b = faces[f, (k + 1) % 3]
            slot = fill[min(a, b)]
            fill[min(a, b)] += 1
            other[slot] = max(a, b)
            half[slot] = 3 * f + k
    edge_lo = np.empty(3 * n_f, np.int32)
    edge_hi = np.empty(3 * n_f, np.int32)
    face_edge = np.empty((n_f, 3), np.int32)
    n_e = 0
    for v in range(n_vertices):
        s = start[v]
        t = start[v + 1]
        if t - s > 16:
            order = np.argsort(other[s:t], kind="mergesort")
            other[s:t] = other[s:t][order]
            half[s:t] = half[s:t][order]
        else:
            for i in range(s + 1, t):  # insertion sort of a small bucket
                key = other[i]
                h = half[i]
                i_new = i
                while i_new > s and other[i_new - 1] > key:
                    other[i_new] = other[i_new - 1]
                    half[i_new] = half[i_new - 1]
                    i_new -= 1
                other[i_new] = key
                half[i_new] = h
        for i in range(s, t):
            if i == s or other[i] != other[i - 1]:
                edge_lo[n_e] = v
                edge_hi[n_e] = other[i]
                n_e += 1
            face_edge[half[i] // 3, half[i] % 3] = n_e - 1
    return edge_lo[:n_e].copy(), edge_hi[:n_e].copy(), face_edge


@njit
def _edges_mismatch(faces, n_vertices, edge_lo, edge_hi, face_edge):
    """0 if every index is in range and edge k of every face f joins v_k and v_{k+1}
    (edge_lo[e] = min, edge_hi[e] = max), as in mesh_edges(faces, n_vertices); else 1 for an
    index out of range, 2 for a face's edge with other endpoints. (Not checked: that the edges
    are sorted and each used, which mesh_edges guarantees; a consistent table that is not would
    still split crack-free, numbering new vertices in its own edge order.)"""
    n_e = edge_lo.shape[0]
    for e in range(n_e):
        if not (0 <= edge_lo[e] < n_vertices and 0 <= edge_hi[e] < n_vertices):
            return 1
    for f in range(faces.shape[0]):
        for k in range(3):
            e = face_edge[f, k]
            if not (0 <= e < n_e):
                return 1
            a = faces[f, k]
            b = faces[f, (k + 1) % 3]
            if edge_lo[e] != min(a, b) or edge_hi[e] != max(a, b):
                return 2
    return 0


@njit
def _piece_offsets(edge_point, centre_point, offsets):
    """offsets (F,) int64: where face f's pieces start (3 with a centre, else 1 + split edges);
    returns the total. The count and scan before _fill_pieces."""
    o = 0
    for f in range(edge_point.shape[0]):
        offsets[f] = o
        if centre_point[f] >= 0:
            o += 3
        else:
            o += 1 + (edge_point[f, 0] >= 0) + (edge_point[f, 1] >= 0) + (edge_point[f, 2] >= 0)
    return o


@njit
def _merge_pieces(faces, piece_faces, piece_parent, piece_class, piece_depth):
    """The final face list: every input face in order, replaced by its pieces where it split.

    piece_* (P,): the pieces of the split faces only, grouped by parent in increasing order.
    Returns faces (F2, 3) int32, face_parent (F2,) int32, face_class (F2,) int8,
    face_depth (F2,) int8. Serial: a plain copy, cheaper than waking threads."""
    n_f = faces.shape[0]
    out_start = np.empty(n_f + 1, np.int64)
    src_start = np.full(n_f, -1, np.int64)  # first piece, or -1: the face is kept whole
    o = 0
    p = 0
    for f in range(n_f):
        out_start[f] = o
        if p < piece_parent.shape[0] and piece_parent[p] == f:
            src_start[f] = p
            while p < piece_parent.shape[0] and piece_parent[p] == f:
                p += 1
            o += p - src_start[f]
        else:
            o += 1
    out_start[n_f] = o
    out_faces = np.empty((o, 3), np.int32)
    out_parent = np.empty(o, np.int32)
    out_class = np.empty(o, np.int8)
    out_depth = np.empty(o, np.int8)
    for f in range(n_f):
        o = out_start[f]
        n = out_start[f + 1] - o
        s = src_start[f]
        if s < 0:
            out_faces[o, 0] = faces[f, 0]
            out_faces[o, 1] = faces[f, 1]
            out_faces[o, 2] = faces[f, 2]
            out_parent[o] = f
            out_class[o] = CLASS_UNSPLIT
            out_depth[o] = 0
            continue
        for i in range(n):
            out_faces[o + i, 0] = piece_faces[s + i, 0]
            out_faces[o + i, 1] = piece_faces[s + i, 1]
            out_faces[o + i, 2] = piece_faces[s + i, 2]
            out_parent[o + i] = piece_parent[s + i]
            out_class[o + i] = piece_class[s + i]
            out_depth[o + i] = piece_depth[s + i]
    return out_faces, out_parent, out_class, out_depth


# ---------------------------------------------------------------------------------------------
# Python wrappers
# ---------------------------------------------------------------------------------------------

@contextmanager
def _threads_for(items, ns_per_item):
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


def mesh_edges(faces, n_vertices):
    """The unique undirected edges of a mesh, for split_adaptive(..., edges=...).

    faces (F, 3) int, indices < n_vertices. Returns edge_lo (E,) int32 and edge_hi (E,) int32,
    the lower and higher vertex index of each edge, sorted by (lo, hi), and face_edge (F, 3)
    int32, the edge index of edge k (v_k -> v_{k+1}) of face f. It depends on the faces only, so
    it can be computed once per mesh and reused for every view."""
    faces = np.ascontiguousarray(faces, np.int32).reshape(-1, 3)
    n_vertices = int(n_vertices)
    if faces.size and (faces.min() < 0 or faces.max() >= n_vertices):
        raise ValueError("faces index a vertex out of range")
    return _unique_edges(faces, n_vertices)


def _checked_edges(edges, faces, n_vertices):
    """edges as the kernels take them, or ValueError where it cannot be mesh_edges(faces,
    n_vertices): shapes, then one O(F + E) pass over indices and endpoints (~0.3 ms on 10^5
    faces)."""
    try:
        edge_lo, edge_hi, face_edge = edges
    except (TypeError, ValueError):
        raise ValueError("edges must be (edge_lo, edge_hi, face_edge) from mesh_edges") from None
    edge_lo, edge_hi, face_edge = (np.asarray(x) for x in (edge_lo, edge_hi, face_edge))
    if (edge_lo.ndim != 1 or edge_hi.shape != edge_lo.shape
            or face_edge.shape != (faces.shape[0], 3)):
        raise ValueError(f"edges: expected edge_lo (E,), edge_hi (E,), face_edge "
                         f"({faces.shape[0]}, 3); got {edge_lo.shape}, {edge_hi.shape}, "
                         f"{face_edge.shape}")
    for x in (edge_lo, edge_hi, face_edge):
        if x.size and not np.issubdtype(x.dtype, np.integer):
            raise ValueError("edges: index arrays must be integers")
        if x.size and x.dtype.itemsize > 4 and (x.min() < 0 or x.max() > np.iinfo(np.int32).max):
            raise ValueError("edges: an index is out of range")  # before int32 wraps it
    edge_lo, edge_hi, face_edge = (np.ascontiguousarray(x, np.int32)
                                   for x in (edge_lo, edge_hi, face_edge))
    why = _edges_mismatch(faces, n_vertices, edge_lo, edge_hi, face_edge)
    if why:
        raise ValueError("edges do not belong to these faces (not mesh_edges(faces, n_vertices): "
                         + ("an index is out of range", "a face's edge has other endpoints")[why - 1]
                         + ")")
    return edge_lo, edge_hi, face_edge


class _VertexStore:
    """Positions, unit normals and materials of the growing vertex set, with room to append
    (amortised doubling), so a pass does not copy every vertex to add a few."""

    def __init__(self, positions, normals, material, extra):
        n, cap = positions.shape[0], positions.shape[0] + max(extra, 64)
        self.n = n
        self.positions = np.empty((cap, 3), np.float64)
        self.positions[:n] = positions
        self.normals = np.empty((cap, 3), np.float64)
        with _threads_for(n, 5):
            _unit_rows(normals, self.normals[:n])
        self.material = np.empty(cap, np.int32)
        self.material[:n] = material

    def views(self):
        """(positions, unit normals, material) of the vertices so far, as kernel inputs."""
        n = self.n
        return self.positions[:n], self.normals[:n], self.material[:n]

    def append(self, count):
        """Room for `count` more vertices: their (positions, normals, material) rows to fill."""
        n, need = self.n, self.n + count
        if need > self.positions.shape[0]:
            cap = max(need, 2 * self.positions.shape[0])
            for name in ("positions", "normals", "material"):
                old = getattr(self, name)
                new = np.empty((cap,) + old.shape[1:], old.dtype)
                new[:n] = old[:n]
                setattr(self, name, new)
        self.n = need
        return self.positions[n:need], self.normals[n:need], self.material[n:need]


def _adaptive_pass(act_faces, act_material, edges, n_old, store, materials, lights, eye, q,
                   thresholds, vertex_h):
    """Decide one pass over the faces act_faces (A, 3) (METHOD.md shortfalls 1-5) and append
    its new vertices to store: one per split edge, in edge order, then one per interior peak,
    in face order.

    n_old: vertices older than the previous pass (0 in the first). Every piece of a pass has a
    vertex that pass made, except along its parent's unsplit edges; so an edge of these faces
    whose ends are both older than n_old is such an edge, which the previous pass decided to
    keep, and _decide_edges would decide the same again (same edge, same data): it is skipped.
    Returns (face_split (A,) int8: 0 whole, 1-3 split edges, 4 interior vertex;
    edge_vertex (E,) int32: the vertex on each edge or -1; centre (A,) int32 or -1), or None
    when nothing splits."""
    edge_lo, edge_hi, face_edge = edges
    positions, normals, material = store.views()
    n_v = positions.shape[0]

    # Decide per unique edge: the filter, then _decide_edges on the candidates.
    candidate = np.empty(edge_lo.shape[0], np.bool_)
    # Per-edge cost: a coarse test (whole mesh), or the fine one with its error bound (new edges).
    with _threads_for(edge_lo.shape[0], 40 if vertex_h.shape[0] else 150):
        _edge_candidates(edge_lo, edge_hi, n_old, positions, normals, material, materials,
                         lights, eye, q, thresholds, vertex_h, candidate)
    cand = np.flatnonzero(candidate)
    split_t = np.full(edge_lo.shape[0], -1.0)
    split_edges = np.zeros(0, np.int32)
    if cand.size:
        cand_t = np.empty(cand.size)
        with _threads_for(cand.size, 2500):
            _decide_edges(edge_lo[cand], edge_hi[cand], positions, normals, material, materials,
                          lights, eye, q, cand_t, np.empty(cand.size))
        split_t[cand] = cand_t
        split_edges = cand[cand_t > 0.0].astype(np.int32)

    # Decide per face: split edges, or an interior peak (the filter, then _decide_interior).
    face_split = np.empty(act_faces.shape[0], np.int8)
    with _threads_for(act_faces.shape[0], 40):
        _classify_faces(act_faces, face_edge, split_t, positions, normals, act_material,
                        materials, lights, eye, vertex_h, face_split)
    cand_faces = np.flatnonzero(face_split < 0)
    cand_rows, cand_material = act_faces[cand_faces], act_material[cand_faces]
    weights = np.empty((cand_faces.size, 3))
    if cand_faces.size:
        with _threads_for(cand_faces.size, 300):
            _decide_interior(cand_rows, np.zeros(cand_faces.size, np.bool_), positions, normals,
                             cand_material, materials, lights, eye, q, weights)
    has_centre = weights[:, 0] >= 0.0
    face_split[cand_faces] = np.where(has_centre, 4, 0)
    n_edge_new = split_edges.size
    interior_local = np.flatnonzero(has_centre).astype(np.int32)
    n_centre_new = interior_local.size
    if n_edge_new == 0 and n_centre_new == 0:
        return None

    # New vertices: one per split edge (shared), then one per interior peak.
    new_positions, new_normals, new_material = store.append(n_edge_new + n_centre_new)
    with _threads_for(n_edge_new + n_centre_new, 60):
        if n_edge_new:
            _edge_points(edge_lo, edge_hi, split_t, split_edges, positions, normals, material,
                         new_positions[:n_edge_new], new_normals[:n_edge_new],
                         new_material[:n_edge_new])
        if n_centre_new:
            _interior_points(cand_rows, weights, interior_local, positions, normals,
                             cand_material, new_positions[n_edge_new:],
                             new_normals[n_edge_new:], new_material[n_edge_new:])
    edge_vertex = np.full(edge_lo.shape[0], -1, np.int32)
    edge_vertex[split_edges] = n_v + np.arange(n_edge_new, dtype=np.int32)
    centre = np.full(act_faces.shape[0], -1, np.int32)
    centre[cand_faces[has_centre]] = n_v + n_edge_new + np.arange(n_centre_new, dtype=np.int32)
    return face_split, edge_vertex, centre


def _pieces(faces, edge_point, centre_point, positions, parent, cls, depth, level):
    """_fill_pieces at prefix-sum offsets: (faces, parent, class, depth) of the pieces."""
    offsets = np.empty(faces.shape[0], np.int64)
    n_out = _piece_offsets(edge_point, centre_point, offsets)
    out = (np.empty((n_out, 3), np.int32), np.empty(n_out, np.int32), np.empty(n_out, np.int8),
           np.empty(n_out, np.int8))
    with _threads_for(n_out, 20):
        _fill_pieces(faces, edge_point, centre_point, offsets, positions, parent, cls, depth,
                     level, level == 1, *out)
    return out


def _unsplit(positions, normals, vertex_material, faces):
    n_f = faces.shape[0]
    stats = dict(split_2=0, split_3=0, split_4=0, interior=0, depth_reached=0, vertices_added=0,
                 triangles_out=n_f)
    return SplitResult(positions, normals.copy(), vertex_material, faces,
                       np.arange(n_f, dtype=np.int32), np.zeros(n_f, np.int8),
                       np.zeros(n_f, np.int8), stats)


def split_adaptive(positions, normals, vertex_material, faces, face_material, materials, lights,
                   eye, q, max_depth=DEFAULT_MAX_DEPTH, *, edges=None) -> SplitResult:
    """The robust method: per-edge decisions shared by both neighbours (no T-junctions), true
    edge peaks (the symmetric case included), interior peaks, error-based threshold, and up to
    max_depth passes (METHOD.md shortfalls 1-5).

    Each pass looks only at the pieces the previous pass made: a face left whole sees the same
    edges next pass, and the per-edge decision is a pure function of the edge, so it stays whole.
    Only edges and faces the filters (_edge_candidates, _classify_faces) cannot rule out reach
    the decision kernels, so the result is the one deciding everything would give, bit for bit.
    The first pass keeps only the pieces of the faces it splits (few, on a large mesh); later
    passes work on those, and the whole faces are merged back in order at the end.
    edges: mesh_edges(faces, len(positions)), if already known (it is view-independent); it is
    checked, and a mismatch raises ValueError.
    Shapes and units: see the module docstring; q in units of the specular contribution."""
    (positions, normals, vertex_material, faces, face_material, materials, lights, eye,
     q) = _coerce(positions, normals, vertex_material, faces, face_material, materials, lights,
                  eye, q)
    max_depth = int(max_depth)
    if max_depth < 0 or max_depth > 127:
        raise ValueError("max_depth must be in 0..127 (face_depth is int8)")
    n_v0, n_f0 = positions.shape[0], faces.shape[0]
    if edges is not None:
        edges = _checked_edges(edges, faces, n_v0)
    if max_depth == 0 or n_f0 == 0:
        return _unsplit(positions, normals, vertex_material, faces)
    thresholds = np.empty((materials.ks.shape[0], lights.kind.shape[0]))
    _split_thresholds(materials, lights, q, thresholds)
    store = _VertexStore(positions, normals, vertex_material, max(1024, n_v0 // 16))

    # Pass 1 over every face; keep the pieces of the faces that split.
    if edges is None:
        edges = _unique_edges(faces, n_v0)
    vertex_h = np.empty((n_v0, lights.kind.shape[0], 5))
    with _threads_for(n_v0 * lights.kind.shape[0], 20):
        _vertex_halfways(positions, lights, eye, vertex_h)
    n_old, n_prev = 0, store.n
    decided = _adaptive_pass(faces, face_material, edges, n_old, store, materials, lights, eye,
                             q, thresholds, vertex_h)
    if decided is None:
        return _unsplit(positions, normals, vertex_material, faces)
    face_split, edge_vertex, centre = decided
    split_faces = np.flatnonzero(face_split).astype(np.int32)
    counts = np.bincount(face_split[split_faces], minlength=5)
    stats = dict(split_2=int(counts[1]), split_3=int(counts[2]), split_4=int(counts[3]),
                 interior=int(counts[4]))
    n_s = split_faces.size
    cur_faces, cur_parent, cur_class, cur_depth = _pieces(
        np.ascontiguousarray(faces[split_faces]), edge_vertex[edges[2][split_faces]],
        centre[split_faces], store.views()[0], split_faces, np.zeros(n_s, np.int8),
        np.zeros(n_s, np.int8), 1)
    depth_reached = 1

    # Passes 2.. over the pieces the previous pass made (the rest are copied whole).
    for level in range(2, max_depth + 1):
        active = np.flatnonzero(cur_depth == level - 1)
        if active.size == 0:
            break
        act_faces = np.ascontiguousarray(cur_faces[active])
        act_material = np.ascontiguousarray(face_material[cur_parent[active]])
        act_edges = _unique_edges(act_faces, store.n)
        n_old, n_prev = n_prev, store.n
        decided = _adaptive_pass(act_faces, act_material, act_edges, n_old, store, materials,
                                 lights, eye, q, thresholds, vertex_h[:0])
        if decided is None:
            break
        face_split, edge_vertex, centre = decided
        depth_reached = level
        edge_point = np.full((cur_faces.shape[0], 3), -1, np.int32)
        edge_point[active] = edge_vertex[act_edges[2]]
        centre_point = np.full(cur_faces.shape[0], -1, np.int32)
        centre_point[active] = centre
        cur_faces, cur_parent, cur_class, cur_depth = _pieces(
            cur_faces, edge_point, centre_point, store.views()[0], cur_parent, cur_class,
            cur_depth, level)

    out_faces, out_parent, out_class, out_depth = _merge_pieces(faces, cur_faces, cur_parent,
                                                                cur_class, cur_depth)
    out_positions, out_unit_normals, out_material = store.views()
    stats.update(depth_reached=depth_reached, vertices_added=store.n - n_v0,
                 triangles_out=out_faces.shape[0])
    return SplitResult(out_positions, np.concatenate([normals, out_unit_normals[n_v0:]]),
                       out_material, out_faces, out_parent, out_class, out_depth, stats)


def warm_up_splits():
    """Run both methods once on a small mesh that splits every way (edge and interior peaks,
    several passes), so every split kernel is compiled or loaded from the cache before a render
    is timed. (A scene's own one-triangle warm-up is dismissed by the pre-filters and left the
    decision kernels to compile inside the first timed render: 5.8 s for torus.toml.)"""
    from ..kernels.lighting import make_lights, make_materials

    # A fan of four triangles around a centre whose normals tilt outwards by 50 degrees, lit
    # and seen from straight ahead: the highlight sits on the shared edges and inside.
    positions = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0],
                          [0.0, -1.0, 0.0]])
    tilt = np.sin(np.radians(50.0))
    normals = np.array([[0.0, 0.0, 1.0]] + [[x * tilt, y * tilt, np.cos(np.radians(50.0))]
                                           for x, y in ((1, 0), (0, 1), (-1, 0), (0, -1))])
    faces = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1]], np.int32)
    materials = make_materials([dict(albedo=(0.8, 0.8, 0.8), ka=0.1, kd=0.7, ks=1.0,
                                     shininess=200.0, specular_color=(1.0, 1.0, 1.0),
                                     two_sided=False)])
    lights = make_lights([dict(kind="directional", vector=(0.3, 0.2, -1.0),
                               radiance=(1.0, 1.0, 1.0)),
                          dict(kind="point", vector=(0.2, 0.1, 3.0), radiance=(1.0, 1.0, 1.0))])
    eye = np.array([0.0, 0.0, 3.0])
    args = (positions, normals, np.zeros(5, np.int32), faces, np.zeros(4, np.int32), materials,
            lights, eye)
    split_paper(*args, 0.001)
    split_adaptive(*args, 0.001, DEFAULT_MAX_DEPTH, edges=mesh_edges(faces, len(positions)))
    split_adaptive(*args, 0.001, DEFAULT_MAX_DEPTH)
