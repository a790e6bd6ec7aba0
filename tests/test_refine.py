"""The conforming highlight refinement (renderer/highlight/refine.py, refine_error.py) against
its twins in tests/naive_refine.py, its hard cases, and through the renderer against Phong."""
import numba
import numpy as np
import pytest
from hypothesis import example, given, settings, strategies as st

from gouraud.highlight import refine as rf
from gouraud.highlight.common import unit_copy
from gouraud.highlight import refine_error as re_
from gouraud.kernels.lighting import MAT_COLUMNS, make_lights, make_materials
from gouraud.types import (Camera, Light, Material, RenderSettings, Scene, SceneObject,
                           WorldMesh)
from tests import naive_refine as naive
from tests.naive_highlight import icosphere, unit
from tests.render_helpers import split_counts
from tests.tolerances import (RF_ESTIMATE_ATOL, RF_ESTIMATE_RATIO, RF_FLOOR_PEAK,
                              RF_FLOOR_TRIANGLES, RF_MAX_ERROR_IN_Q, RF_TRIANGLE_FACTOR,
                              RF_TINY_INPUT_TRIANGLES)

seeds = st.integers(0, 2**32 - 1)


def material(shininess=100.0, ks=1.0, two_sided=False):
    return make_materials([dict(albedo=(1, 1, 1), ka=0.0, kd=0.0, ks=ks, shininess=shininess,
                                specular_color=(1.0, 1.0, 1.0), two_sided=two_sided)])


def lights_of(rows):
    return make_lights([dict(kind=k, vector=v, radiance=(1.0, 1.0, 1.0)) for k, v in rows])


def errors(positions, nt, faces, materials, lights, eye, q, stop=np.inf):
    kind, vector, shin, two, scale, cthr = re_.lighting_arrays(materials, lights, q)
    out = np.empty(len(faces))
    re_.face_errors(positions, nt, np.asarray(faces, np.int32), np.zeros(len(faces), np.int32),
                    kind, vector, shin, two, scale, cthr, np.asarray(eye, np.float64), stop, out)
    masks = np.empty(len(faces), np.int64)
    re_.face_masks(positions, nt, np.asarray(faces, np.int32), np.zeros(len(faces), np.int32),
                   kind, vector, two, cthr, np.asarray(eye, np.float64), masks)
    return out, masks


def random_face(rng, kind):
    """A triangle, Phong normals and a light/eye set-up drawn to cover generic, nearly flat,
    wide-cone and adversarial cases (a light or the eye on a vertex, grazing L + V)."""
    scale = 10.0 ** rng.uniform(-3, 3)
    p = rng.normal(size=(3, 3)) * scale
    base = unit(rng.normal(size=3))
    if kind == "plane":
        # Flat-shaded: every normal the plane's (either side), to 6-decimal rounding at most.
        base = unit(np.cross(p[1] - p[0], p[2] - p[0])) * rng.choice([-1.0, 1.0])
    # (The plane kind's draw only for it: the other kinds keep their seeds' faces.)
    spread = (1e-7 * rng.uniform() if kind == "plane" else
              {"flat": 0.0, "near_flat": 1e-4, "generic": 0.3, "wide": 1.5}.get(kind, 0.3))
    nt = unit(base + spread * rng.normal(size=(3, 3)))
    if kind == "antiparallel":
        nt[1] = unit(-nt[0] + 1e-3 * rng.normal(size=3))
    centre = p.mean(axis=0)
    eye = centre + base * scale * rng.uniform(1.0, 20.0) + rng.normal(size=3) * scale
    light = ("point", centre + unit(base + rng.normal(size=3) * 0.5) * scale * rng.uniform(0.5, 10))
    if rng.uniform() < 0.4:
        light = ("directional", -unit(base + rng.normal(size=3) * 0.5))
    if kind == "light_on_vertex":
        light = ("point", p[0].copy())
    if kind == "eye_on_vertex":
        eye = p[1].copy()
    if kind == "grazing" and light[0] == "point":
        eye = 2 * centre - light[1]  # L + V ~ 0 near the centre
    return p, nt, lights_of([light]), eye


FACE_KINDS = ["generic", "flat", "plane", "near_flat", "wide", "antiparallel", "light_on_vertex",
              "eye_on_vertex", "grazing"]


@settings(max_examples=150, deadline=None)
@given(seeds, st.sampled_from(FACE_KINDS), st.sampled_from([10.0, 100.0, 1000.0]),
       st.booleans(), st.sampled_from([0.005, 0.02, 0.1]))
# A large face near a point light: Gauss-Newton from the centroid leaves the face though the
# peak is inside (found by hypothesis; the estimate saw 0.19 of a 1.0 error).
@example(seed=960187, kind="generic", shininess=1000.0, two_sided=False, q=0.02)
# A point light almost on a flat face: a spike near its foot that no other start reaches.
@example(seed=1329692, kind="flat", shininess=100.0, two_sided=False, q=0.1)
def test_estimate_matches_dense_twin(seed, kind, shininess, two_sided, q):
    rng = np.random.default_rng(seed)
    p, nt, lights, eye = random_face(rng, kind)
    materials = material(shininess, two_sided=two_sided)
    est, mask = errors(p, nt, [[0, 1, 2]], materials, lights, eye, q)
    dense = naive.face_error_dense(p, nt, 0, materials, lights, eye)
    assert np.isfinite(est[0])
    if mask[0] == 0:
        assert dense <= q, "the rejection test dropped a face whose error exceeds q"
    if kind in ("antiparallel", "eye_on_vertex", "light_on_vertex", "grazing"):
        # Near antiparallel normals, where H is undefined at a vertex and where L + V passes
        # through 0, the error has jumps and spikes narrower than any lattice: only
        # finiteness and the rejection are checked.
        return
    # A sample of the error function cannot exceed its maximum (the dense lattice is itself
    # sampled: RF_ESTIMATE_ATOL covers the gap between its points).
    assert est[0] <= dense * (1 + RF_ESTIMATE_ATOL) + 1e-12
    if dense > q / RF_ESTIMATE_RATIO:
        assert est[0] > q, "a face with an error well above q would not be split"
    if dense > q:
        # Where the error exceeds q, the estimate must see a good share of it.
        assert est[0] >= RF_ESTIMATE_RATIO * dense, (est[0], dense)


