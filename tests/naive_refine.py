"""Slow float64 numpy twins of gouraud.highlight.refine and refine_error: the largest Gouraud
specular error over a face by dense sampling, and the conforming refinement written with
dictionaries keyed by position tuples.

Conventions as in renderer/highlight/refine_error.py: a vertex carries a Phong normal nt
(unnormalised; unit(nt) is its shading normal), Phong's normal at barycentric b is
unit(sum b_k nt_k), errors are |Phong - Gouraud| of the specular term summed over lights, the
larger side of a two-sided material counting.
"""
import numpy as np

from gouraud.kernels.lighting import (LIGHT_KIND, LIGHT_RADIANCE, LIGHT_VECTOR, MAT_KS,
                                      MAT_SHININESS, MAT_SPECULAR, MAT_TWO_SIDED)
from tests.naive_highlight import halfway, spec_scale, specular, unit


def lighting_arrays(materials, lights, q):
    """Twin of refine_error.lighting_arrays in numpy: light kinds and vectors, shininess,
    two-sidedness, scale = ks * max_rgb(radiance * specular colour) and the N.H threshold
    (q / scale)^(1/n) (less 1e-9 relative), +inf where scale <= q, -inf where n < 1e-6."""
    kind = lights[:, LIGHT_KIND].astype(np.int32)
    vector = lights[:, LIGHT_VECTOR:LIGHT_VECTOR + 3].astype(np.float64)
    shininess = materials[:, MAT_SHININESS].astype(np.float64)
    two_sided = materials[:, MAT_TWO_SIDED] != 0.0
    radiance = lights[:, LIGHT_RADIANCE:LIGHT_RADIANCE + 3]
    spec = materials[:, MAT_SPECULAR:MAT_SPECULAR + 3]
    scale = materials[:, MAT_KS][:, None] * (radiance[None] * spec[:, None]).max(axis=2,
                                                                              initial=0.0)
    n = np.maximum(shininess, 1e-6)[:, None]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        cos_thr = (q / scale) ** (1.0 / n) * (1.0 - 1e-9)
    cos_thr = np.where(shininess[:, None] < 1e-6, -np.inf, cos_thr)
    cos_thr = np.where(~(scale > q), np.inf, cos_thr)
    return kind, vector, shininess, two_sided, scale, cos_thr


def dense_barycentrics(level):
    """(K, 3) barycentric points i/level, j/level, k/level of a triangle, vertices included."""
    i, j = np.meshgrid(np.arange(level + 1), np.arange(level + 1), indexing="ij")
    keep = i + j <= level
    u, v = i[keep] / level, j[keep] / level
    return np.stack([1.0 - u - v, u, v], axis=1)


def face_error_dense(p3, nt3, m, materials, lights, eye, level=200, zoom=20):
    """Largest |Phong - Gouraud| over the dense lattice of face (p3, nt3) (3, 3), material m,
    then over a lattice `zoom` times finer around its best point (narrow peaks at high
    shininess fall between the coarse points)."""
    b = dense_barycentrics(level)
    e = _errors_at(b, p3, nt3, m, materials, lights, eye)
    best = b[int(np.argmax(e))]
    step = np.arange(-zoom, zoom + 1) / (level * zoom)
    du, dv = np.meshgrid(step, step, indexing="ij")
    u = best[1] + du.ravel()
    v = best[2] + dv.ravel()
    keep = (u >= 0) & (v >= 0) & (u + v <= 1)
    fine = np.stack([1.0 - u[keep] - v[keep], u[keep], v[keep]], axis=1)
    return float(max(e.max(), _errors_at(fine, p3, nt3, m, materials, lights, eye).max()))


def _errors_at(b, p3, nt3, m, materials, lights, eye):
    """|Phong - Gouraud| at barycentric points b (K, 3)."""
    x = b @ p3
    n = unit(b @ nt3)
    vertex_n = unit(nt3)
    worst = np.zeros(len(b))
    for sg in ((1.0, -1.0) if materials[m, MAT_TWO_SIDED] != 0.0 else (1.0,)):
        total = np.zeros(len(b))
        for j in range(lights.shape[0]):
            scale = spec_scale(materials, lights, m, j)
            if not scale > 0:
                continue
            h, l = halfway(lights, j, x, eye)
            hv, lv = halfway(lights, j, p3, eye)
            phong = specular(scale, materials[m, MAT_SHININESS], sg * n, h, l)
            gouraud = b @ specular(scale, materials[m, MAT_SHININESS], sg * vertex_n, hv, lv)
            total += np.abs(phong - gouraud)
        worst = np.maximum(worst, total)
    return worst


