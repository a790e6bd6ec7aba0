"""The robust method's decisions (METHOD.md shortfalls 1-5): per undirected edge, from data both
neighbours share, where Gouraud's specular error |S - lerp(S)| along it exceeds q (at the true
edge peak, or at the worst overshoot beside a lit vertex); per face, interior peaks; and the
new vertices."""
import numpy as np
from numba import prange

from ..jit import njit, njit_parallel
from ..kernels.lighting import MAT_SHININESS, specular_power, specular_scale, unit3
from .common import T_EPS, arc_peak_t, dist2, halfway_at, sides, specular

# Gouraud's worst error along an edge is searched on EDGE_SAMPLES cell centres uniform in t and
# as many uniform in arc angle, then EDGE_REFINE_LEVELS times on EDGE_REFINE points around the
# best so far, each level within one step of the previous (final resolution: the best sample's
# bracket / 9 / 4.5).
EDGE_SAMPLES = 16
EDGE_REFINE = 8
EDGE_REFINE_LEVELS = 2


@njit
def _gouraud_error(t, ax, ay, az, bx, by, bz, s_a, s_b, scale, n_exp, hx, hy, hz, lx, ly, lz):
    """S(N(t)) - lerp(S_a, S_b, t): what plain Gouraud misses (> 0) or overshoots (< 0) at t."""
    nx, ny, nz = unit3(ax + t * (bx - ax), ay + t * (by - ay), az + t * (bz - az))
    s = specular(scale, n_exp, nx, ny, nz, hx, hy, hz, lx, ly, lz)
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

    Candidates: the true peak of f (closed form, arc_peak_t), where a highlight between dark
    vertices is lost; and the largest |S - lerp| elsewhere (Gouraud smearing a vertex's
    highlight along the edge, or the jump of S where N.L turns positive), searched on fixed
    samples (EDGE_SAMPLES and the refinement), so both neighbours of an edge get the same bits."""
    s_a = specular(scale, n_exp, ax, ay, az, hx, hy, hz, lx, ly, lz)
    s_b = specular(scale, n_exp, bx, by, bz, hx, hy, hz, lx, ly, lz)
    t_peak = arc_peak_t(ax, ay, az, bx, by, bz, hx, hy, hz)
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
def decide_edges(edge_lo, edge_hi, positions, normals, vertex_material, mat, light, eye,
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
        if dist2(positions, a, b) > 0.0:  # zero-length edge: nothing to split
            ax, ay, az = normals[a, 0], normals[a, 1], normals[a, 2]
            bx, by, bz = normals[b, 0], normals[b, 1], normals[b, 2]
            mx = 0.5 * (positions[a, 0] + positions[b, 0])
            my = 0.5 * (positions[a, 1] + positions[b, 1])
            mz = 0.5 * (positions[a, 2] + positions[b, 2])
            for j in range(light.shape[0]):
                hx0, hy0, hz0, lx0, ly0, lz0 = halfway_at(light, j, mx, my, mz, eye)
                for end in range(2):
                    m = vertex_material[a] if end == 0 else vertex_material[b]
                    if end == 1 and m == vertex_material[a]:
                        continue
                    scale = specular_scale(mat, light, m, j)
                    if not (scale > 0.0):
                        continue
                    n_sides = sides(mat, m)
                    for side in range(n_sides):
                        sg = 1.0 if side == 0 else -1.0
                        error, t = _edge_worst(ax, ay, az, bx, by, bz, scale,
                                               mat[m, MAT_SHININESS], sg * hx0, sg * hy0,
                                               sg * hz0, sg * lx0, sg * ly0, sg * lz0,
                                               best_error)
                        if t >= 0.0 and error > best_error:
                            best_error = error
                            best_t = t
        split_t[e] = best_t
        split_error[e] = best_error


@njit_parallel
def edge_points(edge_lo, edge_hi, split_t, split_edges, positions, normals, vertex_material,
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
def _interior_peak(i0, i1, i2, positions, normals, m, mat, light, eye, q):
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
    n_exp = mat[m, MAT_SHININESS]
    n_sides = sides(mat, m)
    for j in range(light.shape[0]):
        scale = specular_scale(mat, light, m, j)
        if not (scale > 0.0):
            continue
        hx0, hy0, hz0, lx0, ly0, lz0 = halfway_at(light, j, px, py, pz, eye)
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
            peak = specular(scale, n_exp, nx, ny, nz, hx, hy, hz, lx, ly, lz)
            s0 = specular(scale, n_exp, ax, ay, az, hx, hy, hz, lx, ly, lz)
            s1 = specular(scale, n_exp, bx, by, bz, hx, hy, hz, lx, ly, lz)
            s2 = specular(scale, n_exp, qx, qy, qz, hx, hy, hz, lx, ly, lz)
            error = peak - (w0 * s0 + w1 * s1 + w2 * s2)
            if error > best_error:
                best_error = error
                w0b, w1b, w2b = w0, w1, w2
    if w0b < 0.0:
        return w0b, w1b, w2b, -1.0
    return w0b, w1b, w2b, best_error


@njit_parallel
def decide_interior(faces, has_split_edge, positions, normals, face_material, mat, light,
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
                                           normals, face_material[f], mat, light, eye, q)
        if error > q:
            weights[f, 0] = w0
            weights[f, 1] = w1
            weights[f, 2] = w2


@njit_parallel
def interior_points(faces, weights, interior_faces, positions, normals, face_material,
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
            out_positions[i, c] = (w0 * positions[i0, c] + w1 * positions[i1, c]
                                   + w2 * positions[i2, c])
        nx, ny, nz = unit3(w0 * normals[i0, 0] + w1 * normals[i1, 0] + w2 * normals[i2, 0],
                           w0 * normals[i0, 1] + w1 * normals[i1, 1] + w2 * normals[i2, 1],
                           w0 * normals[i0, 2] + w1 * normals[i1, 2] + w2 * normals[i2, 2])
        if nx == 0.0 and ny == 0.0 and nz == 0.0:
            nx, ny, nz = normals[i0, 0], normals[i0, 1], normals[i0, 2]
        out_normals[i, 0] = nx
        out_normals[i, 1] = ny
        out_normals[i, 2] = nz
        out_material[i] = face_material[f]