def small_face(rng):
    """A face small against its highlight, placed on or near it: the pieces deep passes see,
    where refine_bound's curvature bound and the quick estimate do the work."""
    scale = 10.0 ** rng.uniform(-2, 2)
    base = unit(rng.normal(size=3))
    p = rng.normal(size=(3, 3)) * scale * 10.0 ** rng.uniform(-3, -0.5)
    nt = unit(base + 10.0 ** rng.uniform(-3.5, -0.7) * rng.normal(size=(3, 3)))
    if rng.uniform() < 0.5:  # a deep piece's Phong normals are means, shorter than 1
        nt = nt * rng.uniform(0.9, 1.0, size=(3, 1))
    centre = p.mean(axis=0)
    eye = centre + unit(base + rng.normal(size=3) * 0.3) * scale * rng.uniform(1.0, 20.0)
    view = unit(eye - centre)
    aim = unit(base + rng.normal(size=3) * 10.0 ** rng.uniform(-3, -0.5))
    towards = unit(2 * np.dot(aim, view) * aim - view)  # L whose H is `aim` at the centre
    light = (("directional", -towards) if rng.uniform() < 0.5
             else ("point", centre + towards * scale * rng.uniform(0.5, 10)))
    return p, nt, lights_of([light]), eye


def bounds_of(p, nt, materials, lights, eye, q):
    kind, vector, shin, two, scale, cthr = re_.lighting_arrays(materials, lights, q)
    out = [np.zeros(1, np.int64), np.zeros(1), np.zeros(1, np.bool_), np.zeros(1, np.bool_)]
    re_.face_bounds(p, nt, np.array([[0, 1, 2]], np.int32), np.zeros(1, np.int32), kind,
                    vector, shin, two, scale, cthr, np.asarray(eye, np.float64), *out, q)
    return [x[0] for x in out]


@settings(max_examples=150, deadline=None)
@given(seeds, st.sampled_from(FACE_KINDS + ["small"] * 4),
       st.sampled_from([2.0, 10.0, 100.0, 1000.0]), st.booleans(),
       st.sampled_from([0.005, 0.02, 0.1]))
def test_bound_is_above_the_dense_error(seed, kind, shininess, two_sided, q):
    # refine_bound's bound must hold wherever it is finite: a face it accepts (bound <= q) is
    # never above q, and face_over agrees with the bound and the estimate.
    rng = np.random.default_rng(seed)
    p, nt, lights, eye = small_face(rng) if kind == "small" else random_face(rng, kind)
    materials = material(shininess, two_sided=two_sided)
    mask, bound, quadratic, over = bounds_of(p, nt, materials, lights, eye, q)
    dense = naive.face_error_dense(p, nt, 0, materials, lights, eye)
    assert not np.isnan(bound)
    if mask == 0:
        assert dense <= q  # no candidate: the range bound alone rules the light out
    elif np.isfinite(bound):
        assert dense <= bound * (1 + RF_ESTIMATE_ATOL) + 1e-12, (dense, bound)
    if bound <= q:
        assert not over
        # Quiet pieces (refine_error MODEL_QUIET): each of the four midpoint pieces, with the
        # refinement's Phong normals, is within the parent's bound too.
        m = 0.5 * (p + np.roll(p, -1, axis=0))
        mn = 0.5 * (nt + np.roll(nt, -1, axis=0))
        for corners in ([0, 3, 5], [3, 1, 4], [5, 4, 2], [3, 4, 5]):
            pp = np.concatenate([p, m])[corners]
            pn = np.concatenate([nt, mn])[corners]
            piece = naive.face_error_dense(pp, pn, 0, materials, lights, eye, level=60)
            assert piece <= max(bound, q) * (1 + RF_ESTIMATE_ATOL) + 1e-12, (piece, bound)
    est, _ = errors(p, nt, [[0, 1, 2]], materials, lights, eye, q)
    assert over == (bound > q and est[0] > q)


@settings(max_examples=200, deadline=None)
@given(seeds, st.sampled_from([2.0, 10.0, 100.0, 1000.0]), st.booleans(),
       st.sampled_from([0.005, 0.02, 0.1]))
def test_quick_estimate_on_small_faces_matches_dense_twin(seed, shininess, two_sided, q):
    # Where refine_bound calls a face small against its highlight, face_error samples only the
    # edge midpoints (the quadratic bump): it must still see a good share of the error, and
    # no more than there is.
    rng = np.random.default_rng(seed)
    p, nt, lights, eye = small_face(rng)
    materials = material(shininess, two_sided=two_sided)
    _, _, quadratic, _ = bounds_of(p, nt, materials, lights, eye, q)
    est, mask = errors(p, nt, [[0, 1, 2]], materials, lights, eye, q)
    dense = naive.face_error_dense(p, nt, 0, materials, lights, eye)
    assert np.isfinite(est[0])
    if mask[0] == 0:
        assert dense <= q
        return
    assert est[0] <= dense * (1 + RF_ESTIMATE_ATOL) + 1e-12
    if dense > q:
        assert est[0] >= RF_ESTIMATE_RATIO * dense, (est[0], dense, quadratic)


