"""Highlight classification and splitting (renderer/highlight/) against the dense-sampling
twins in tests/naive_highlight.py, its numerical hard cases, and mesh properties."""
import numba
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from gouraud import highlight as hl
from gouraud.geometry import edges as edge_table
from gouraud.highlight import common, paper, pieces as piece_kernels, refine
from gouraud.kernels.lighting import (LIGHT_KIND, LIGHT_POINT, LIGHT_VECTOR, MAT_SHININESS,
                                      make_lights, make_materials, unit3_rows)
from tests import naive_highlight as naive
from tests import naive_mesh
from tests.render_helpers import split_counts
from tests.tolerances import (FLOAT64_ATOL, HL_ADAPTIVE_MAX_ERROR, HL_AREA_ATOL, HL_AREA_RTOL,
                              HL_BARYCENTRIC_ATOL, HL_CORNER_GAP, HL_DECISION_BAND,
                              HL_DECISION_BAND_ABS, HL_DEGENERATE_AREA, HL_EDGE_SAMPLES,
                              HL_NEAR_VERTEX_T, HL_ON_SEGMENT_ATOL,
                              HL_PEAK_ROUNDING_ATOL, HL_SCALE_INVARIANCE_ATOL, HL_SPECULAR_ATOL,
                              LIGHTING_RTOL)

Z = np.array([0.0, 0.0, 1.0])
FAR_EYE = np.array([0.0, 0.0, 1e9])  # viewer along +z: V = z at every point of a small scene

# ---------------------------------------------------------------------------------------------
# Scene helpers
# ---------------------------------------------------------------------------------------------


def material(shininess=100.0, ks=1.0, two_sided=False, specular_color=(1.0, 1.0, 1.0)):
    return make_materials([dict(albedo=(1, 1, 1), ka=0.1, kd=0.5, ks=ks, shininess=shininess,
                                specular_color=specular_color, two_sided=two_sided)])


def sun(towards=Z, radiance=(1.0, 1.0, 1.0)):
    """One directional light shining from `towards` (so L = unit(towards))."""
    return make_lights([dict(kind="directional", vector=-naive.unit(towards),
                             radiance=radiance)])


def tilted(angle, azimuth):
    """Unit vector `angle` radians from +z towards azimuth `azimuth`."""
    return np.array([np.sin(angle) * np.cos(azimuth), np.sin(angle) * np.sin(azimuth),
                     np.cos(angle)])


def mesh(positions, normals, faces):
    positions = np.asarray(positions, np.float64)
    faces = np.asarray(faces, np.int32)
    return (positions, np.asarray(normals, np.float64), np.zeros(len(positions), np.int32),
            faces, np.zeros(len(faces), np.int32))


def run(mode, m, materials, lights, eye, q, max_depth=hl.DEFAULT_REFINE_DEPTH):
    """The split of shading mode `mode` ("paper", or "adaptive": the refinement)."""
    if mode == "paper":
        return hl.split_paper(*m, materials, lights, eye, q)
    return hl.split_refine(*m, materials, lights, eye, q, max_depth)


TRIANGLE = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.5, 0.0]])


def check_valid(result, m):
    """Structural checks every result must pass: dtypes, finiteness, input vertices first and
    unchanged, unit normals, indices in range, areas kept per parent, consistent stats."""
    positions, normals, vm, faces, fm = m
    n_v, n_f = len(positions), len(faces)
    assert result.positions.dtype == np.float64 and result.normals.dtype == np.float64
    assert result.vertex_material.dtype == np.int32 and result.faces.dtype == np.int32
    assert result.face_parent.dtype == np.int32 and result.face_class.dtype == np.int8
    assert result.face_depth.dtype == np.int8
    assert np.isfinite(result.positions).all() and np.isfinite(result.normals).all()
    assert np.array_equal(result.positions[:n_v], positions)
    new_normals = result.normals[n_v:]
    assert np.allclose(np.linalg.norm(new_normals, axis=1), 1.0, atol=FLOAT64_ATOL)
    assert result.faces.min(initial=0) >= 0
    assert result.faces.max(initial=-1) < len(result.positions)
    assert np.array_equal(np.unique(result.face_parent), np.arange(n_f))
    assert np.all(np.diff(result.face_parent) >= 0)  # pieces stay in their parent's order
    parent_area = naive.triangle_areas(positions, faces)
    piece_area = np.bincount(result.face_parent,
                             naive.triangle_areas(result.positions, result.faces), n_f)
    scale = max(1.0, np.abs(positions).max()) ** 2
    assert np.allclose(piece_area, parent_area, rtol=HL_AREA_RTOL, atol=HL_AREA_ATOL * scale)
    pieces = np.bincount(result.face_parent, minlength=n_f)
    assert (pieces[result.face_parent][result.face_class == 0] == 1).all()
    assert ((result.face_depth == 0) == (result.face_class == 0)).all()
    assert result.stats["triangles_out"] == len(result.faces)
    assert result.stats["vertices_added"] == len(result.positions) - n_v
    first = np.zeros(n_f, np.int8)
    first[result.face_parent] = result.face_class
    for k in (2, 3, 4):
        assert result.stats[f"split_{k}"] == np.count_nonzero(first == k)
    assert result.stats["interior"] == np.count_nonzero(first == 5)
    assert result.face_depth.max(initial=0) == result.stats["depth_reached"]


