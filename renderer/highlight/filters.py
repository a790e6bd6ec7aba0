"""Conservative pre-filters in front of the adaptive decision kernels.

Most edges and faces of a large mesh are nowhere near a highlight. These filters reject those
with bounds that hold whatever the last bits of H are, and adaptive.decide_edges /
decide_interior decide the rest, so every decision is the one they would make on the whole mesh,
bit for bit. (Moving the decision kernels' own arithmetic around instead would let LLVM contract
it into FMAs differently and change last bits.)
"""
import numpy as np
from numba import prange

from ..jit import njit, njit_inline, njit_parallel
from ..kernels.lighting import (LIGHT_DIRECTIONAL, LIGHT_KIND, LIGHT_VECTOR, MAT_SHININESS,
                                halfway, light_direction, specular_scale, unit3)
from .common import sides

# Why the filters' H is close to the decision kernels' H: both form it with the same functions
# from the same point p (a midpoint or centroid), which IEEE arithmetic rounds identically
# except where LLVM contracts a multiply and an add into an FMA in one place and not the other;
# that moves H by a few ulps in length, not direction. So the two H differ by
# < 8 eps / |L + V| + 3 eps < 3e-12 wherever |L + V| > FILTER_MIN_LV; FILTER_MARGIN is far above
# that and far below any useful decision.
FILTER_MARGIN = 1e-6
FILTER_MIN_LV = 1e-3
# The filters pass on (count as candidates) distances below this, where squares lose precision
# in the subnormal range, and normals' determinants at rounding level.
FILTER_MIN_DIST = 1e-140
FILTER_MIN_DET = 1e-13


@njit
def split_thresholds(mat, light, q, out):
    """out (M, L) float64: a bound c_mj such that N.H < c_mj guarantees
    scale * specular_power(N.H, n) <= q for material m and light j (so _edge_worst stops at its
    first test); +inf where scale <= 0 (never split), -inf where n is too small to bound.

    c = (q / scale)^(1/n) (1 - 1e-6): the factor (1 - 1e-6)^n outweighs the few ulps of error in
    c, in c^n and in the products for every n >= 1e-6."""
    for m in range(out.shape[0]):
        n_exp = mat[m, MAT_SHININESS]
        for j in range(out.shape[1]):
            scale = specular_scale(mat, light, m, j)
            if not (scale > 0.0):
                out[m, j] = np.inf
            elif not (n_exp >= 1e-6):
                out[m, j] = -np.inf
            else:
                out[m, j] = (q / scale) ** (1.0 / n_exp) * (1.0 - 1e-6)


@njit_inline
def _halfway_lengths(light, j, px, py, pz, eye):
    """H and L for light j at p as the decision kernels form them (common.halfway_at), and the
    lengths the bounds need: |eye - p|, |light - p| (0 for a directional light), |L + V|."""
    vx = eye[0] - px
    vy = eye[1] - py
    vz = eye[2] - pz
    dv = np.sqrt(vx * vx + vy * vy + vz * vz)
    dl = 0.0
    if light[j, LIGHT_KIND] != LIGHT_DIRECTIONAL:
        dx = light[j, LIGHT_VECTOR] - px
        dy = light[j, LIGHT_VECTOR + 1] - py
        dz = light[j, LIGHT_VECTOR + 2] - pz
        dl = np.sqrt(dx * dx + dy * dy + dz * dz)
    lx, ly, lz = light_direction(light, j, px, py, pz)
    ux, uy, uz = unit3(vx, vy, vz)
    sx = lx + ux
    sy = ly + uy
    sz = lz + uz
    ds = np.sqrt(sx * sx + sy * sy + sz * sz)
    hx, hy, hz = halfway(lx, ly, lz, ux, uy, uz)
    return hx, hy, hz, lx, ly, lz, dv, dl, ds