@settings(max_examples=100, deadline=None)
@given(seeds, st.integers(0, 3), st.integers(0, 4), st.sampled_from([0.0, 0.02, 0.5, 2.0]))
def test_lighting_arrays_match_twin(seed, n_materials, n_lights, q):
    # Random tables with the hard values: ks, radiance or specular colour 0 (scale 0),
    # shininess 0 and tiny (the -inf threshold), scale equal to q.
    rng = np.random.default_rng(seed)
    mats = make_materials([dict(albedo=(1, 1, 1), ka=0.1, kd=0.5,
                                ks=float(rng.choice([0.0, 0.02, rng.uniform(0, 2)])),
                                shininess=float(rng.choice([0.0, 1e-7, 1.0, rng.uniform(0, 1e4)])),
                                specular_color=rng.choice([0.0, 1.0], 3) * rng.uniform(0, 1, 3),
                                two_sided=bool(rng.integers(2)))
                           for _ in range(n_materials)]) if n_materials else np.zeros(
        (0, MAT_COLUMNS))
    lights = make_lights([dict(kind=str(rng.choice(["directional", "point"])),
                               vector=rng.normal(size=3), radiance=rng.uniform(0, 2, 3)
                               * rng.integers(0, 2))
                          for _ in range(n_lights)])
    got = re_.lighting_arrays(mats, lights, q)
    want = naive.lighting_arrays(mats, lights, q)
    for g, w in zip(got, want):
        assert g.dtype == w.dtype and g.shape == w.shape
        np.testing.assert_allclose(g, w, rtol=1e-14, atol=0)


# The piece shapes refine._emit makes, as corners in the parent's barycentrics (b0, b1, b2):
# a 4-split's four, a 2-split's two (edge 0 split) and a 3-split's three (edges 0 and 1 split,
# the quadrilateral cut either way).
V0, V1, V2 = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
M0, M1, M2 = (0.5, 0.5, 0.0), (0.0, 0.5, 0.5), (0.5, 0.0, 0.5)
PIECE_SHAPES = [(V0, M0, M2), (M0, V1, M1), (M2, M1, V2), (M0, M1, M2), (V0, M0, V2),
                (M0, V1, V2), (M0, V1, M1), (V0, M0, V2), (M0, M1, V2), (V0, M0, M1),
                (V0, M1, V2)]


@settings(max_examples=80, deadline=None)
@given(seeds, st.integers(1, 6), st.integers(1, 4), st.booleans())
def test_piece_model_error_matches_twin(seed, depth, n_lights, two_sided):
    # A modelled face's pieces are decided from its model and their corners in it, composed
    # level by level (piece_corners): against the twin's bump, evaluated densely at the corners
    # found by multiplying the levels' barycentric matrices.
    rng = np.random.default_rng(seed)
    width = re_.model_width(n_lights)
    model = rng.normal(size=(1, width)) * 10.0 ** rng.uniform(-3, 0)
    model[0, rng.uniform(size=width) < 0.2] = 0.0  # pairs a mask ruled out
    shapes = [PIECE_SHAPES[i] for i in rng.integers(len(PIECE_SHAPES), size=depth)]
    steps = np.array([[c[0][0], c[0][2], c[1][0], c[1][2], c[2][0], c[2][2]] for c in shapes])
    corners = np.empty((depth, 6))
    re_.nested_corners(steps, corners)
    got = np.empty(depth)
    re_.piece_model_errors(model, np.zeros(depth, np.int64), corners, 2 if two_sided else 1,
                           got)
    frame = np.eye(3)
    for k, shape in enumerate(shapes):
        frame = np.array(shape) @ frame  # the piece's corners in the face's barycentrics
        np.testing.assert_array_equal(corners[k], frame[:, [0, 2]].reshape(-1))
        at_corners = naive.quadratic_bump(model[0], frame)
        at_mids = naive.quadratic_bump(model[0], 0.5 * (frame + np.roll(frame, -1, axis=0)))
        piece_model = (at_mids - 0.5 * (at_corners + np.roll(at_corners, -1, axis=0))).T
        want = naive.model_error(piece_model.reshape(-1), two_sided)
        assert got[k] == pytest.approx(want, rel=1e-3, abs=1e-15)


def test_small_faces_are_often_quadratic():
    # The quick path is exercised: most small faces near their highlight qualify.
    rng = np.random.default_rng(7)
    hits = []
    for _ in range(200):
        p, nt, lights, eye = small_face(rng)
        hits.append(bounds_of(p, nt, material(100.0), lights, eye, 0.02)[2])
    assert 0.2 < np.mean(hits) < 1.0


def test_edge_faces_lists_the_faces_beside_each_edge():
    from gouraud.geometry.edges import edge_faces
    _, f = icosphere(1)
    t = rf.refine_tables(*icosphere(1))
    start, faces = edge_faces(t[3], len(t[1]))
    for e in range(len(t[1])):
        want = sorted(i for i in range(len(f)) for k in range(3) if t[3][i, k] == e)
        assert sorted(faces[start[e]:start[e + 1]]) == want


@pytest.mark.xfail(strict=True, reason="known miss: the error's peak on an edge's flank, where "
                   "Gouraud is near 0 and N.H is not largest, at shininess 1000")