def check_coverage(result, m, rng, samples=200):
    """Random points of every parent lie in exactly one of its pieces."""
    positions, _, _, faces, _ = m
    for f in range(len(faces)):
        p3 = positions[faces[f]]
        area = naive.triangle_areas(p3, np.array([[0, 1, 2]]))[0]
        if area <= HL_DEGENERATE_AREA * np.abs(p3).max() ** 2:
            continue
        loose, strict = naive.coverage_counts(result, p3, f, samples, rng, HL_BARYCENTRIC_ATOL)
        assert (loose >= 1).all(), "a point of the parent is in no piece"
        assert (strict <= 1).all(), "a point of the parent is inside two pieces"


def boundary_segments(positions, faces):
    counts = naive.edge_use_counts(faces)
    return [(positions[a], positions[b]) for (a, b), n in counts.items() if n == 1]


def on_segment(x, a, b, tol):
    d = b - a
    t = np.clip((x - a) @ d / max(d @ d, 1e-300), 0.0, 1.0)
    return np.linalg.norm(a + t * d - x) <= tol * max(1.0, np.linalg.norm(d))


def t_junctions(result, m):
    """Output edges that are neither shared by exactly 2 faces nor on the input's boundary."""
    positions, _, _, faces, _ = m
    boundary = boundary_segments(positions, faces)
    bad = []
    for (a, b), n in naive.edge_use_counts(result.faces).items():
        if n == 2:
            continue
        pa, pb = result.positions[a], result.positions[b]
        if n == 1 and any(on_segment(pa, s0, s1, HL_ON_SEGMENT_ATOL)
                          and on_segment(pb, s0, s1, HL_ON_SEGMENT_ATOL)
                          for s0, s1 in boundary):
            continue
        bad.append((a, b, n))
    return bad


# ---------------------------------------------------------------------------------------------
# Hypothesis strategies
# ---------------------------------------------------------------------------------------------

seeds = st.integers(0, 2**32 - 1)


def random_unit(rng):
    return naive.unit(rng.normal(size=3))


def random_edge_normals(rng, kind):
    """Edge normal pairs (and H) covering generic, close, symmetric and near-antiparallel."""
    h = random_unit(rng)
    if kind == "generic":
        return random_unit(rng), random_unit(rng), h
    if kind == "close":
        a = random_unit(rng)
        b = naive.unit(a + 10.0 ** rng.uniform(-8, -2) * rng.normal(size=3))
        return a, b, h
    if kind == "symmetric":  # N_A.H == N_B.H, peak between them
        axis = naive.unit(np.cross(h, rng.normal(size=3)))
        angle = rng.uniform(1e-4, 1.4)
        return (naive.unit(np.cos(angle) * h + np.sin(angle) * axis),
                naive.unit(np.cos(angle) * h - np.sin(angle) * axis), h)
    a = random_unit(rng)  # near-antiparallel, 153 to 169 degrees apart
    across = naive.unit(np.cross(a, rng.normal(size=3)))
    b = naive.unit(-a + rng.uniform(0.2, 0.5) * across)
    return a, b, h


def random_mesh(rng, n_faces, scale=1.0):
    """Random soup of triangles around the origin with smooth-ish random vertex normals, some
    faces sharing edges (a strip), so both isolated and shared edges occur."""
    n_v = n_faces + 2
    positions = rng.normal(size=(n_v, 3)) * scale
    base = random_unit(rng)
    normals = naive.unit(base + rng.uniform(0.05, 1.5) * rng.normal(size=(n_v, 3)))
    faces = np.array([[i, i + 1, i + 2] if i % 2 == 0 else [i + 1, i, i + 2]
                      for i in range(n_faces)], np.int32)
    return mesh(positions, normals, faces)


# ---------------------------------------------------------------------------------------------
# Kernels against their twins
# ---------------------------------------------------------------------------------------------


def edge_scene(rng, n_lights, two_sided):
    shininess = float(rng.choice([1.0, 10.0, 100.0, 1000.0, 1e4]))
    mats = make_materials([dict(albedo=(1, 1, 1), ka=0.1, kd=0.5, ks=rng.uniform(0.2, 1.0),
                                shininess=shininess, specular_color=rng.uniform(0.2, 1, 3),
                                two_sided=two_sided)] * 2)
    rows = []
    for j in range(n_lights):
        if rng.uniform() < 0.5:
            rows.append(dict(kind="directional", vector=random_unit(rng),
                             radiance=rng.uniform(0, 1.5, 3)))
        else:
            rows.append(dict(kind="point", vector=rng.normal(size=3) * 3,
                             radiance=rng.uniform(0, 1.5, 3)))
    return mats, make_lights(rows), rng.normal(size=3) * 4