def refine(positions, unit_normals, faces, max_depth, budget, requests, two_sided=False,
           stats=None):
    """The conforming refinement, brute force, from the kernel's unit normals (so the Phong
    normals of new vertices, sums and halvings of them, are the same bits). requests(face_positions (A, 3, 3),
    face_phong_normals (A, 3, 3), face_index (A,)) -> ((A,) bool, models) decides which faces
    of a pass request their edges; models[i] is face i's quadratic model (refine_error's row:
    per (light, side) the bump's edge-midpoint values) or None. A piece of a modelled face is
    decided from its parent's quadratic instead (model_of_piece, model_error). Returns a list
    of pieces, each ((p0, p1, p2), (nt0, nt1, nt2), input face) as tuples of floats, grouped by
    input face, and whether the budget stopped it. stats (a dict), if given, gets
    "by_model": how many decisions came from a model."""
    def key(p):
        return tuple(float(c) + 0.0 for c in p)

    pieces = [[(tuple(map(tuple, positions[f])), tuple(map(tuple, unit_normals[f])), i, None)]
              for i, f in enumerate(faces)]
    new = [pc for group in pieces for pc in group]
    leaves = len(faces)
    capped = False
    for _ in range(max_depth):
        if not new:
            break
        fresh = [i for i, pc in enumerate(new) if pc[3] is None]
        asked = [None] * len(new)
        if fresh:
            got, models = requests(np.array([new[i][0] for i in fresh]),
                                   np.array([new[i][1] for i in fresh]),
                                   np.array([new[i][2] for i in fresh]))
            for i, r, model in zip(fresh, got, models):
                asked[i] = bool(r)
                new[i] = new[i][:3] + (model,)
        for i, pc in enumerate(new):
            if asked[i] is None:
                asked[i] = model_error(pc[3], two_sided) > requests.q
                if stats is not None:
                    stats["by_model"] = stats.get("by_model", 0) + 1
        split = set()
        for pc, r in zip(new, asked):
            if r:
                for k in range(3):
                    split.add(frozenset((key(pc[0][k]), key(pc[0][(k + 1) % 3]))))
        if not split:
            break
        count = sum(sum(frozenset((key(p[k]), key(p[(k + 1) % 3]))) in split for k in range(3))
                    for group in pieces for p, _, _, _ in group)
        if leaves + count > budget:
            capped = True
            break
        leaves += count
        # The models found this pass, by piece (the records in `pieces` are the same tuples
        # before the update).
        updated = {(pc[0], pc[2]): pc[3] for pc in new}
        new = []
        for g, group in enumerate(pieces):
            out = []
            for pc in group:
                model = updated.get((pc[0], pc[2]), pc[3])
                pc = pc[:3] + (model,)
                made = split_face(pc[:3], split, key)
                if len(made) > 1:
                    made = [m + (None if model is None else model_of_piece(model, pc[0], m[0]),)
                            for m in made]
                    new += made
                else:
                    made = [pc]
                out += made
            pieces[g] = out
    return [pc[:3] for group in pieces for pc in group], capped


def quadratic_bump(model_row, b):
    """The model's bump at barycentrics b (K, 3), per column triple: 4 (e01 b0 b1 + e12 b1 b2 +
    e20 b2 b0), the quadratic that vanishes at the vertices and is e_k at edge k's
    midpoint. Returns (K, pairs)."""
    e = np.asarray(model_row, np.float64).reshape(-1, 3)
    return 4.0 * (np.outer(b[:, 0] * b[:, 1], e[:, 0]) + np.outer(b[:, 1] * b[:, 2], e[:, 1])
                  + np.outer(b[:, 2] * b[:, 0], e[:, 2]))


def model_of_piece(model_row, parent_positions, piece_positions):
    """The model of a piece of a modelled face: its corners' barycentrics in the parent
    (least squares in the parent's plane, snapped to halves: pieces' corners are corners or
    edge midpoints), and the parent's quadratic evaluated at the piece's corners and edge
    midpoints (midpoint value minus the mean of the ends: the linear part cancels)."""
    a = np.array(parent_positions, np.float64)
    x = np.array(piece_positions, np.float64)
    basis = np.stack([a[1] - a[0], a[2] - a[0]], axis=1)
    uv = np.linalg.lstsq(basis, (x - a[0]).T, rcond=None)[0].T
    uv = np.round(uv * 2.0) / 2.0
    b = np.stack([1.0 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]], axis=1)
    corners = quadratic_bump(model_row, b)
    mids = quadratic_bump(model_row, 0.5 * (b + np.roll(b, -1, axis=0)))
    e = mids - 0.5 * (corners + np.roll(corners, -1, axis=0))
    return e.T.reshape(-1)