def test_estimate_known_miss_on_a_narrow_edge_flank():
    # Found by exploring (HYPOTHESIS_PROFILE=explore): the estimate samples the edge at its
    # N.H peak (t = 0.46) while the error peaks at t = 0.56 (0.34 against 0.074 there). Kept
    # as a strict xfail so a fix shows.
    rng = np.random.default_rng(438912)
    p, nt, lights, eye = random_face(rng, "generic")
    materials = material(1000.0)
    est, _ = errors(p, nt, [[0, 1, 2]], materials, lights, eye, 0.1)
    dense = naive.face_error_dense(p, nt, 0, materials, lights, eye)
    assert est[0] >= RF_ESTIMATE_RATIO * dense


@pytest.mark.parametrize("kind", ["light_on_vertex", "eye_on_vertex"])
def test_halfway_guard_does_not_depend_on_vertex_order(kind):
    # Issue 12, bug 1: the old filter divided by |L + V| before checking it, and the NaN rows
    # let the order in which a face lists its vertices decide whether an interior peak is
    # found. Here a light (or the eye) sits on one vertex of a face whose highlight is inside.
    p = np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]])
    nt = unit(np.array([[-0.3, -0.2, 1.0], [0.3, -0.2, 1.0], [0.0, 0.35, 1.0]]))
    eye = np.array([0.0, 0.0, 50.0])
    light = ("directional", (0.0, 0.0, -1.0))
    if kind == "light_on_vertex":
        light = ("point", tuple(p[0]))
    else:
        eye = p[0].copy()
    lights = lights_of([light])
    materials = material(400.0)
    found = []
    for order in ([0, 1, 2], [1, 2, 0], [2, 0, 1], [0, 2, 1]):
        est, _ = errors(p, nt, [order], materials, lights, eye, 0.01)
        assert np.isfinite(est[0])
        found.append(est[0] > 0.01)
        r = rf.split_refine(p, nt, np.zeros(3, np.int32), np.array([order], np.int32),
                            np.zeros(1, np.int32), materials, lights, eye, 0.01, 3)
        assert np.isfinite(r.positions).all() and np.isfinite(r.normals).all()
    assert len(set(found)) == 1


# ---------------------------------------------------------------------------------------------
# The refinement against its twin
# ---------------------------------------------------------------------------------------------

def sphere_mesh(subdivisions=1, crease=False):
    """Icosphere; with crease=True every vertex with x > 0 is duplicated for the faces with
    centroid x > 0 and given a tilted normal there (a crease along a meridian band)."""
    p, f = icosphere(subdivisions)
    n = p.copy()
    if crease:
        p = np.concatenate([p, p])
        n = np.concatenate([n, unit(n + np.array([0.3, 0.0, 0.0]))])
        f = f.copy()
        right = p[f].mean(axis=1)[:, 0] > 0
        f[right] += len(n) // 2
    return p, n, f


def kernel_pieces(result):
    return [(tuple(map(tuple, result.positions[f])), result.normals[f], int(parent))
            for f, parent in zip(result.faces, result.face_parent)]


def twin_requests(materials, lights, eye, q, face_material):
    def requests(fp, fnt, root):
        pos = fp.reshape(-1, 3)
        nt = fnt.reshape(-1, 3)
        faces = np.arange(len(pos), dtype=np.int32).reshape(-1, 3)
        kind, vector, shin, two, scale, cthr = re_.lighting_arrays(materials, lights, q)
        over = np.zeros(len(faces), np.bool_)
        state = np.zeros(len(faces), np.int8)
        model = np.zeros((len(faces), re_.model_width(len(kind))))
        re_.face_models(pos, nt, faces, face_material[root].astype(np.int32), kind, vector,
                        shin, two, scale, cthr, eye, q, over, state, model)
        # A quiet face (bound <= q) is, for its pieces, a model of no error.
        return over, [model[i].copy() if state[i] == re_.MODEL_QUADRATIC
                      else np.zeros(model.shape[1]) if state[i] == re_.MODEL_QUIET else None
                      for i in range(len(faces))]
    requests.q = q
    return requests


@pytest.mark.parametrize("crease", [False, True])
@pytest.mark.parametrize("q, depth, subdivisions, shininess, two_sided", [
    (0.02, 4, 1, 200.0, False), (0.002, 3, 1, 200.0, False), (0.0, 2, 1, 200.0, False),
    # Small faces against the highlight: most decisions after the first come from models.
    (0.002, 4, 3, 60.0, False), (0.001, 3, 2, 30.0, True)])
def test_refinement_matches_twin(crease, q, depth, subdivisions, shininess, two_sided):
    p, n, f = sphere_mesh(subdivisions, crease)
    materials = material(shininess, two_sided=two_sided)
    lights = lights_of([("directional", (-0.3, -0.2, -1.0)), ("point", (0.5, 0.4, 2.0))])
    eye = np.array([0.2, 0.1, 4.0])
    vm, fm = np.zeros(len(p), np.int32), np.zeros(len(f), np.int32)
    r = rf.split_refine(p, n, vm, f, fm, materials, lights, eye, q, depth)
    stats = {}
    want, capped = naive.refine(p, unit_copy(n), f, depth, rf.budget_triangles(len(f)),
                                twin_requests(materials, lights, eye, q, fm), two_sided,
                                stats)
    if subdivisions > 1:
        assert stats.get("by_model", 0) > 100
    # Within an input face, pieces come in creation order (kernel) or in place (twin).
    got = sorted(kernel_pieces(r), key=lambda pc: (pc[2], pc[0]))
    want = sorted(want, key=lambda pc: (pc[2], pc[0]))
    assert r.stats["split_capped"] == capped
    assert len(got) == len(want)
    for (gp, gn, gr), (wp, wnt, wr) in zip(got, want):
        assert gr == wr and gp == wp
        np.testing.assert_allclose(gn, unit(np.array(wnt)), atol=1e-12)
    assert r.stats["triangles_out"] > len(f)