@settings(max_examples=100, deadline=None)
@given(seeds, st.integers(1, 3), st.booleans(), st.sampled_from([0.0, 0.01, 0.05, 0.2]))
def test_paper_classify_kernel_matches_twin(seed, n_lights, two_sided, q):
    rng = np.random.default_rng(seed)
    mats, lights, eye = edge_scene(rng, n_lights, two_sided)
    positions = rng.normal(size=(3, 3))
    base = random_unit(rng)
    normals = naive.unit(base + rng.uniform(0.05, 1.0) * rng.normal(size=(3, 3)))
    faces = np.array([[0, 1, 2]], np.int32)
    split_t = np.empty((1, 3))
    paper._paper_classify(faces, positions, normals, np.zeros(1, np.int32), mats, lights, eye, q,
                          split_t)
    twin_t, twin_value = naive.paper_face(positions, normals, 0, mats, lights, eye, q,
                                          HL_EDGE_SAMPLES)
    band = max(HL_DECISION_BAND * q, HL_DECISION_BAND_ABS)
    for k in range(3):
        na, nb = normals[k], normals[(k + 1) % 3]
        t = split_t[0, k]
        if abs(twin_value[k] - q) <= band or min(twin_t[k], 1 - twin_t[k]) < HL_NEAR_VERTEX_T:
            continue  # at the threshold or at a vertex: either answer is right
        assert (t > 0) == (twin_t[k] > 0), f"edge {k}: kernel t {t}, twin t {twin_t[k]}"
        if t > 0 and n_lights == 1 and not two_sided:
            # One light, one side: formula (7) is the exact stationary point, never below the
            # sampled maximum. (With several, a near tie may pick another light's peak.)
            h = naive.halfway(lights, 0, positions.mean(axis=0), eye)[0]
            f_t, f_s = naive.edge_f(na, nb, h, [t, twin_t[k]])
            assert f_t >= f_s - HL_PEAK_ROUNDING_ATOL


def test_specular_helper_matches_twin():
    rng = np.random.default_rng(7)
    for shininess in (0.0, 1.0, 37.5, 1e4):
        for _ in range(50):
            n, h, l = random_unit(rng), random_unit(rng), random_unit(rng)
            got = common.specular(0.7, shininess, *n, *h, *l)
            want = naive.specular(0.7, shininess, n, h, l)
            assert np.isclose(got, want, rtol=LIGHTING_RTOL, atol=HL_SPECULAR_ATOL)


# ---------------------------------------------------------------------------------------------
# Mesh properties
# ---------------------------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(seeds, st.sampled_from(["paper", "adaptive"]), st.integers(1, 6),
       st.sampled_from([0.0, 0.01, 0.1]), st.sampled_from([10.0, 300.0, 1e4]),
       st.sampled_from([1e-6, 1.0, 1e6]))
def test_split_keeps_area_and_covers_parent_once(seed, mode, n_faces, q, shininess, scale):
    rng = np.random.default_rng(seed)
    m = random_mesh(rng, n_faces, scale)
    mats = material(shininess, two_sided=bool(rng.integers(2)))
    lights = make_lights([dict(kind="directional", vector=random_unit(rng), radiance=(1, 1, 1)),
                          dict(kind="point", vector=rng.normal(size=3) * 3 * scale,
                               radiance=(0.5, 0.5, 0.5))])
    eye = rng.normal(size=3) * 4 * scale
    result = run(mode, m, mats, lights, eye, q, max_depth=3)
    check_valid(result, m)
    check_coverage(result, m, rng, samples=100)
    if mode == "adaptive":
        assert result.stats["depth_reached"] <= 3
        assert t_junctions(result, m) == []


@settings(max_examples=60, deadline=None)
@given(seeds, st.permutations([0, 1, 2]), st.permutations([0, 1, 3]), st.integers(1, 4))
def test_shared_edge_split_identically_from_both_sides(seed, order_a, order_b, depth):
    """Two triangles share edge 0-1; each lists its vertices in its own order (winding may
    differ too); the output has no T-junction at any depth."""
    rng = np.random.default_rng(seed)
    positions = np.array([[-1.0, 0, 0], [1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0]])
    positions += 0.2 * rng.normal(size=(4, 3))
    # Normals spread around z so the highlight (H = z) falls on and near the shared edge.
    normals = np.stack([tilted(rng.uniform(0.1, 0.5), rng.uniform(0, 2 * np.pi))
                        for _ in range(4)])
    normals[:2] = np.stack([tilted(0.3, np.pi + rng.uniform(-0.3, 0.3)),
                            tilted(0.3, rng.uniform(-0.3, 0.3))])
    ids_a = list(order_a)
    ids_b = list(order_b)
    m = mesh(positions, normals, [ids_a, ids_b])
    result = run("adaptive", m, material(500.0), sun(Z), FAR_EYE, 0.01, max_depth=depth)
    check_valid(result, m)
    assert result.stats["triangles_out"] > 2, "the scene is meant to split the shared edge"
    assert t_junctions(result, m) == []