@njit_inline
def _guarded_halfway(light, j, px, py, pz, eye):
    """(ok, H, L) for light j at p; ok is False where the filters cannot bound the difference
    from the decision kernels' H (see FILTER_MARGIN), and the caller must pass on."""
    hx, hy, hz, lx, ly, lz, dv, dl, ds = _halfway_lengths(light, j, px, py, pz, eye)
    ok = (FILTER_MIN_DIST < dv < np.inf and FILTER_MIN_LV < ds < np.inf
          and (light[j, LIGHT_KIND] == LIGHT_DIRECTIONAL or FILTER_MIN_DIST < dl < np.inf))
    return ok, hx, hy, hz, lx, ly, lz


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
def vertex_halfways(positions, light, eye, out):
    """out (V, L, 5) float64: per vertex v and light j, H_v = H(p_v) (x, y, z), kappa_v and rho_v
    such that the decision kernels' H at any point p they form is within
    kappa_v |p - p_v|_1 + rho_v of H_v (kappa_v = inf where no such bound is derived).

    |unit(x) - unit(y)| <= 2 |x - y| / |y| gives |V(p) - V_v| <= 2 |p - p_v| / |eye - p_v|, the
    same for a point light's L, and |H(p) - H_v| <= 2 (|dL| + |dV|) / |L_v + V_v|; so
    kappa_v = 4 (1 / |eye - p_v| + 1 / |light - p_v|) / |L_v + V_v|. rho_v covers rounding
    (H_v, and the kernels' H, are within a few eps / |L + V| of exact)."""
    for v in prange(positions.shape[0]):
        px, py, pz = positions[v, 0], positions[v, 1], positions[v, 2]
        for j in range(light.shape[0]):
            hx, hy, hz, _, _, _, dv, dl, ds = _halfway_lengths(light, j, px, py, pz, eye)
            inv_dl = 0.0 if light[j, LIGHT_KIND] == LIGHT_DIRECTIONAL else 1.0 / dl
            kappa = 4.0 * (1.0 / dv + inv_dl) / ds * (1.0 + 1e-12)
            if not (FILTER_MIN_DIST < dv < np.inf and FILTER_MIN_LV < ds < np.inf
                    and kappa < np.inf):
                kappa = np.inf
            out[v, j, 0] = hx
            out[v, j, 1] = hy
            out[v, j, 2] = hz
            out[v, j, 3] = kappa
            out[v, j, 4] = 1e-13 * (1.0 + 1.0 / ds)


@njit_parallel
def edge_candidates(edge_lo, edge_hi, n_old, positions, normals, vertex_material, mat,
                    light, eye, q, thresholds, vertex_h, out):
    """out (E,) bool: False only where decide_edges certainly leaves the edge whole; edges with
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
            for j in range(light.shape[0]):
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
                    for side in range(sides(mat, m)):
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

        # Fine test: H at the midpoint, as decide_edges forms it.
        widen = 1.0 / np.sqrt(1.0 - half_chord2)
        mx = 0.5 * (positions[a, 0] + positions[b, 0])
        my = 0.5 * (positions[a, 1] + positions[b, 1])
        mz = 0.5 * (positions[a, 2] + positions[b, 2])
        candidate = False
        for j in range(light.shape[0]):
            ok, hx, hy, hz, lx, ly, lz = _guarded_halfway(light, j, mx, my, mz, eye)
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
                for side in range(sides(mat, m)):
                    sg = 1.0 if side == 0 else -1.0
                    reach = max(sg * h_a, sg * h_b)
                    reach = (reach * widen if reach > 0.0 else reach) + FILTER_MARGIN
                    if reach < thresholds[m, j]:
                        continue  # _edge_worst stops at its first test
                    scale = specular_scale(mat, light, m, j)
                    n_exp = mat[m, MAT_SHININESS]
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
def classify_faces(faces, face_edge, split_t, positions, normals, face_material, mat,
                   light, eye, vertex_h, out):
    """out (F,) int8: how many of the face's edges split (split_t > 0), or -1 where none does
    and decide_interior could still find an interior peak (0: it certainly finds none).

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
        n_sides = sides(mat, face_material[f])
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
                for j in range(light.shape[0]):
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
            for j in range(light.shape[0]):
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
        for j in range(light.shape[0]):
            ok, hx, hy, hz, _, _, _ = _guarded_halfway(light, j, px, py, pz, eye)
            c0 = sign * (hx * n12x + hy * n12y + hz * n12z)
            c1 = sign * (hx * n20x + hy * n20y + hz * n20z)
            c2 = sign * (hx * n01x + hy * n01y + hz * n01z)
            for side in range(n_sides):
                sg = 1.0 if side == 0 else -1.0
                if not ok or (sg * c0 >= -tol0 and sg * c1 >= -tol1 and sg * c2 >= -tol2):
                    possible = True
        out[f] = -1 if possible else 0