@pytest.mark.parametrize("crease", [False, True])
def test_closed_mesh_stays_closed(crease):
    # Every edge of a closed mesh, keyed by its end positions, is used by exactly two faces
    # after refinement: no T-junction, creases included (both sides split together).
    p, n, f = sphere_mesh(1, crease)
    lights = lights_of([("directional", (-0.3, -0.2, -1.0))])
    r = rf.split_refine(p, n, np.zeros(len(p), np.int32), f, np.zeros(len(f), np.int32),
                        material(300.0), lights, np.array([0.0, 0.0, 4.0]), 0.002, 5)
    assert r.stats["triangles_out"] > 2 * len(f)
    counts = {}
    for face in r.faces:
        for k in range(3):
            a = tuple(r.positions[face[k]])
            b = tuple(r.positions[face[(k + 1) % 3]])
            e = (min(a, b), max(a, b))
            counts[e] = counts.get(e, 0) + 1
    assert set(counts.values()) == {2}


def test_same_output_for_any_thread_count():
    p, f = icosphere(4)  # 5,120 faces; the q makes the first pass's faces all candidates
    lights = lights_of([("point", (0.5, 0.4, 3.0))])
    args = (p, p, np.zeros(len(p), np.int32), f, np.zeros(len(f), np.int32), material(50.0),
            lights, np.array([0.0, 0.0, 4.0]), 0.001, 3)
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = rf.split_refine(*args)
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        two = rf.split_refine(*args)
    finally:
        numba.set_num_threads(before)
    for a, b in zip(one[:-1], two[:-1]):
        assert np.array_equal(a, b)
    assert split_counts(one.stats) == split_counts(two.stats)


@pytest.mark.parametrize("n_chunks", [1, 2, 3, 7, 8, 64, 65])
@pytest.mark.parametrize("threads", [1, 2, 3, 8])
def test_parallel_chunks_are_dealt_out_once_each(n_chunks, threads):
    # The parallel decisions' iterations map onto the chunks one to one, and the contiguous
    # block of iterations each thread gets (Numba's static schedule) holds every threads-th
    # chunk, so work bunched in space is shared out.
    block = -(-n_chunks // threads)
    taken = [rf._interleaved(i, block, threads) for i in range(block * threads)]
    assert sorted(c for c in taken if c < n_chunks) == list(range(n_chunks))
    for t in range(threads):
        mine = [c for c in taken[t * block:(t + 1) * block] if c < n_chunks]
        assert all(c % threads == t for c in mine)


def test_budget_caps_a_runaway_refinement():
    # Issue 12, bug 2: q = 0 grows 4x per pass; depth 16 must stop at the budget, promptly.
    p, f = icosphere(1)  # 80 faces
    lights = lights_of([("directional", (0.0, 0.0, -1.0))])
    r = rf.split_refine(p, p, np.zeros(len(p), np.int32), f, np.zeros(len(f), np.int32),
                        material(10.0), lights, np.array([0.0, 0.0, 4.0]), 0.0, 16)
    assert r.stats["split_capped"] is True
    assert len(r.faces) <= rf.budget_triangles(len(f))
    assert r.stats["depth_reached"] < 16
    assert "budget" in rf.cap_warning(r.stats)
    assert rf.cap_warning(dict(r.stats, split_capped=False)) is None


def test_tables_skip_checks_only_for_the_arrays_they_checked():
    # A second frame with the loader's own arrays skips the O(V + F) checks; any other array,
    # even of equal shape, is checked again.
    p, n, f = sphere_mesh(1, False)
    rest = (np.zeros(len(f), np.int32), material(200.0),
            lights_of([("directional", (-0.3, -0.2, -1.0))]), np.array([0.0, 0.0, 4.0]), 0.01, 3)
    tables = rf.refine_tables(p, f, n)
    assert not tables.mesh_checked
    first = rf.split_refine(p, n, np.zeros(len(p), np.int32), f, *rest, tables=tables)
    assert tables.mesh_checked
    again = rf.split_refine(p, n, np.zeros(len(p), np.int32), f, *rest, tables=tables)
    for x, y in zip(first[:-1], again[:-1]):
        assert np.array_equal(x, y)
    bad = p.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="positions must be finite"):
        rf.split_refine(bad, n, np.zeros(len(p), np.int32), f, *rest, tables=tables)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(0, 200), st.integers(1, 3))