def test_paper_mode_can_crack_where_adaptive_does_not():
    """METHOD.md shortfall 3: with a per-triangle H, one neighbour splits the shared edge and the
    other does not. The T-junction check above must see that (it can fail)."""
    # Normals of the shared edge 0-1 symmetric about x = 0. Face 0's centroid is off x = 0, so
    # with a near viewer its H leans in x and test (1) fails on 0-1; face 1's centroid is on
    # x = 0, its H has no x part, the two cosines are equal, and it leaves 0-1 whole.
    positions = np.array([[-1.0, 0, 0], [1.0, 0, 0], [0.6, 1.0, 0], [0, -1.0, 0]])
    normals = np.stack([tilted(0.3, np.pi), tilted(0.3, 0.0), Z, Z])
    lights = sun(Z)
    eye = np.array([0.0, 0.0, 3.0])
    m = mesh(positions, normals, [[0, 1, 2], [1, 0, 3]])
    mats = material(200.0)
    paper = run("paper", m, mats, lights, eye, 0.01)
    check_valid(paper, m)
    on_shared_edge = [v for v in range(4, len(paper.positions))
                      if abs(paper.positions[v, 1]) < FLOAT64_ATOL]
    assert len(on_shared_edge) == 1  # only face 0 put a vertex on edge 0-1
    assert t_junctions(paper, m) != []
    adaptive = run("adaptive", m, mats, lights, eye, 0.01)
    assert adaptive.stats["vertices_added"] > 0
    assert t_junctions(adaptive, m) == []