def model_error(model_row, two_sided, level=240):
    """The error a model gives: per side the sum over lights of the bump's largest magnitude
    over the face (dense lattice), the larger side."""
    b = dense_barycentrics(level)
    bump = np.abs(quadratic_bump(model_row, b)).max(axis=0).reshape(-1, 2)
    sides = bump.sum(axis=0)
    return float(sides[0] if not two_sided else sides.max())


def split_face(piece, split, key):
    """The pieces of one face for the set of split edges (frozensets of position keys)."""
    (p, nt, root) = piece
    mid = []
    for k in range(3):
        k1 = (k + 1) % 3
        if frozenset((key(p[k]), key(p[k1]))) in split:
            mid.append((tuple(0.5 * (np.array(p[k]) + np.array(p[k1]))),
                        tuple(0.5 * (np.array(nt[k]) + np.array(nt[k1])))))
        else:
            mid.append(None)
    corner = [(p[k], nt[k]) for k in range(3)]
    n_split = sum(m is not None for m in mid)
    if n_split == 0:
        return [piece]

    def tri(a, b, c):
        return ((a[0], b[0], c[0]), (a[1], b[1], c[1]), root)
    if n_split == 3:
        v0, v1, v2 = corner
        m0, m1, m2 = mid
        return [tri(v0, m0, m2), tri(m0, v1, m1), tri(m2, m1, v2), tri(m0, m1, m2)]
    if n_split == 1:
        k = [m is not None for m in mid].index(True)
        a, b, c = corner[k], corner[(k + 1) % 3], corner[(k + 2) % 3]
        return [tri(a, mid[k], c), tri(mid[k], b, c)]
    missing = [m is None for m in mid].index(True)
    k = (missing + 1) % 3
    a, b, c = corner[k], corner[(k + 1) % 3], corner[(k + 2) % 3]
    pm, r = mid[k], mid[(k + 1) % 3]

    def d2(x, y):
        return float(np.sum((np.array(x[0]) - np.array(y[0])) ** 2))
    out = [tri(pm, b, r)]
    if d2(pm, c) <= d2(a, r):
        out += [tri(a, pm, c), tri(pm, r, c)]
    else:
        out += [tri(a, pm, r), tri(a, r, c)]
    return out


def range_may(cones, m, light_kind, light_vector, two_sided, cos_thr, eye, margin):
    """Twin of refine_bound.may_hold in numpy, over cones (CONE_COLUMNS, F): whether the range
    bound may let face f's specular error exceed q for some (light, side), or says nothing
    (wide cone, eye or point light within the face's ball, H turning 90 degrees or more);
    admitted from `margin` below the threshold cosine up. Written from the bound's definition:
    N.H over the face is within alpha + beta of its value for the cone's axis and H at the
    centre, beta the angle whose chord is how far H can move (2 (|dL| + |dV|) / |L + V|)."""
    ax, cos_a, centre, r = cones[0:3], cones[3], cones[5:8], cones[8]
    alpha = np.arccos(np.clip(cos_a, -1.0, 1.0))
    to_eye = np.asarray(eye, np.float64)[:, None] - centre
    de = np.linalg.norm(to_eye, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        v = to_eye / de
        may = ~((cos_a > 0.05) & (de > 2 * r) & np.isfinite(de))
        if len(light_kind) > 31:
            return np.ones(cones.shape[1], bool)
        for j in range(len(light_kind)):
            if cos_thr[m, j] == np.inf:
                continue
            if light_kind[j] == 0:  # directional: the stored vector is unit L
                l = np.repeat(light_vector[j][:, None], cones.shape[1], axis=1)
                dl = np.zeros(cones.shape[1])
                lit_ok = np.ones(cones.shape[1], bool)
            else:
                to_light = light_vector[j][:, None] - centre
                d = np.linalg.norm(to_light, axis=0)
                lit_ok = (d > 2 * r) & np.isfinite(d)
                l = to_light / d
                dl = 2 * r / d
            s = l + v
            ds = np.linalg.norm(s, axis=0)
            eps = np.where(ds > 1e-3, 2 * (dl + 2 * r / de) / ds * (1 + 1e-9) + 1e-12, 2.0)
            beta = 2 * np.arcsin(np.clip(eps / 2, 0, 1))
            gamma = alpha + beta
            turn_ok = (eps < 1) & (gamma < np.pi / 2)
            psi = np.arccos(np.clip((ax * s).sum(axis=0) / ds, -1, 1))
            sides = [psi, np.pi - psi] if two_sided[m] else [psi]
            hit = np.zeros(cones.shape[1], bool)
            for angle in sides:
                c_hi = np.cos(np.maximum(angle - gamma, 0.0))
                hit |= ~(c_hi < cos_thr[m, j] - margin)
            may |= ~(lit_ok & turn_ok) | hit
    return may