def test_cluster_materials_match_twin(seed, n_faces, n_materials):
    rng = np.random.default_rng(seed)
    order = rng.permutation(n_faces).astype(np.int32)
    # Mostly uniform runs (as real objects are), some mixed.
    face_material = np.repeat(rng.integers(0, n_materials, max(1, n_faces // 40 + 1)),
                              40)[:n_faces].astype(np.int32)
    flip = rng.random(n_faces) < 0.02
    face_material[flip] = rng.integers(0, n_materials, flip.sum())
    n_clusters = (n_faces + rf.CLUSTER - 1) // rf.CLUSTER
    want = np.array([m[0] if (m == m[0]).all() else -1 for m in
                     (face_material[order[c * rf.CLUSTER:(c + 1) * rf.CLUSTER]]
                      for c in range(n_clusters))], np.int32)
    assert np.array_equal(rf.cluster_materials(order, face_material, n_clusters), want)


def test_cluster_materials_follow_the_face_material_array():
    # Two objects (materials 0 and 1: the sphere's halves z < 0 and z > 0, each nearly all
    # whole clusters of the faces' Morton order) of one sphere: a split with the materials
    # swapped (a new array) must not reuse the kept per-cluster materials.
    p, n, f = sphere_mesh(2, False)
    glossy, matte = material(400.0), material(4.0)
    mats = np.concatenate([glossy, matte])
    rest = (lights_of([("directional", (-0.3, -0.2, -1.0))]), np.array([0.0, 0.0, 4.0]), 0.01, 3)
    vm = np.zeros(len(p), np.int32)
    # The lit half (z > 0) glossy first: kept materials would then judge it glossy again.
    half = (p[f].mean(axis=1)[:, 2] <= 0).astype(np.int32)
    tables = rf.refine_tables(p, f, n)
    a = rf.split_refine(p, n, vm, f, half, mats, *rest, tables=tables)
    assert (tables.cluster_material[2] >= 0).sum() >= 8
    b = rf.split_refine(p, n, vm, f, 1 - half, mats, *rest, tables=tables)
    fresh = rf.split_refine(p, n, vm, f, 1 - half, mats, *rest)
    for x, y in zip(b[:-1], fresh[:-1]):
        assert np.array_equal(x, y)
    assert len(a.faces) != len(b.faces)


def test_tables_skip_material_checks_only_for_the_arrays_and_counts_they_checked():
    p, n, f = sphere_mesh(1, False)
    vertex_material = np.zeros(len(p), np.int32)
    face_material = np.ones(len(f), np.int32)   # the second of two materials
    two = np.concatenate([material(200.0), material(50.0)])
    rest = (lights_of([("directional", (-0.3, -0.2, -1.0))]), np.array([0.0, 0.0, 4.0]), 0.01, 3)
    tables = rf.refine_tables(p, f, n)
    first = rf.split_refine(p, n, vertex_material, f, face_material, two, *rest, tables=tables)
    assert tables.materials_checked == (vertex_material, face_material, 2)
    again = rf.split_refine(p, n, vertex_material, f, face_material, two, *rest, tables=tables)
    for x, y in zip(first[:-1], again[:-1]):
        assert np.array_equal(x, y)
    # The same arrays against fewer materials are checked again: index 1 is out of range.
    with pytest.raises(ValueError, match="face_material indexes a material out of range"):
        rf.split_refine(p, n, vertex_material, f, face_material, material(200.0), *rest,
                        tables=tables)
    # Another array, even of equal shape, is checked again.
    bad = face_material.copy()
    bad[3] = 2
    with pytest.raises(ValueError, match="face_material indexes a material out of range"):
        rf.split_refine(p, n, vertex_material, f, bad, two, *rest, tables=tables)
    assert tables.materials_checked[1] is face_material


def test_tables_given_or_not_and_mismatch():
    p, n, f = sphere_mesh(1, True)
    args = (p, n, np.zeros(len(p), np.int32), f, np.zeros(len(f), np.int32), material(200.0),
            lights_of([("directional", (-0.3, -0.2, -1.0))]), np.array([0.0, 0.0, 4.0]), 0.01,
            3)
    a = rf.split_refine(*args)
    b = rf.split_refine(*args, tables=rf.refine_tables(p, f))
    for x, y in zip(a[:-1], b[:-1]):
        assert np.array_equal(x, y)
    c = rf.split_refine(*args, tables=rf.refine_tables(p, f, n))
    for x, y in zip(a[:-1], c[:-1]):
        assert np.array_equal(x, y)
    bad = rf.refine_tables(p, f[::-1].copy())
    with pytest.raises(ValueError):
        rf.split_refine(*args, tables=bad)
    # A forged face list beside the edges is refused too.
    forged = list(rf.refine_tables(p, f))
    forged[5] = forged[5][::-1].copy()
    forged[5][0] = (forged[5][0] + 1) % len(f)
    with pytest.raises(ValueError):
        rf.split_refine(*args, tables=tuple(forged))


def test_no_specular_or_depth_zero_never_splits():
    p, f = icosphere(1)
    args = (p, p, np.zeros(len(p), np.int32), f, np.zeros(len(f), np.int32))
    lights = lights_of([("directional", (0.0, 0.0, -1.0))])
    eye = np.array([0.0, 0.0, 4.0])
    for mats, depth in ((material(100.0, ks=0.0), 4), (material(100.0), 0)):
        r = rf.split_refine(*args, mats, lights, eye, 0.0, depth)
        assert len(r.faces) == len(f) and r.stats["depth_reached"] == 0
        phases = r.stats["split_phases_ms"]
        assert list(phases) == ["first_pass", *rf.PHASES, "glue"]
        assert all(phases[name] == 0.0 for name in rf.PHASES)


def test_a_split_that_adds_no_vertex_is_its_input_and_the_world_renders_as_it_is(tmp_path):
    # surface.split_surface returns the world itself when the split added no vertex and kept
    # the face count: that must mean the input faces, in order, each its own parent.
    import gouraud
    from gouraud.plan import plan_effects
    from gouraud.surface import split_surface
    from gouraud.world import frame_camera, load_world, scene_arrays
    from scenes.generate_meshes import icosphere as icosphere_file, write_obj

    p, f = icosphere(2)
    args = (p, p, np.zeros(len(p), np.int32), f, np.zeros(len(f), np.int32))
    eye = np.array([0.0, 0.0, 4.0])
    for mats, light, q, depth in ((material(100.0), (0.0, 0.0, 1.0), 0.02, 4),   # lit from behind
                                  (material(100.0), (0.0, 0.0, -1.0), 2.0, 4),   # q above ks
                                  (material(100.0), (0.0, 0.0, -1.0), 0.02, 0)):
        r = rf.split_refine(*args, mats, lights_of([("directional", light)]), eye, q, depth)
        assert r.stats["vertices_added"] == 0 and len(r.faces) == len(f)
        assert np.array_equal(r.faces, f) and np.array_equal(r.face_parent, np.arange(len(f)))
        assert not r.face_class.any() and not r.face_depth.any()
    path = str(tmp_path / "ico.obj")
    write_obj(path, *icosphere_file(2), "icosphere")
    for q, split in ((0.002, True), (10.0, False)):
        scene = gouraud.with_overrides(gouraud.scene_for_mesh(path), shading="adaptive", q=q)
        world = load_world(scene, [])
        plan = plan_effects(scene)
        eye = np.asarray(frame_camera(scene, world).eye, np.float64)
        split_world, result = split_surface(plan, world, scene_arrays(scene, plan.active_lights),
                                            eye, scene.render)
        assert (split_world is world) is not split, (q, result.stats["vertices_added"])


def test_split_phases_account_for_the_split_time():
    import platform
    import time

    p, f = icosphere(2)
    lights = lights_of([("directional", (-0.3, -0.4, -1.0))])
    args = (p, p, np.zeros(len(p), np.int32), f, np.zeros(len(f), np.int32), material(200.0),
            lights, np.array([0.0, 0.0, 4.0]), 0.002, 4)
    rf.split_refine(*args)  # (compiled before timing)
    t = time.perf_counter()
    r = rf.split_refine(*args)
    wall_ms = (time.perf_counter() - t) * 1e3
    assert r.stats["depth_reached"] >= 2 and r.stats["split_decisions"] > 0
    phases = r.stats["split_phases_ms"]
    assert list(phases) == ["first_pass", *rf.PHASES, "glue"]
    if platform.machine().lower() not in ("x86_64", "amd64", "aarch64", "arm64"):
        pytest.skip(f"{platform.machine()}: no cycle counter known to LLVM here")
    assert all(isinstance(v, float) and v > 0.0 for v in phases.values()), phases
    # Parts of one call's wall time: together at most the call.
    assert sum(phases.values()) <= wall_ms * (1 + 1e-9), (phases, wall_ms)


def test_cycle_counter_counts_up():
    import platform

    from gouraud.jit import cycles

    @numba.njit
    def two_reads(n):
        a = cycles()
        x = 0.0
        for i in range(n):
            x += np.sqrt(i)
        return a, cycles(), x

    if platform.machine().lower() not in ("x86_64", "amd64", "aarch64", "arm64"):
        pytest.skip(f"{platform.machine()}: no cycle counter known to LLVM here")
    a, b, _ = two_reads(100_000)
    assert 0 < a < b


# ---------------------------------------------------------------------------------------------
# Through the renderer, against Phong (image comparisons)
# ---------------------------------------------------------------------------------------------

def spec_scene(source, shininess, camera, light, q=0.02, size=320):
    return Scene(source=source, width=size, height=size, background=(0.0, 0.0, 0.0),
                 camera=camera, ambient=(0.0, 0.0, 0.0), lights=(light,),
                 objects=(SceneObject(source, material=Material(ka=0.0, kd=0.0, ks=1.0,
                                                                shininess=shininess)),),
                 render=RenderSettings(q=q))


def refined_against_phong(scene, world, max_depth):
    """(max |refined Gouraud - Phong| over covered pixels 2 px from any silhouette or
    background, refined triangle count, Phong peak, refined peak)."""
    from dataclasses import replace

    from gouraud import pipeline
    from tests.render_helpers import render

    materials, lights, _ = pipeline.scene_arrays(scene)
    r = rf.split_refine(world.positions, world.normals, world.vertex_material, world.faces,
                        world.face_material, materials, lights, np.asarray(scene.camera.eye),
                        scene.render.q, max_depth)
    split = WorldMesh(r.positions, r.normals, r.faces, r.vertex_material,
                      world.face_material[r.face_parent])
    phong = render(replace(scene, render=replace(scene.render, shading="phong")), world=world)
    gour = render(replace(scene, render=replace(scene.render, shading="gouraud")), world=split)
    covered = (phong.extras["vis"].face >= 0) & (gour.extras["vis"].face >= 0)
    inner = covered.copy()
    for axis in (0, 1):
        for shift in (-2, -1, 1, 2):
            inner &= np.roll(covered, shift, axis=axis)
    diff = np.abs(gour.image.astype(np.float64) - phong.image).max(axis=2)
    return float(diff[inner].max()), len(r.faces), float(phong.image.max()), float(
        gour.image.max())


def lowpoly_sphere_world():
    from gouraud.io.mesh_file import load_mesh
    from tests.conftest import SCENES

    mesh, _ = load_mesh(f"{SCENES}/meshes/sphere_lowpoly.obj")
    return WorldMesh(mesh.positions, mesh.normals, mesh.faces,
                     np.zeros(len(mesh.positions), np.int32), np.zeros(len(mesh.faces), np.int32))


@pytest.mark.parametrize("shininess", [80.0, 400.0])
def test_error_is_bounded_over_whole_faces_on_a_lowpoly_sphere(shininess):
    world = lowpoly_sphere_world()
    camera = Camera((0.0, 0.0, 4.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 40.0, 0.5, 20.0)
    light = Light("directional", (-0.466, -0.483, -0.741))
    scene = spec_scene("<sphere>", shininess, camera, light)
    err, n_tri, _, _ = refined_against_phong(scene, world, rf.DEFAULT_REFINE_DEPTH)
    assert err <= RF_MAX_ERROR_IN_Q * scene.render.q, (err / scene.render.q, n_tri)
    assert n_tri < RF_TRIANGLE_FACTOR * len(world.faces) or n_tri <= RF_TINY_INPUT_TRIANGLES


def test_error_is_bounded_on_a_triangle_with_an_interior_peak():
    pos = np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]])
    nrm = unit(np.array([[-0.3, -0.2, 1.0], [0.3, -0.2, 1.0], [0.0, 0.35, 1.0]]))
    world = WorldMesh(pos, nrm, np.array([[0, 1, 2]], np.int32), np.zeros(3, np.int32),
                      np.zeros(1, np.int32))
    camera = Camera((0.0, 0.0, 50.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 3.0, 1.0, 100.0)
    scene = spec_scene("<peak>", 400.0, camera, Light("directional", (0.0, 0.0, -1.0)))
    err, n_tri, _, _ = refined_against_phong(scene, world, rf.DEFAULT_REFINE_DEPTH)
    assert err <= RF_MAX_ERROR_IN_Q * scene.render.q, (err / scene.render.q, n_tri)
    assert n_tri <= RF_TINY_INPUT_TRIANGLES


def test_flat_floor_under_a_point_light_shows_its_highlight():
    # Equal normals: the highlight comes only from H varying across the faces.
    pos = np.array([[-5.0, 0.0, -5.0], [5.0, 0.0, -5.0], [5.0, 0.0, 5.0], [-5.0, 0.0, 5.0]])
    world = WorldMesh(pos, np.tile([0.0, 1.0, 0.0], (4, 1)),
                      np.array([[0, 2, 1], [0, 3, 2]], np.int32), np.zeros(4, np.int32),
                      np.zeros(2, np.int32))
    camera = Camera((0.0, 3.0, 7.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 60.0, 0.5, 50.0)
    scene = spec_scene("<floor>", 100.0, camera, Light("point", (0.5, 1.5, 0.5)))
    _, n_tri, phong_peak, peak = refined_against_phong(scene, world, rf.DEFAULT_REFINE_DEPTH)
    assert phong_peak > 0.9
    assert peak >= RF_FLOOR_PEAK * phong_peak, (peak, phong_peak, n_tri)
    assert n_tri <= RF_FLOOR_TRIANGLES


def random_cones(rng, n):
    """(CONE_COLUMNS, n) cones for the range prefilter: axes anywhere, half-angles from a
    hair to past 90 degrees, balls from tiny to huge, some at the eye or around a light."""
    from gouraud.highlight.refine_bound import CONE_COLUMNS

    cones = np.zeros((CONE_COLUMNS, n))
    cones[0:3] = unit(rng.normal(size=(n, 3))).T
    alpha = rng.choice([1e-6, 0.01, 0.2, 0.8, 1.5, 2.0], n) * rng.uniform(0.5, 1.0, n)
    cones[3], cones[4] = np.cos(alpha), np.sin(alpha)
    cones[5:8] = rng.normal(size=(3, n)) * 3.0
    cones[8] = 10.0 ** rng.uniform(-6, 0.5, n)
    cones[9] = -1.0
    return cones


@settings(max_examples=120, deadline=None)
@given(seeds, st.integers(0, 4), st.booleans(), st.sampled_from([0.002, 0.02, 0.3]),
       st.sampled_from([1.0, 20.0, 400.0]))
def test_range_prefilter_matches_twin_and_keeps_every_candidate(seed, n_lights, two_sided, q,
                                                                shininess):
    # refine_bound.may_hold (the vectorised range test of the first pass) against its numpy
    # twin, and against cone_bound itself: a face it rules out must have cone_bound's mask 0,
    # or the refinement would skip a face that may hold a highlight.
    from gouraud.highlight import refine_bound as rb

    rng = np.random.default_rng(seed)
    n = 64
    cones = random_cones(rng, n)
    eye = rng.normal(size=3) * 4.0
    cones[5:8, 0] = eye  # the eye at a face's centre
    rows = []
    for j in range(n_lights):
        if rng.uniform() < 0.5:
            rows.append(("directional", rng.normal(size=3)))
        else:
            pos = cones[5:8, 1 + j] + rng.normal(size=3) * 1e-3  # a light inside a ball
            rows.append(("point", pos if rng.uniform() < 0.5 else rng.normal(size=3) * 5.0))
    lights = lights_of(rows) if rows else np.zeros((0, 7))
    materials = material(shininess, two_sided=two_sided)
    kind, vector, shin, two, scale, cthr = re_.lighting_arrays(materials, lights, q)
    may = np.zeros(n, np.bool_)
    rb.may_hold(cones, 0, n, 0, kind, vector, two, cthr, eye, may)
    # The kernel admits from PREFILTER_MARGIN below the threshold: the twin with the same
    # margin agrees except where rounding sits on the line; with no margin it admits less.
    twin = naive.range_may(cones, 0, kind, vector, two, cthr, eye, rb.PREFILTER_MARGIN)
    strict = naive.range_may(cones, 0, kind, vector, two, cthr, eye, 0.0)
    assert (may | ~strict).all()
    loose = naive.range_may(cones, 0, kind, vector, two, cthr, eye, 2 * rb.PREFILTER_MARGIN)
    assert (~may | loose).all()
    assert (may == twin).mean() > 0.95
    for i in np.flatnonzero(~may):
        mask, _, _ = rb.cone_bound(*cones[:, i], 0, kind, vector, shin, two, scale, cthr, eye)
        assert mask == 0, i