def test_same_output_for_any_thread_count():
    positions, faces = naive.icosphere(2)
    m = mesh(positions, positions, faces)
    lights = make_lights([dict(kind="directional", vector=(-0.3, -0.5, -1.0), radiance=(1, 1, 1)),
                          dict(kind="point", vector=(3.0, -2.0, 2.5), radiance=(0.7, 0.7, 0.7))])
    eye = np.array([0.2, 0.1, 4.0])
    before = numba.get_num_threads()
    try:
        results = {}
        for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(threads)
            results[threads] = (run("paper", m, material(200.0), lights, eye, 0.01),
                                run("adaptive", m, material(200.0), lights, eye, 0.01))
    finally:
        numba.set_num_threads(before)
    one, two = results.values()
    assert one[1].stats["depth_reached"] >= 2
    for a, b in zip(one, two):
        for name in ("positions", "normals", "vertex_material", "faces", "face_parent",
                     "face_class", "face_depth"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name
        assert split_counts(a.stats) == split_counts(b.stats)


@settings(max_examples=30, deadline=None)
@given(seeds, st.integers(0, 8), st.sampled_from([1.0, 1e3, 1e6]))
def test_recursion_terminates_within_max_depth(seed, max_depth, shininess):
    """q = 0 splits wherever Gouraud errs at all; only max_depth and T_EPS stop it."""
    rng = np.random.default_rng(seed)
    m = random_mesh(rng, 3)
    result = run("adaptive", m, material(shininess), sun(random_unit(rng)),
                 rng.normal(size=3) * 4, 0.0, max_depth=max_depth)
    assert result.stats["depth_reached"] <= max_depth
    assert result.stats["triangles_out"] <= 3 * 4 ** max_depth
    check_valid(result, m)


def test_face_parent_class_depth_track_the_original_face():
    positions, faces = naive.icosphere(1)
    m = mesh(positions, positions, faces)
    result = run("adaptive", m, material(300.0), sun(np.array([0.2, 0.3, 1.0])), FAR_EYE, 0.01)
    check_valid(result, m)
    assert result.stats["depth_reached"] >= 2
    deeper = result.face_depth >= 2
    assert deeper.any()
    # A piece made at depth >= 2 keeps its original face's first-level class (never 0).
    assert (result.face_class[deeper] > 0).all()
    # Every piece lies inside its original face (its centroid has non-negative barycentrics).
    centroids = result.positions[result.faces].mean(axis=1)
    for f in range(len(result.faces)):
        b = naive.barycentric_in(positions[faces[result.face_parent[f]]], centroids[f:f + 1])
        assert (b >= -HL_BARYCENTRIC_ATOL).all()


def test_adaptive_meets_quality_bar_against_phong():
    """Approximation against the exact answer: specular |Gouraud - Phong| after splitting."""
    positions, faces = naive.icosphere(2)
    m = mesh(positions, positions, faces)
    mats = material(200.0)
    lights = make_lights([dict(kind="directional", vector=-naive.unit(np.array([0.3, 0.5, 1.0])),
                               radiance=(1, 1, 1)),
                          dict(kind="point", vector=(3.0, -2.0, 2.5), radiance=(0.7, 0.7, 0.7))])
    eye = np.array([0.2, 0.1, 4.0])
    rng = np.random.default_rng(3)
    errors = {}
    for mode, depth in (("none", 0), ("paper", 1), ("adaptive", hl.DEFAULT_REFINE_DEPTH)):
        result = run("adaptive" if mode == "none" else mode, m, mats, lights, eye, 0.01, depth)
        errors[mode] = naive.gouraud_specular_error(result, positions, positions, faces, 0, mats,
                                                    lights, eye, 48, rng)[0]
    assert errors["none"] > 3 * HL_ADAPTIVE_MAX_ERROR  # the scene does have a lost highlight
    assert errors["paper"] > HL_ADAPTIVE_MAX_ERROR
    assert errors["adaptive"] <= HL_ADAPTIVE_MAX_ERROR


# ---------------------------------------------------------------------------------------------
# The paper's blind spots, seen by adaptive
# ---------------------------------------------------------------------------------------------


def test_symmetric_edge_peak_missed_by_paper_found_by_adaptive():
    """N_A.H == N_B.H with the peak between them, high shininess: test (1) sees no difference."""
    normals = [tilted(0.3, np.pi), tilted(0.3, 0.0), tilted(0.3, np.pi / 2)]
    m = mesh(TRIANGLE, normals, [[0, 1, 2]])
    mats = material(1000.0)
    paper = run("paper", m, mats, sun(Z), FAR_EYE, 0.01)
    assert paper.stats["triangles_out"] == 1
    adaptive = run("adaptive", m, mats, sun(Z), FAR_EYE, 0.01)
    check_valid(adaptive, m)
    assert adaptive.stats["triangles_out"] > 1
    # A vertex at the midpoint of edge 0-1, where the peak is, with Phong's normal there (z).
    at_mid = np.flatnonzero(np.all(np.abs(adaptive.positions) <= FLOAT64_ATOL, axis=1))
    assert len(at_mid) == 1 and at_mid[0] >= 3
    assert np.allclose(adaptive.normals[at_mid[0]], Z, atol=FLOAT64_ATOL)


def test_interior_peak_missed_by_paper_found_by_adaptive():
    """H inside the cone of the three normals, every vertex dark: no edge is crossed."""
    normals = [tilted(0.3, np.pi + 0.5), tilted(0.3, -0.5), tilted(0.3, np.pi / 2)]
    m = mesh(TRIANGLE, normals, [[0, 1, 2]])
    mats = material(1000.0)
    assert all(naive.specular(1.0, 1000.0, np.array(n), Z, Z) < 1e-10 for n in normals)
    paper = run("paper", m, mats, sun(Z), FAR_EYE, 0.01)
    assert paper.stats["triangles_out"] == 1
    adaptive = run("adaptive", m, mats, sun(Z), FAR_EYE, 0.01)
    check_valid(adaptive, m)
    # The refinement splits the whole face (all three edges) and keeps refining where the
    # peak is (its error there: tests/test_refine.py's interior-peak case).
    assert adaptive.stats["split_4"] == 1 and adaptive.stats["depth_reached"] > 1
    one_level = run("adaptive", m, mats, sun(Z), FAR_EYE, 0.01, max_depth=1)
    assert one_level.stats["triangles_out"] == 4


# ---------------------------------------------------------------------------------------------
# Numerical hard cases
# ---------------------------------------------------------------------------------------------


def flat(n):
    return [n, n, n]


HARD_CASES = {
    # name: (normals of TRIANGLE, shininess, q, paper splits?, adaptive splits?); the light and
    # the viewer are along +z, so H = z; None: either answer is right, only validity is checked.
    "equal_normals": (flat(Z), 1e4, 0.0, False, False),
    # (q = 0: the refinement splits wherever the error is not exactly 0, and the viewer 1e9 away
    # still turns H by ~1e-9 across the face.)
    "equal_tilted_normals": (flat(tilted(0.2, 1.0)), 100.0, 0.0, False, None),
    "normals_1e-8_apart": ([tilted(0.5e-8, np.pi), tilted(0.5e-8, 0.0), Z], 1e6, 0.01, False,
                           False),
    "antiparallel": ([Z, -Z, tilted(0.1, 1.0)], 100.0, 0.01, None, None),
    "cos_sum_to_zero": ([tilted(1.2, 0.0), tilted(np.pi - 1.2, np.pi / 2), Z], 10.0, 0.01,
                        None, None),
    "cos_sum_negative": ([tilted(1.3, 0.0), tilted(np.pi - 1.2, np.pi / 2), Z], 10.0, 0.01,
                         None, None),
    # The peak is vertex 0: paper sees t = 0; adaptive still splits Gouraud's overshoot next
    # to it (never at the vertex: checked below).
    "peak_at_vertex": ([Z, tilted(0.4, 0.0), tilted(0.4, 2.0)], 1000.0, 0.01, False, True),
    "t_outside": ([tilted(0.2, 0.0), tilted(0.5, 0.0), tilted(0.4, 0.3)], 1000.0, 0.01, False,
                  False),
    "dots_round_above_1": (flat(Z * (1 + 4e-16)), 1e6, 0.0, False, False),
    "h_perpendicular": ([tilted(np.pi / 2 - 1e-9, a) for a in (0.0, 0.5, 1.0)], 100.0, 0.0,
                        False, False),
    "facing_away_from_light": ([tilted(2.0, a) for a in (0.0, 0.3, 0.6)], 10.0, 0.0, False,
                               False),
    # n = 0: S is constant, Gouraud is exact; the paper still splits (its threshold is on the
    # peak's value, METHOD.md shortfall 4).
    "shininess_0": ([tilted(0.3, a) for a in (0.0, 2.0, 4.0)], 0.0, 0.0, True, False),
    "shininess_1": ([tilted(0.3, a) for a in (0.0, 2.0, 4.0)], 1.0, 0.01, None, None),
    "shininess_1e4": ([tilted(0.3, np.pi), tilted(0.3, 0.0), Z], 1e4, 0.01, False, True),
    "shininess_1e6": ([tilted(0.3, np.pi), tilted(0.3, 0.0), tilted(0.3, 2.0)], 1e6, 0.01, False,
                      True),
    "q_1": ([tilted(0.3, np.pi), tilted(0.3, 0.0), tilted(0.3, 2.0)], 1000.0, 1.0, False, False),
    "q_above_1": ([tilted(0.3, np.pi), tilted(0.3, 0.0), tilted(0.3, 2.0)], 1000.0, 5.0, False,
                  False),
}


@pytest.mark.parametrize("mode", ["paper", "adaptive"])
@pytest.mark.parametrize("name", sorted(HARD_CASES))
def test_hard_case(name, mode):
    normals, shininess, q, paper_splits, adaptive_splits = HARD_CASES[name]
    m = mesh(TRIANGLE, normals, [[0, 1, 2]])
    result = run(mode, m, material(shininess), sun(Z), FAR_EYE, q)
    check_valid(result, m)
    check_coverage(result, m, np.random.default_rng(1))
    expected = paper_splits if mode == "paper" else adaptive_splits
    if expected is not None:
        assert (result.stats["triangles_out"] > 1) == expected
    if mode == "adaptive":
        # No split point at (or a hair from) a corner: T_EPS keeps them apart.
        new = result.positions[3:]
        gaps = np.linalg.norm(new[:, None, :] - TRIANGLE[None, :, :], axis=2)
        assert gaps.min(initial=1.0) > HL_CORNER_GAP


def test_zero_area_and_duplicate_vertices():
    positions = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0],        # collinear
                          [0, 1, 0], [0, 1, 0], [1, 1, 0],          # 3 and 4 coincide
                          [5, 5, 0]])
    normals = np.stack([tilted(0.3, np.pi), tilted(0.3, 0.0), tilted(0.3, 0.0),
                        tilted(0.3, np.pi), tilted(0.3, 0.0), tilted(0.3, 2.0), Z])
    faces = [[0, 1, 2],      # zero area, collinear
             [3, 4, 5],      # zero-length edge 3-4
             [6, 6, 6],      # one vertex three times
             [0, 6, 0],      # a repeated vertex
             [3, 5, 4]]
    m = mesh(positions, normals, faces)
    for mode in ("paper", "adaptive"):
        result = run(mode, m, material(1000.0), sun(Z), FAR_EYE, 0.0)
        check_valid(result, m)


@pytest.mark.parametrize("scale", [1e-6, 1e6])
def test_scene_scale_does_not_change_decisions(scale):
    positions, faces = naive.icosphere(1)
    lights = make_lights([dict(kind="directional", vector=(-0.3, -0.5, -1.0), radiance=(1, 1, 1)),
                          dict(kind="point", vector=(3.0, -2.0, 2.5), radiance=(0.7, 0.7, 0.7))])
    scaled = lights.copy()
    scaled[lights[:, LIGHT_KIND] == LIGHT_POINT, LIGHT_VECTOR:LIGHT_VECTOR + 3] *= scale
    eye = np.array([0.2, 0.1, 4.0])
    for mode in ("paper", "adaptive"):
        ref = run(mode, mesh(positions, positions, faces), material(300.0), lights, eye, 0.01)
        m = mesh(positions * scale, positions, faces)
        got = run(mode, m, material(300.0), scaled, eye * scale, 0.01)
        check_valid(got, m)
        assert ref.stats["triangles_out"] > len(faces)
        assert np.array_equal(got.faces, ref.faces)
        assert np.allclose(got.positions / scale, ref.positions, rtol=0,
                           atol=HL_SCALE_INVARIANCE_ATOL)


def test_float32_and_float64_inputs_agree_and_compile_once():
    positions, faces = naive.icosphere(1)
    p32, n32 = positions.astype(np.float32), positions.astype(np.float32)
    n32 = (n32 / np.linalg.norm(n32, axis=1, keepdims=True)).astype(np.float32)
    m64 = (p32.astype(np.float64), n32.astype(np.float64), np.zeros(len(p32), np.int64),
           faces.astype(np.int64), np.zeros(len(faces), np.int64))
    m32 = (p32, n32, np.zeros(len(p32), np.int16), faces, np.zeros(len(faces), np.int32))
    lights32 = sun(np.array([0.2, 0.3, 1.0])).astype(np.float32)
    lights = lights32.astype(np.float64)
    for mode in ("paper", "adaptive"):
        a = run(mode, m64, material(300.0), lights, FAR_EYE, 0.01)
        b = run(mode, m32, material(300.0), lights32, FAR_EYE.astype(np.float32), 0.01)
        assert a.stats["triangles_out"] > len(faces)
        for name in ("positions", "normals", "faces", "face_parent", "face_class", "face_depth"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name
    # At most one signature each (a kernel only some inputs reach may not have run at all).
    for kernel in (paper._paper_classify, paper._paper_vertices, piece_kernels.fill_pieces,
                   unit3_rows, edge_table.unique_edges, edge_table._edge_table,
                   refine._refine, refine._first_serial, refine._face_cones):
        assert len(kernel.signatures) <= 1, kernel


def test_refine_kernels_compile_as_a_split_calls_them():
    """A cold adaptive start's child compiles the refinement on empty tables made by hand
    (compile_refine_kernels): with other dtypes than a real split's, the parent would compile
    every kernel again."""
    from gouraud.highlight.warmup import compile_refine_kernels
    from gouraud.warmup import WARM_UP_GRID, grid_world

    compile_refine_kernels()
    hl.warm_up_splits("adaptive", grid=grid_world(WARM_UP_GRID))  # (the parallel first pass)
    for kernel in (refine._first_serial, refine._first_requests, refine._refine):
        assert len(kernel.signatures) == 1, kernel


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2**31 - 1), st.booleans(), st.booleans(),
       st.lists(st.sampled_from(["face", "vertex_material", "face_material", "position",
                                 "normal", "eye", "shininess_nan", "shininess_negative"]),
                max_size=3))
def test_input_problem_matches_twin(seed, check_mesh, check_materials, faults):
    rng = np.random.default_rng(seed)
    n_v, n_f, n_m = int(rng.integers(0, 6)), int(rng.integers(0, 6)), int(rng.integers(1, 4))
    positions = rng.normal(size=(n_v, 3))
    normals = rng.normal(size=(n_v, 3))
    vertex_material = rng.integers(0, n_m, n_v).astype(np.int32)
    faces = rng.integers(0, max(n_v, 1), (n_f, 3)).astype(np.int32)
    face_material = rng.integers(0, n_m, n_f).astype(np.int32)
    materials = np.concatenate([material(float(rng.uniform(0, 500))) for _ in range(n_m)])
    eye = rng.normal(size=3)
    for fault in faults:  # each at a random place, several at once: the first code must win
        if fault == "face" and n_f:
            faces[rng.integers(n_f), rng.integers(3)] = rng.choice([-1, n_v, n_v + 7])
        elif fault == "vertex_material" and n_v:
            vertex_material[rng.integers(n_v)] = rng.choice([-1, n_m])
        elif fault == "face_material" and n_f:
            face_material[rng.integers(n_f)] = rng.choice([-1, n_m])
        elif fault == "position" and n_v:
            positions[rng.integers(n_v), rng.integers(3)] = rng.choice([np.nan, np.inf, -np.inf])
        elif fault == "normal" and n_v:
            normals[rng.integers(n_v), rng.integers(3)] = rng.choice([np.nan, np.inf])
        elif fault == "eye":
            eye[rng.integers(3)] = np.nan
        elif fault == "shininess_nan":
            materials[rng.integers(n_m), MAT_SHININESS] = np.nan
        elif fault == "shininess_negative":
            materials[rng.integers(n_m), MAT_SHININESS] = -1.0
    args = (positions, normals, vertex_material, faces, face_material, materials, eye,
            check_mesh, check_materials)
    assert common.input_problem(*args) == naive.input_problem(*args)


def test_bad_inputs_raise_clear_errors():
    m = mesh(TRIANGLE, flat(Z), [[0, 1, 2]])
    with pytest.raises(ValueError, match="q"):
        hl.split_refine(*m, material(), sun(), FAR_EYE, -1.0)
    with pytest.raises(ValueError, match="out of range"):
        hl.split_paper(*m[:3], np.array([[0, 1, 3]]), m[4], material(), sun(), FAR_EYE, 0.1)
    bad = (m[0], np.full((3, 3), np.nan)) + m[2:]
    with pytest.raises(ValueError, match="finite"):
        hl.split_refine(*bad, material(), sun(), FAR_EYE, 0.1)
    with pytest.raises(ValueError, match="max_depth"):
        hl.split_refine(*m, material(), sun(), FAR_EYE, 0.1, -1)


def test_no_specular_never_splits():
    normals = [tilted(0.3, np.pi), tilted(0.3, 0.0), tilted(0.3, np.pi / 2)]
    m = mesh(TRIANGLE, normals, [[0, 1, 2]])
    for mats, lights in ((material(1000.0, ks=0.0), sun(Z)),
                         (material(1000.0), sun(Z, radiance=(0.0, 0.0, 0.0))),
                         (material(1000.0, specular_color=(0, 0, 0)), sun(Z)),
                         (material(1000.0), make_lights([]))):
        for mode in ("paper", "adaptive"):
            assert run(mode, m, mats, lights, FAR_EYE, 0.0).stats["triangles_out"] == 1


# ---------------------------------------------------------------------------------------------
# The fast path (filters, first-pass compaction, edge table) against whole-mesh passes
# ---------------------------------------------------------------------------------------------


RESULT_ARRAYS = ("positions", "normals", "vertex_material", "faces", "face_parent", "face_class",
                 "face_depth")


def assert_identical(got, want):
    for name in RESULT_ARRAYS:
        a, b = getattr(got, name), getattr(want, name)
        assert a.dtype == b.dtype and a.shape == b.shape, name
        assert np.array_equal(a, b), name
    assert split_counts(got.stats) == split_counts(want.stats)


def highlight_scene(rng, n_materials=2):
    """Materials and lights that exercise every branch the filters bound: two-sided or not,
    shininess from below 1 (no error bound) through [1, 2) (curvature bound) to 1e4, point and
    directional lights, one material with no specular at all."""
    rows = [dict(albedo=(1, 1, 1), ka=0.1, kd=0.5, ks=float(rng.uniform(0.2, 1.0)),
                 shininess=float(rng.choice([0.5, 1.0, 1.5, 8.0, 64.0, 300.0, 1e4])),
                 specular_color=tuple(rng.uniform(0.3, 1.0, 3)),
                 two_sided=bool(rng.uniform() < 0.4)) for _ in range(n_materials - 1)]
    rows.append(dict(albedo=(1, 1, 1), ka=0.1, kd=0.5, ks=0.0, shininess=50.0,
                     specular_color=(1, 1, 1), two_sided=False))
    lights = []
    for _ in range(int(rng.integers(1, 3))):
        if rng.uniform() < 0.5:
            lights.append(dict(kind="directional", vector=random_unit(rng),
                               radiance=rng.uniform(0.3, 1.5, 3)))
        else:
            lights.append(dict(kind="point", vector=rng.normal(size=3) * 3,
                               radiance=rng.uniform(0.3, 1.5, 3)))
    return make_materials(rows), make_lights(lights)


def smooth_patch(rng, n_side, spread, towards, size=1.0):
    """A grid of 2 (n_side - 1)^2 triangles with normals within ~spread radians of `towards`:
    a smooth surface near a highlight, where the bounds are tightest."""
    u, v = np.meshgrid(np.linspace(0, size, n_side), np.linspace(0, size, n_side))
    positions = np.stack([u.ravel(), v.ravel(), 0.05 * size * rng.normal(size=u.size)], axis=1)
    normals = naive.unit(towards + spread * rng.normal(size=(u.size, 3)))
    i = np.arange(n_side * n_side).reshape(n_side, n_side)
    a, b, c, d = i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, :-1].ravel(), i[1:, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)]).astype(np.int32)
    return positions, normals, faces


@settings(max_examples=60, deadline=None)
@given(seeds, st.integers(1, 200), st.sampled_from([3, 50, 10_000]))
def test_mesh_edges_matches_numpy_unique(seed, n_faces, spread):
    """Dense and sparse (renumbered) index ranges, repeated vertices within a face."""
    rng = np.random.default_rng(seed)
    n_v = int(rng.integers(1, spread + 2))
    faces = rng.integers(0, n_v, size=(n_faces, 3)).astype(np.int32)
    got = hl.mesh_edges(faces, n_v)
    for g, w in zip(got, naive_mesh.edges(faces, n_v)):
        assert g.dtype == np.int32 and np.array_equal(g, w)


def test_mesh_edges_of_no_faces_and_bad_indices():
    lo, hi, fe = hl.mesh_edges(np.zeros((0, 3), np.int32), 0)
    assert lo.shape == hi.shape == (0,) and fe.shape == (0, 3)
    with pytest.raises(ValueError, match="out of range"):
        hl.mesh_edges(np.array([[0, 1, 3]]), 3)
