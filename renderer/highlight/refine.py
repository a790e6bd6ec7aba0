"""Conforming highlight refinement: split faces until Gouraud's specular error over each is <= q.

Method (issue 12, replacing an earlier per-edge split that sampled each edge densely):
- A face whose estimated error anywhere over it exceeds q (refine_error.face_error) requests all
  three of its edges; an edge splits if any face beside it requests it, so both sides always
  agree and no T-junction forms. A face then becomes 2, 3 or 4 pieces by how many of its
  edges split (two: the quadrilateral is cut along its shorter diagonal). Up to max_depth
  passes, each deciding on the previous pass's pieces only (a face left whole sees the same
  data next pass, so its answer would not change); a request may still split an older
  neighbour, whose pieces then join the next pass.
- A face small against its highlight gets a quadratic model when it is estimated
  (refine_error: Gouraud's error bump from its edge midpoints); its pieces, at any depth, are
  decided from that model with no new samples, so such a face's depth is in effect decided
  in one go. A face whose bound is <= q is quiet, and so are its pieces (refine_error
  MODEL_QUIET): they never request a split. A piece of any other face is estimated afresh.
- Edges are geometric: keyed by welded position ids (refine_tables), so both sides of a crease
  (equal positions, different normals) decide together. The new vertex sits at the edge's
  midpoint, computed from the same position values on both sides (the same bits); each
  distinct pair of endpoint vertices gets its own vertex there, with Phong normal
  (nt_a + nt_b) / 2 (refine_error's convention), shading normal unit(nt).
- Triangle budget: before a pass runs, its triangle count is known; a pass that would exceed
  budget_triangles(F) is not run and stats["split_capped"] is set (cap_warning words it).
- Deterministic for any thread count: the per-face decisions run in parallel on large passes,
  each writing its own flag; everything else is serial, in face order.
"""
import time

import numpy as np
import numba
from numba import prange

from ..jit import cycles, njit, njit_inline, njit_no_nrt, njit_parallel
from ..kernels.lighting import unit3
from .refine_bound import (CONE_AXIS, CONE_CENTRE, CONE_COLUMNS, CONE_COS, CONE_CURVE,
                           CONE_RADIUS, CONE_SIN, MASK_LIGHTS, cone_bound, face_cone,
                           may_hold)
from .refine_error import (MODEL_NONE, MODEL_QUADRATIC, MODEL_QUIET, estimate_over, estimate_work,
                           face_over, lighting_arrays, model_width, own_corners,
                           piece_corners, piece_model_error)
from ..geometry.edges import edge_faces, mesh_edges
from ..types import SplitResult
from .common import coerce_inputs, unit_copy

# Passes by default. Each pass halves the pieces where the error is above q, and Gouraud's
# error on a piece falls about 4x per halving; 6 passes bring the accuracy cases
# (specular-only low-poly spheres at shininess 80 and 400, a triangle with an interior peak,
# a flat floor under a point light) within 2 q (tests/test_refine.py).
DEFAULT_REFINE_DEPTH = 6

# The refinement stops before a pass that would leave more than this many triangles: eight
# times the input (the accuracy targets need fewer) and at least BUDGET_MIN, so small inputs
# can still resolve a highlight while q = 0 with a deep max_depth stops in milliseconds.
BUDGET_FACTOR = 8
BUDGET_MIN = 50_000

# A pass decides in parallel from this many faces up (waking the threads costs more than
# deciding a few thousand faces that are mostly rejected).
PARALLEL_MIN_FACES = 4096
REQUEST_CHUNK = 1024
# A later pass decides in parallel also where this many of its faces are estimated afresh (at
# a microsecond or two each; the others are decided from a model in tens of nanoseconds), in
# chunks of DECISION_CHUNK face records.
PARALLEL_MIN_FRESH = 256
DECISION_CHUNK = 128
# The refinement's phases, as split_refine reports them (stats["split_phases_ms"], with the
# first pass and the Python-side glue): _refine counts cycles per phase into ticks[PHASE_*].
PHASE_WORKING_SET = 0   # the working set: setup, level 1's records, input faces brought in later
PHASE_DECISIONS = 1     # the decisions after the first pass (estimates, or a model's answer)
PHASE_PIECES = 2        # counting, growing the arrays, splitting edges, making the pieces
PHASE_OUTPUT = 3        # the output arrays (_leaves)
PHASES = ("working_set", "decisions", "pieces", "output")

# Consecutive input faces sharing one cone for the first pass's rejection (REQUEST_CHUNK is a
# multiple of it).
CLUSTER = 32


def budget_triangles(n_faces):
    return max(BUDGET_FACTOR * int(n_faces), BUDGET_MIN)


def cap_warning(stats):
    """The warning line for a capped refinement, or None."""
    if not stats.get("split_capped"):
        return None
    return (f"adaptive: refinement stopped at depth {stats['depth_reached']}: the next pass "
            f"would exceed the budget of {stats['split_budget']} triangles; raise --q or lower "
            "--max-depth")


# ---------------------------------------------------------------------------------------------
# View-independent tables (built once per mesh, at load)
# ---------------------------------------------------------------------------------------------

class RefineTables(tuple):
    """refine_tables' result: the tuple (position_id, edge_p0, edge_p1, face_edge,
    edge_face_start, edge_face), remembering the arrays it was built from (so a split given the
    same arrays skips the O(F) check) and, where normals were given, the input faces' cones
    (refine_bound CONE_* rows) and unit normals."""

    def __new__(cls, arrays, faces, normals=None, unit_normals=None, cones=None,
                clusters=None, positions=None):
        self = super().__new__(cls, arrays)
        self.positions = positions
        self.faces = faces
        # Set by the first split_refine that validated these very arrays (positions, normals,
        # faces), so later frames skip the O(V + F) checks; likewise (vertex_material,
        # face_material, materials count) of the material arrays that passed the index check
        # (arrays given again are taken as unchanged, as a frame's mesh arrays are).
        self.mesh_checked = False
        self.materials_checked = None
        # (face_material, order, cluster_materials(...)) of the last split (_first_range's
        # per-cluster material).
        self.cluster_material = None
        self.normals = normals
        self.unit_normals = unit_normals
        self.cones = cones
        self.clusters = clusters
        return self


def refine_tables(positions, faces, normals=None):
    """(position_id (V,) int32, edge_p0 (E,) int32, edge_p1 (E,) int32, face_edge (F, 3) int32,
    edge_face_start (E + 1,) int32, edge_face (3F,) int32): vertices with equal positions share
    a position id; the geometric edges are mesh_edges of the faces in position ids (edge k of
    face f joins the ids of v_k and v_{k+1}); edge_faces lists the faces beside each. With
    normals, also the faces' cones, so a split of these arrays starts without an O(F) pass."""
    source, source_positions = faces, positions
    positions = np.ascontiguousarray(positions, np.float64).reshape(-1, 3)
    faces = np.ascontiguousarray(faces, np.int32).reshape(-1, 3)
    if len(positions) == 0:
        edge_p0, edge_p1, face_edge = mesh_edges(faces, 0)
        position_id = np.zeros(0, np.int32)
    else:
        # + 0.0 turns -0.0 into 0.0, so equal values weld whatever their sign bit.
        _, position_id = np.unique(positions + 0.0, axis=0, return_inverse=True)
        position_id = np.ascontiguousarray(position_id.reshape(-1), np.int32)
        edge_p0, edge_p1, face_edge = mesh_edges(position_id[faces],
                                                 int(position_id.max()) + 1)
    arrays = (position_id, edge_p0, edge_p1, face_edge) + edge_faces(face_edge, len(edge_p0))
    if normals is None:
        return RefineTables(arrays, source, positions=source_positions)
    unit = unit_copy(np.ascontiguousarray(normals, np.float64).reshape(-1, 3))
    cones, clusters = face_cones(positions, unit, faces)
    return RefineTables(arrays, source, normals, unit, cones, clusters, source_positions)


def face_cones(positions, unit_normals, faces):
    """(cones (CONE_COLUMNS, F), (order (F,) int32, cluster_cones (ceil(F / CLUSTER),
    CONE_COLUMNS))): the faces in Morton order of their centroids (neighbours in space), column
    i of cones the cone of input face order[i] (structure of arrays, so a cluster's rows are
    contiguous for refine_bound.may_hold), and cones holding every normal and point of each
    CLUSTER faces in that order (most clusters lie away from any highlight, and one test
    rejects them all)."""
    by_face = np.empty((len(faces), CONE_COLUMNS))
    _face_cones(positions, unit_normals, faces, by_face)
    order = _morton_order(by_face[:, CONE_CENTRE:CONE_CENTRE + 3])
    cones = np.ascontiguousarray(by_face[order].T)
    clusters = np.empty(((len(faces) + CLUSTER - 1) // CLUSTER, CONE_COLUMNS))
    _cluster_cones(cones, clusters)
    return cones, (order, clusters)


def _morton_order(points):
    """(N,) int32: points sorted by the Morton code of their 10-bit cell in the bounding box
    (ties by index)."""
    if len(points) == 0:
        return np.zeros(0, np.int32)
    lo = points.min(axis=0)
    span = np.maximum(points.max(axis=0) - lo, 1e-300)
    cell = np.clip(((points - lo) / span * 1023.0).astype(np.int64), 0, 1023)
    code = np.zeros(len(points), np.int64)
    for bit in range(10):
        for axis in range(3):
            code |= ((cell[:, axis] >> bit) & 1) << (3 * bit + axis)
    return np.argsort(code, kind="stable").astype(np.int32)


@njit_parallel
def _face_cones(positions, unit_normals, faces, out):
    """out[f] = refine_bound.face_cone of input face f."""
    for f in prange(faces.shape[0]):
        row = face_cone(positions, unit_normals, faces[f, 0], faces[f, 1], faces[f, 2])
        for c in range(CONE_COLUMNS):
            out[f, c] = row[c]


@njit_parallel
def _cluster_cones(cones, out):
    """out[c]: a cone around the cones in columns c * CLUSTER ... (c + 1) * CLUSTER - 1 of cones
    (face_cones' order): axis the mean of theirs, half-angle the largest of (angle to a face's
    axis + its half-angle), a ball around their balls; no curvature term. A face whose cone is too wide to say (cos <= 0.05) leaves
    the cluster's wide too (never rejected)."""
    n_f = cones.shape[1]
    for c in prange(out.shape[0]):
        lo = c * CLUSTER
        hi = min(lo + CLUSTER, n_f)
        ax = ay = az = 0.0
        px = py = pz = 0.0
        for i in range(lo, hi):
            ax += cones[CONE_AXIS, i]
            ay += cones[CONE_AXIS + 1, i]
            az += cones[CONE_AXIS + 2, i]
            px += cones[CONE_CENTRE, i]
            py += cones[CONE_CENTRE + 1, i]
            pz += cones[CONE_CENTRE + 2, i]
        ax, ay, az = unit3(ax, ay, az)
        px, py, pz = px / (hi - lo), py / (hi - lo), pz / (hi - lo)
        angle = 0.0
        radius = 0.0
        for i in range(lo, hi):
            d = (ax * cones[CONE_AXIS, i] + ay * cones[CONE_AXIS + 1, i]
                 + az * cones[CONE_AXIS + 2, i])
            if not (cones[CONE_COS, i] > 0.05):
                angle = np.inf
            angle = max(angle, np.arccos(min(1.0, max(-1.0, d)))
                        + np.arccos(min(1.0, cones[CONE_COS, i])))
            dx = cones[CONE_CENTRE, i] - px
            dy = cones[CONE_CENTRE + 1, i] - py
            dz = cones[CONE_CENTRE + 2, i] - pz
            radius = max(radius, np.sqrt(dx * dx + dy * dy + dz * dz) + cones[CONE_RADIUS, i])
        # Rounding of the sums: 1e-9 widens both.
        angle = angle + 1e-9
        out[c, CONE_AXIS] = ax
        out[c, CONE_AXIS + 1] = ay
        out[c, CONE_AXIS + 2] = az
        out[c, CONE_COS] = np.cos(angle) if angle < 1.5 else -1.0
        out[c, CONE_SIN] = np.sin(angle) if angle < 1.5 else 1.0
        out[c, CONE_CENTRE] = px
        out[c, CONE_CENTRE + 1] = py
        out[c, CONE_CENTRE + 2] = pz
        out[c, CONE_RADIUS] = radius * (1.0 + 1e-9) + 1e-300
        out[c, CONE_CURVE] = -1.0


def _checked_tables(tables, positions, faces, source_faces=None):
    """The tables as int32 arrays, checked against positions and faces (source_faces: the faces
    argument as given; the face check is skipped where the tables were built from it)."""
    built_from_these = source_faces is not None and getattr(tables, "faces", None) is source_faces
    if built_from_these and isinstance(tables, RefineTables):
        # refine_tables made them: int32 and contiguous already.
        arrays = tuple(tables)
        if arrays[0].shape == (len(positions),) and arrays[3].shape == (len(faces), 3):
            return arrays
    try:
        (position_id, edge_p0, edge_p1, face_edge, edge_face_start,
         edge_face) = (np.ascontiguousarray(x, np.int32) for x in tables)
    except (TypeError, ValueError):
        raise ValueError("tables must be refine_tables(positions, faces)") from None
    n_e = len(edge_p0)
    if (position_id.shape != (len(positions),) or edge_p1.shape != (n_e,)
            or face_edge.shape != (len(faces), 3) or edge_face_start.shape != (n_e + 1,)
            or edge_face.shape != (3 * len(faces),)):
        raise ValueError("tables do not belong to these positions and faces")
    if not built_from_these and _tables_mismatch(faces, position_id, edge_p0, edge_p1,
                                                 face_edge, edge_face_start, edge_face):
        raise ValueError("tables do not belong to these faces (not refine_tables(positions, "
                         "faces))")
    return position_id, edge_p0, edge_p1, face_edge, edge_face_start, edge_face


@njit
def _tables_mismatch(faces, position_id, edge_p0, edge_p1, face_edge, edge_face_start,
                     edge_face):
    """True unless every face's edge k joins the position ids of v_k and v_{k+1}, and
    edge_face lists, per edge, the faces that use it."""
    n_e = edge_p0.shape[0]
    n_v = position_id.shape[0]
    n_f = faces.shape[0]
    if edge_face_start[0] != 0 or edge_face_start[n_e] != 3 * n_f:
        return True
    for e in range(n_e):
        lo = edge_face_start[e]
        hi = edge_face_start[e + 1]
        if hi < lo:
            return True
        for i in range(lo, hi):
            f = edge_face[i]
            if not (0 <= f < n_f) or not (face_edge[f, 0] == e or face_edge[f, 1] == e
                                          or face_edge[f, 2] == e):
                return True
    for f in range(faces.shape[0]):
        for k in range(3):
            a = faces[f, k]
            b = faces[f, (k + 1) % 3]
            e = face_edge[f, k]
            if not (0 <= a < n_v and 0 <= b < n_v and 0 <= e < n_e):
                return True
            pa = position_id[a]
            pb = position_id[b]
            if not ((edge_p0[e] == pa and edge_p1[e] == pb)
                    or (edge_p0[e] == pb and edge_p1[e] == pa)):
                return True
    return False


# ---------------------------------------------------------------------------------------------
# Decisions
# ---------------------------------------------------------------------------------------------

@njit
def _first_range(lo, hi, cones, order, clusters, cluster_material, positions, unit_normals,
                 faces, face_material, light_kind, light_vector, shininess, two_sided, scale,
                 cos_thr, eye, q, out, model, state):
    """out[order[lo:hi]] (lo a multiple of CLUSTER): whether input face f requests its edges,
    from its cone (built at load): the bound first, the estimate only where the bound exceeds
    q (state[f]: refine_error's MODEL_* for its pieces, model[f] its quadratic model). A
    cluster of faces whose common cone the range bound rejects (for their common material,
    cluster_material[c]; -1 where they have several) skips the faces' own tests; in the
    others, refine_bound.may_hold's vectorised range test picks the faces cone_bound must see
    (most of a cluster near a highlight lies outside it)."""
    may = np.empty(CLUSTER, np.bool_)
    work = np.empty(estimate_work(light_kind.shape[0]))
    for c in range(lo // CLUSTER, (hi + CLUSTER - 1) // CLUSTER):
        first = c * CLUSTER
        last = min(first + CLUSTER, hi)
        m = cluster_material[c]
        if m >= 0:
            mask, _, _ = cone_bound(
                clusters[c, 0], clusters[c, 1], clusters[c, 2], clusters[c, 3],
                clusters[c, 4], clusters[c, 5], clusters[c, 6], clusters[c, 7],
                clusters[c, 8], clusters[c, 9], m, light_kind, light_vector, shininess,
                two_sided, scale, cos_thr, eye)
            if mask == 0 and light_kind.shape[0] <= MASK_LIGHTS:
                continue  # out and state start as False and MODEL_QUIET (_first_arrays)
            may_hold(cones, first, last, m, light_kind, light_vector, two_sided, cos_thr, eye,
                     may)
        else:
            for i in range(last - first):
                may[i] = True
        _first_faces(first, last, may, cones, order, positions, unit_normals, faces,
                     face_material, light_kind, light_vector, shininess, two_sided, scale,
                     cos_thr, eye, q, out, model, state, work)


@njit_no_nrt
def _first_faces(lo, hi, may, cones, order, positions, unit_normals, faces, face_material,
                 light_kind, light_vector, shininess, two_sided, scale, cos_thr, eye, q, out,
                 model, state, work):
    """_first_range's per-face test for faces order[lo..hi - 1] (cones' columns lo..hi - 1);
    may[i - lo] False: the range bound rules face order[i] out (cone_bound's mask 0). Writes
    only the faces estimated: the others keep _first_arrays' False and MODEL_QUIET (order
    scatters the faces, and most lie away from any highlight)."""
    for i in range(lo, hi):
        f = order[i]
        if not may[i - lo]:
            continue
        mask, bound, quadratic = cone_bound(
            cones[0, i], cones[1, i], cones[2, i], cones[3, i], cones[4, i], cones[5, i],
            cones[6, i], cones[7, i], cones[8, i], cones[9, i], face_material[f], light_kind,
            light_vector, shininess, two_sided, scale, cos_thr, eye)
        if bound > q:
            out[f] = estimate_over(
                positions, unit_normals, faces[f, 0], faces[f, 1], faces[f, 2],
                face_material[f], mask, quadratic, light_kind, light_vector, shininess,
                two_sided, scale, eye, q, model, f, work)
            state[f] = MODEL_QUADRATIC if quadratic else MODEL_NONE


@njit_inline
def _interleaved(i, block, stride):
    """The chunk a parallel loop's iteration i (of block * stride) takes: chunks i % block *
    stride + i // block, so the contiguous block of iterations each of stride threads gets
    (Numba's static schedule) holds every stride-th chunk. The work lies where the highlights
    are, and chunks follow the faces' order in space: in contiguous blocks, one thread got most
    of it."""
    return (i % block) * stride + i // block


@njit_inline
def _count_true(flags):
    """np.count_nonzero of a bool array (which compiles for longer than this loop)."""
    n = 0
    for f in range(flags.shape[0]):
        n += flags[f]
    return n


@njit
def _first_arrays(n_faces, n_lights):
    """The first pass's outputs: request (F,) bool, model (F, model_width) (rows written only
    for the faces the bound leaves: untouched pages cost nothing) and state (F,) int8, every
    face's starting False and MODEL_QUIET (the first pass writes only the faces it
    estimates)."""
    return (np.zeros(n_faces, np.bool_), np.empty((n_faces, model_width(n_lights))),
            np.full(n_faces, MODEL_QUIET, np.int8))


@njit_parallel
def _first_requests(cones, order, clusters, cluster_material, positions, unit_normals, faces,
                    face_material, light_kind, light_vector, shininess, two_sided, scale,
                    cos_thr, eye, q, stride):
    """(request, model, state, requests made): _first_range over every input face, in
    parallel chunks (one call per chunk: passing the arrays per face would count references
    on every call)."""
    n = faces.shape[0]
    out, model, state = _first_arrays(n, light_kind.shape[0])
    n_chunks = (n + REQUEST_CHUNK - 1) // REQUEST_CHUNK
    block = (n_chunks + stride - 1) // stride
    for i in prange(block * stride):
        c = _interleaved(i, block, stride)
        if c >= n_chunks:
            continue
        start = c * REQUEST_CHUNK
        _first_range(start, min(start + REQUEST_CHUNK, n), cones, order, clusters,
                     cluster_material, positions, unit_normals, faces, face_material,
                     light_kind, light_vector, shininess, two_sided, scale, cos_thr, eye, q,
                     out, model, state)
    return out, model, state, _count_true(out)


@njit
def _first_serial(cones, order, clusters, cluster_material, positions, unit_normals, faces,
                  face_material, light_kind, light_vector, shininess, two_sided, scale, cos_thr,
                  eye, q):
    """_first_requests on this thread."""
    out, model, state = _first_arrays(faces.shape[0], light_kind.shape[0])
    _first_range(0, faces.shape[0], cones, order, clusters, cluster_material, positions,
                 unit_normals, faces, face_material, light_kind, light_vector, shininess,
                 two_sided, scale, cos_thr, eye, q, out, model, state)
    return out, model, state, _count_true(out)


@njit_no_nrt
def _request_range(lo, hi, fv, froot, face_material, vp, vn, light_kind, light_vector,
                   shininess, two_sided, scale, cos_thr, eye, q, out, first_model, models, fown,
                   fcorner, fstate, work):
    """out[lo:hi]: whether face record f requests its edges (estimated error > q): never for
    a piece of a quiet face, from its modelled ancestor's model for a piece of a modelled one
    (model row fown[f]: of models where >= 0, else row -1 - fown[f] of first_model; fcorner[f]
    its corners there), else by face_over (which says what the record's own pieces will
    inherit; a model it makes goes to row fown[f] of models, reserved by the caller). work:
    estimate_work(L) floats."""
    for f in range(lo, hi):
        m = face_material[froot[f]]
        if fstate[f] == MODEL_QUIET:
            out[f] = False
        elif fstate[f] == MODEL_QUADRATIC:
            n_sides = 2 if two_sided[m] else 1
            if fown[f] >= 0:
                error = piece_model_error(models, fown[f], fcorner, f, n_sides)
            else:
                error = piece_model_error(first_model, -1 - fown[f], fcorner, f, n_sides)
            out[f] = error > q
        else:
            out[f], fstate[f] = face_over(vp, vn, fv[f, 0], fv[f, 1], fv[f, 2], m, light_kind,
                                        light_vector, shininess, two_sided, scale, cos_thr,
                                        eye, q, models, fown[f], work)
            if fstate[f] == MODEL_QUADRATIC:
                own_corners(fcorner, f)


@njit_parallel
def _requests_parallel(lo, hi, fv, froot, face_material, vp, vn, light_kind, light_vector,
                       shininess, two_sided, scale, cos_thr, eye, q, out, first_model, models,
                       fown, fcorner, fstate, stride):
    """_request_range in parallel over chunks of face records (stride: the thread count,
    for _interleaved)."""
    n_chunks = (hi - lo + DECISION_CHUNK - 1) // DECISION_CHUNK
    block = (n_chunks + stride - 1) // stride
    for i in prange(block * stride):
        c = _interleaved(i, block, stride)
        if c >= n_chunks:
            continue
        start = lo + c * DECISION_CHUNK
        work = np.empty(estimate_work(light_kind.shape[0]))
        _request_range(start, min(start + DECISION_CHUNK, hi), fv, froot, face_material, vp, vn,
                       light_kind, light_vector, shininess, two_sided, scale, cos_thr, eye, q,
                       out, first_model, models, fown, fcorner, fstate, work)


# ---------------------------------------------------------------------------------------------
# The refinement loop
# ---------------------------------------------------------------------------------------------

@njit_inline
def _dist2(vp, a, b):
    dx = vp[a, 0] - vp[b, 0]
    dy = vp[a, 1] - vp[b, 1]
    dz = vp[a, 2] - vp[b, 2]
    return dx * dx + dy * dy + dz * dz


@njit
def _refine(positions, normals, unit_normals, vertex_material, faces, face_material, position_id,
            edge_p0, edge_p1, face_edge, edge_face_start, edge_face, first_request,
            first_model, first_state, light_kind, light_vector, shininess, two_sided, scale,
            cos_thr, eye, q, max_depth, budget, threads, ticks):
    """The whole multi-pass refinement (module docstring), level 1 decided by first_request.
    ticks (len(PHASES),) int64: cycles spent per phase are added to it.
    Only the faces it touches become records (a working set: requested faces, and the faces
    beside an edge some record splits), with their own vertex copies; the other input faces
    pass through. Returns _leaves' outputs, the decisions after level 1 and those inherited.
    normals: the input's, returned with the new vertices'."""
    clock = cycles()
    n_v0 = positions.shape[0]
    n_f0 = faces.shape[0]
    n_e0 = edge_p0.shape[0]
    # Arrays start small and grow before a pass to what it can make (a pass of A new
    # triangles from D dying faces over S split edges adds <= A vertices, A + D face records
    # and 2 S + A edges): memory in proportion to the output, not the mesh.
    cap = 64
    # Working vertices: position, Phong normal, material, position id, ordering key (the
    # global id of an input vertex, n_v0 + creation index of a new one), global id or -1.
    vp = np.empty((cap, 3))
    vn = np.empty((cap, 3))
    vm = np.empty(cap, np.int32)
    vid = np.empty(cap, np.int32)
    vkey = np.empty(cap, np.int64)
    vglob = np.empty(cap, np.int32)
    vfall = np.empty(cap, np.int32)  # where a cancelling Phong normal takes its normal from
    local = np.full(n_v0, -1, np.int32)
    n_v = 0
    n_new = 0
    n_pid = 0
    for v in range(n_v0):
        n_pid = max(n_pid, position_id[v] + 1)
    # Face records: vertices, geometric edges, input face, class, depth, replaced by pieces.
    fv = np.empty((cap, 3), np.int32)
    fe = np.empty((cap, 3), np.int32)
    froot = np.empty(cap, np.int32)
    fcls = np.empty(cap, np.int8)
    fdep = np.empty(cap, np.int8)
    dead = np.empty(cap, np.bool_)
    request = np.empty(cap, np.bool_)
    # What a record's decision says of its pieces (refine_error MODEL_*); for a modelled one,
    # the model row it derives from (_request_range's fown) and its corners there.
    fstate = np.empty(cap, np.int8)
    fown = np.empty(cap, np.int32)
    fcorner = np.empty((cap, 6))
    # The models made after the first pass (the first pass's are first_model's rows).
    models = np.empty((cap, first_model.shape[1]))
    n_models = 0
    in_set = np.zeros(n_f0, np.bool_)
    n_f = 0
    # Geometric edges (the input's first): end ids, split state (0 whole, 1 requested,
    # 2 split), midpoint id, halves at the p0 and p1 ends, and two slots (lower vertex, higher
    # vertex, midpoint vertex) so the faces on one side of a crease share their midpoint
    # vertex.
    cap_e = n_e0 + max(cap, n_e0 // 8)
    e0 = np.empty(cap_e, np.int32)
    e1 = np.empty(cap_e, np.int32)
    for e in range(n_e0):
        e0[e] = edge_p0[e]
        e1[e] = edge_p1[e]
    esplit = np.zeros(cap_e, np.int8)
    emid = np.empty(cap_e, np.int32)
    ehalf = np.empty((cap_e, 2), np.int32)
    eslot = np.empty((cap_e, 6), np.int32)
    n_e = n_e0

    # Level 1's records: the requested input faces and the faces beside their edges.
    n_req = 0
    n_touch = 0
    first_split_edges = 0
    for f in range(n_f0):
        if first_request[f]:
            n_req += 1
            for k in range(3):
                e = face_edge[f, k]
                if esplit[e] == 0:
                    esplit[e] = 1
                    first_split_edges += 1
                    n_touch += edge_face_start[e + 1] - edge_face_start[e]
    need = n_touch + n_req
    fv, fe, froot, fcls, fdep, dead, request, fstate, fown, fcorner = _grown_faces(
        fv, fe, froot, fcls, fdep, dead, request, fstate, fown, fcorner, need, n_f)
    vp, vn, vm, vid, vkey, vglob, vfall = _grown_vertices(vp, vn, vm, vid, vkey, vglob, vfall,
                                                          3 * need, n_v)
    for f in range(n_f0):
        if first_request[f]:
            for k in range(3):
                e = face_edge[f, k]
                for i in range(edge_face_start[e], edge_face_start[e + 1]):
                    g = edge_face[i]
                    if not in_set[g]:
                        n_f, n_v = _add_face(g, faces, face_edge, positions, unit_normals,
                                             vertex_material, position_id, in_set, local, fv,
                                             fe, froot, fcls, fdep, dead, vp, vn, vm, vid,
                                             vkey, vglob, first_state, fown,
                                             fcorner, fstate, n_f, n_v)
    for f in range(n_f):
        request[f] = first_request[froot[f]]

    work = np.empty(estimate_work(light_kind.shape[0]))
    mids = np.empty(3, np.int32)    # per split face: vertex on edge k, or -1
    half_a = np.empty(3, np.int32)  # half of edge k at v_k
    half_b = np.empty(3, np.int32)  # half of edge k at v_{k+1}
    leaves = n_f0
    lo = 0
    hi = n_f
    depth_reached = 0
    capped = False
    # Decisions after level 1: all of them, and those a parent's state settled (no sampling).
    decided = 0
    inherited = 0
    for level in range(1, max_depth + 1):
        n_split_edges = 0
        if level == 1:
            n_split_edges = first_split_edges
        else:
            clock = _tick(ticks, PHASE_PIECES, clock)
            # Decide: which faces of the last pass request their edges.
            decided += hi - lo
            # A model row for each record to be estimated afresh (it may make one).
            used = n_models
            for f in range(lo, hi):
                if fstate[f] == MODEL_NONE:
                    fown[f] = n_models
                    n_models += 1
            fresh = n_models - used
            inherited += hi - lo - fresh
            models = _grown2(models, n_models, used)
            if hi - lo >= PARALLEL_MIN_FACES or fresh >= PARALLEL_MIN_FRESH:
                _requests_parallel(lo, hi, fv, froot, face_material, vp, vn, light_kind,
                                   light_vector, shininess, two_sided, scale, cos_thr, eye, q,
                                   request, first_model, models, fown, fcorner, fstate,
                                   threads)
            else:
                _request_range(lo, hi, fv, froot, face_material, vp, vn, light_kind,
                               light_vector, shininess, two_sided, scale, cos_thr, eye, q,
                               request, first_model, models, fown, fcorner, fstate, work)
            clock = _tick(ticks, PHASE_DECISIONS, clock)
            # An input edge requested for the first time brings the input faces beside it.
            n_touch = 0
            for f in range(lo, hi):
                if request[f]:
                    for k in range(3):
                        e = fe[f, k]
                        if esplit[e] == 0:
                            esplit[e] = 1
                            n_split_edges += 1
                            if e < n_e0:
                                n_touch += edge_face_start[e + 1] - edge_face_start[e]
            if n_touch > 0:
                fv, fe, froot, fcls, fdep, dead, request, fstate, fown, fcorner = _grown_faces(
                    fv, fe, froot, fcls, fdep, dead, request, fstate, fown, fcorner,
                    n_f + n_touch, n_f)
                vp, vn, vm, vid, vkey, vglob, vfall = _grown_vertices(
                    vp, vn, vm, vid, vkey, vglob, vfall, n_v + 3 * n_touch, n_v)
                for f in range(lo, hi):
                    if request[f]:
                        for k in range(3):
                            e = fe[f, k]
                            if e < n_e0:
                                for i in range(edge_face_start[e], edge_face_start[e + 1]):
                                    g = edge_face[i]
                                    if not in_set[g]:
                                        n_f, n_v = _add_face(
                                            g, faces, face_edge, positions, unit_normals,
                                            vertex_material, position_id, in_set, local, fv,
                                            fe, froot, fcls, fdep, dead, vp, vn, vm, vid,
                                            vkey, vglob, first_state, fown,
                                            fcorner, fstate, n_f, n_v)
        clock = _tick(ticks, PHASE_WORKING_SET, clock)
        if n_split_edges == 0:
            break

        # Count the pass's triangles before making any.
        added = 0
        dying = 0
        for f in range(n_f):
            if not dead[f]:
                n = ((esplit[fe[f, 0]] != 0) + (esplit[fe[f, 1]] != 0)
                     + (esplit[fe[f, 2]] != 0))
                added += n
                dying += n > 0
        if leaves + added > budget:
            capped = True
            break
        leaves += added
        vp, vn, vm, vid, vkey, vglob, vfall = _grown_vertices(vp, vn, vm, vid, vkey, vglob,
                                                              vfall, n_v + added, n_v)
        fv, fe, froot, fcls, fdep, dead, request, fstate, fown, fcorner = _grown_faces(
            fv, fe, froot, fcls, fdep, dead, request, fstate, fown, fcorner,
            n_f + added + dying, n_f)
        need_e = n_e + 2 * n_split_edges + added
        e0 = _grown1(e0, need_e, n_e)
        e1 = _grown1(e1, need_e, n_e)
        esplit = _grown1(esplit, need_e, n_e)
        emid = _grown1(emid, need_e, n_e)
        ehalf = _grown2(ehalf, need_e, n_e)
        eslot = _grown2(eslot, need_e, n_e)

        # Split the requested edges: a midpoint id and two halves each, in record order.
        for f in range(n_f):
            if dead[f]:
                continue
            for k in range(3):
                e = fe[f, k]
                if esplit[e] != 1:
                    continue
                esplit[e] = 2
                emid[e] = n_pid
                ehalf[e, 0] = n_e
                ehalf[e, 1] = n_e + 1
                e0[n_e] = e0[e]
                e1[n_e] = n_pid
                e0[n_e + 1] = n_pid
                e1[n_e + 1] = e1[e]
                esplit[n_e] = 0
                esplit[n_e + 1] = 0
                n_e += 2
                n_pid += 1
                eslot[e, 2] = -1
                eslot[e, 5] = -1

        # Replace every record with a split edge by its pieces.
        n_f_before = n_f
        for f in range(n_f_before):
            if dead[f]:
                continue
            if not (esplit[fe[f, 0]] == 2 or esplit[fe[f, 1]] == 2 or esplit[fe[f, 2]] == 2):
                continue
            dead[f] = True
            for k in range(3):
                e = fe[f, k]
                mids[k] = -1
                half_a[k] = e
                half_b[k] = e
                if esplit[e] != 2:
                    continue
                a = fv[f, k]
                b = fv[f, (k + 1) % 3]
                small = a if vkey[a] < vkey[b] else b
                large = b if small == a else a
                mid = -1
                for s in range(2):
                    if (eslot[e, 3 * s + 2] >= 0 and eslot[e, 3 * s] == small
                            and eslot[e, 3 * s + 1] == large):
                        mid = eslot[e, 3 * s + 2]
                if mid < 0:
                    mid = n_v
                    n_v += 1
                    for c in range(3):
                        vp[mid, c] = 0.5 * (vp[a, c] + vp[b, c])
                        vn[mid, c] = 0.5 * (vn[a, c] + vn[b, c])
                    vm[mid] = vm[small]
                    vfall[mid] = small
                    vid[mid] = emid[e]
                    vkey[mid] = n_v0 + n_new
                    vglob[mid] = -1
                    n_new += 1
                    for s in range(2):
                        if eslot[e, 3 * s + 2] < 0:
                            eslot[e, 3 * s] = small
                            eslot[e, 3 * s + 1] = large
                            eslot[e, 3 * s + 2] = mid
                            break
                mids[k] = mid
                # Which half touches a; a zero-length edge (equal ends) orders by vertex.
                at_a = 0 if vid[a] == e0[e] else 1
                if e0[e] == e1[e]:
                    at_a = 0 if vkey[a] < vkey[b] else 1
                half_a[k] = ehalf[e, at_a]
                half_b[k] = ehalf[e, 1 - at_a]
            n_split = (mids[0] >= 0) + (mids[1] >= 0) + (mids[2] >= 0)
            cls = fcls[f] if fcls[f] > 0 else n_split + 1
            root = froot[f]
            o = n_f
            n_f, n_e = _emit(f, fv, fe, mids, half_a, half_b, vp, vid, n_f, n_e, e0, e1,
                             esplit, n_split)
            for i in range(o, n_f):
                froot[i] = root
                fcls[i] = cls
                fdep[i] = level
                dead[i] = False
                fstate[i] = fstate[f]
                if fstate[f] == MODEL_QUADRATIC:
                    # The piece's corners in the modelled ancestor, from its corners'
                    # barycentrics in the parent.
                    a0, a2 = _corner(fv, mids, f, fv[i, 0])
                    b0, b2 = _corner(fv, mids, f, fv[i, 1])
                    c0, c2 = _corner(fv, mids, f, fv[i, 2])
                    fown[i] = fown[f]
                    piece_corners(fcorner, f, i, a0, a2, b0, b2, c0, c2)
        lo = n_f_before
        hi = n_f
        depth_reached = level

    clock = _tick(ticks, PHASE_PIECES, clock)
    out = _leaves(positions, normals, vertex_material, faces, unit_normals, vp, vn, vm, vkey,
                  vglob, vfall, n_v, n_new, fv, froot, fcls, fdep, dead, in_set, n_f,
                  depth_reached, capped)
    _tick(ticks, PHASE_OUTPUT, clock)
    return out + (decided, inherited)


@njit_inline
def _tick(ticks, phase, since):
    """Add the cycles from `since` to ticks[phase]; returns the counter now."""
    now = cycles()
    ticks[phase] += now - since
    return now


@njit_inline
def _corner(fv, mids, f, x):
    """Barycentrics (b0, b2) in face record f of its vertex or edge midpoint x (mids[k]: the
    vertex on edge k, or -1)."""
    if x == fv[f, 0]:
        return 1.0, 0.0
    if x == fv[f, 1]:
        return 0.0, 0.0
    if x == fv[f, 2]:
        return 0.0, 1.0
    if x == mids[0]:
        return 0.5, 0.0
    if x == mids[1]:
        return 0.0, 0.5
    return 0.5, 0.5


@njit_no_nrt
def _add_face(g, faces, face_edge, positions, unit_normals, vertex_material, position_id,
              in_set, local, fv, fe, froot, fcls, fdep, dead, vp, vn, vm, vid, vkey, vglob,
              first_state, fown, fcorner, fstate, n_f, n_v):
    """Input face g as a new whole record (room for it and its vertices made by the caller);
    returns (n_f, n_v)."""
    in_set[g] = True
    for k in range(3):
        v = faces[g, k]
        w = local[v]
        if w < 0:
            w = n_v
            n_v += 1
            local[v] = w
            for c in range(3):
                vp[w, c] = positions[v, c]
                vn[w, c] = unit_normals[v, c]
            vm[w] = vertex_material[v]
            vid[w] = position_id[v]
            vkey[w] = v
            vglob[w] = v
        fv[n_f, k] = w
        fe[n_f, k] = face_edge[g, k]
    froot[n_f] = g
    fcls[n_f] = 0
    fdep[n_f] = 0
    dead[n_f] = False
    fstate[n_f] = first_state[g]
    if first_state[g] == MODEL_QUADRATIC:
        fown[n_f] = -1 - g  # its model: first_model's row g
        own_corners(fcorner, n_f)
    return n_f + 1, n_v


@njit
def _leaves(positions, normals, vertex_material, faces, unit_normals, vp, vn, vm, vkey, vglob,
            vfall, n_v, n_new, fv, froot, fcls, fdep, dead, in_set, n_f, depth_reached, capped):
    """refine's outputs: the vertices (the input's, then the new ones in creation order:
    positions, normals, material), the leaves grouped by input face in order (an input face no
    record touched as itself; a counting sort keeps creation order within), their parent,
    class and depth, the input faces per first-level class (5,), depth_reached and capped."""
    n_f0 = faces.shape[0]
    n_v0 = positions.shape[0]
    start = np.zeros(n_f0 + 1, np.int64)
    for f in range(n_f0):
        if not in_set[f]:
            start[f + 1] = 1
    for f in range(n_f):
        if not dead[f]:
            start[froot[f] + 1] += 1
    for i in range(n_f0):
        start[i + 1] += start[i]
    n_out = start[n_f0]
    out_faces = np.empty((n_out, 3), np.int32)
    out_parent = np.empty(n_out, np.int32)
    out_class = np.zeros(n_out, np.int8)
    out_depth = np.zeros(n_out, np.int8)
    for f in range(n_f0):
        if not in_set[f]:
            o = start[f]
            start[f] += 1
            out_faces[o, 0] = faces[f, 0]
            out_faces[o, 1] = faces[f, 1]
            out_faces[o, 2] = faces[f, 2]
            out_parent[o] = f
    for f in range(n_f):
        if dead[f]:
            continue
        o = start[froot[f]]
        start[froot[f]] += 1
        for k in range(3):
            w = fv[f, k]
            out_faces[o, k] = vglob[w] if vglob[w] >= 0 else vkey[w]
        out_parent[o] = froot[f]
        out_class[o] = fcls[f]
        out_depth[o] = fdep[f]
    face_class = np.zeros(n_f0, np.int8)
    for o in range(n_out):
        face_class[out_parent[o]] = out_class[o]
    class_counts = np.zeros(5, np.int64)
    for f in range(n_f0):
        class_counts[face_class[f]] += 1
    # The vertices: the input's, then the new ones; shading normals unit(nt), and where nt
    # cancels (antiparallel ends) the lower endpoint's.
    all_p = np.empty((n_v0 + n_new, 3))
    all_m = np.empty(n_v0 + n_new, np.int32)
    all_n = np.empty((n_v0 + n_new, 3))
    for v in range(n_v0):  # (loops: a slice copy compiles Numba's shape-error formatting)
        for k in range(3):
            all_p[v, k] = positions[v, k]
            all_n[v, k] = normals[v, k]
        all_m[v] = vertex_material[v]
    for w in range(n_v):
        if vglob[w] >= 0:
            continue
        i = vkey[w]
        all_m[i] = vm[w]
        for c in range(3):
            all_p[i, c] = vp[w, c]
        x, y, z = unit3(vn[w, 0], vn[w, 1], vn[w, 2])
        if x == 0.0 and y == 0.0 and z == 0.0:
            u = vfall[w]
            if vglob[u] >= 0:
                x, y, z = (unit_normals[vglob[u], 0], unit_normals[vglob[u], 1],
                           unit_normals[vglob[u], 2])
            else:
                j = vkey[u]
                x, y, z = all_n[j, 0], all_n[j, 1], all_n[j, 2]
        all_n[i, 0] = x
        all_n[i, 1] = y
        all_n[i, 2] = z
    return (all_p, all_n, all_m, out_faces, out_parent, out_class, out_depth, class_counts,
            n_new, depth_reached, capped)


@njit
def _grown_vertices(vp, vn, vm, vid, vkey, vglob, vfall, need, used):
    return (_grown2(vp, need, used), _grown2(vn, need, used), _grown1(vm, need, used),
            _grown1(vid, need, used), _grown1(vkey, need, used), _grown1(vglob, need, used),
            _grown1(vfall, need, used))


@njit
def _grown_faces(fv, fe, froot, fcls, fdep, dead, request, fstate, fown, fcorner, need, used):
    return (_grown2(fv, need, used), _grown2(fe, need, used), _grown1(froot, need, used),
            _grown1(fcls, need, used), _grown1(fdep, need, used), _grown1(dead, need, used),
            _grown1(request, need, used), _grown1(fstate, need, used),
            _grown1(fown, need, used), _grown2(fcorner, need, used))


@njit
def _grown1(a, need, used):
    """a, or a copy of its first `used` rows in a larger array, with room for `need` rows."""
    if a.shape[0] >= need:
        return a
    b = np.empty(max(need, 2 * a.shape[0]), a.dtype)
    for i in range(used):  # (a loop: a slice copy compiles Numba's shape-error formatting)
        b[i] = a[i]
    return b


@njit
def _grown2(a, need, used):
    """_grown1 for (N, k) arrays."""
    if a.shape[0] >= need:
        return a
    b = np.empty((max(need, 2 * a.shape[0]), a.shape[1]), a.dtype)
    for i in range(used):
        for k in range(a.shape[1]):
            b[i, k] = a[i, k]
    return b


@njit_inline
def _new_edge(e0, e1, esplit, n_e, vid, x, y):
    e0[n_e] = vid[x]
    e1[n_e] = vid[y]
    esplit[n_e] = 0
    return n_e + 1


@njit_inline
def _piece(fv, fe, o, a, b, c, ea, eb, ec):
    """Face record o = (a, b, c) with edges a-b, b-c, c-a."""
    fv[o, 0] = a
    fv[o, 1] = b
    fv[o, 2] = c
    fe[o, 0] = ea
    fe[o, 1] = eb
    fe[o, 2] = ec


@njit_no_nrt
def _emit(f, fv, fe, mids, half_a, half_b, vp, vid, n_f, n_e, e0, e1, esplit, n_split):
    """Write the pieces of face record f (METHOD.md step 5) at n_f with their new interior
    edges at n_e; every piece keeps the parent's winding. Returns (n_f, n_e)."""
    if n_split == 3:
        v0, v1, v2 = fv[f, 0], fv[f, 1], fv[f, 2]
        m0, m1, m2 = mids[0], mids[1], mids[2]
        x02 = n_e
        x01 = n_e + 1
        x12 = n_e + 2
        _new_edge(e0, e1, esplit, x02, vid, m0, m2)
        _new_edge(e0, e1, esplit, x01, vid, m0, m1)
        _new_edge(e0, e1, esplit, x12, vid, m1, m2)
        _piece(fv, fe, n_f, v0, m0, m2, half_a[0], x02, half_b[2])
        _piece(fv, fe, n_f + 1, m0, v1, m1, half_b[0], half_a[1], x01)
        _piece(fv, fe, n_f + 2, m2, m1, v2, x12, half_b[1], half_a[2])
        _piece(fv, fe, n_f + 3, m0, m1, m2, x01, x12, x02)
        return n_f + 4, n_e + 3
    if n_split == 1:
        k = 0 if mids[0] >= 0 else (1 if mids[1] >= 0 else 2)
        a, b, c = fv[f, k], fv[f, (k + 1) % 3], fv[f, (k + 2) % 3]
        p = mids[k]
        x = _new_edge(e0, e1, esplit, n_e, vid, p, c) - 1
        _piece(fv, fe, n_f, a, p, c, half_a[k], x, fe[f, (k + 2) % 3])
        _piece(fv, fe, n_f + 1, p, b, c, half_b[k], fe[f, (k + 1) % 3], x)
        return n_f + 2, n_e + 1
    # Two split edges a-b (at p) and b-c (at r): corner p-b-r, and the quadrilateral a-p-r-c
    # cut along its shorter diagonal (ties: p-c).
    missing = 0 if mids[0] < 0 else (1 if mids[1] < 0 else 2)
    k = (missing + 1) % 3
    k1 = (k + 1) % 3
    a, b, c = fv[f, k], fv[f, k1], fv[f, (k + 2) % 3]
    p = mids[k]
    r = mids[k1]
    x = _new_edge(e0, e1, esplit, n_e, vid, p, r) - 1
    _piece(fv, fe, n_f, p, b, r, half_b[k], half_a[k1], x)
    if _dist2(vp, p, c) <= _dist2(vp, a, r):
        y = _new_edge(e0, e1, esplit, n_e + 1, vid, p, c) - 1
        _piece(fv, fe, n_f + 1, a, p, c, half_a[k], y, fe[f, missing])
        _piece(fv, fe, n_f + 2, p, r, c, x, half_b[k1], y)
    else:
        y = _new_edge(e0, e1, esplit, n_e + 1, vid, a, r) - 1
        _piece(fv, fe, n_f + 1, a, p, r, half_a[k], x, y)
        _piece(fv, fe, n_f + 2, a, r, c, y, half_b[k1], fe[f, missing])
    return n_f + 3, n_e + 2


# ---------------------------------------------------------------------------------------------
# Python wrapper
# ---------------------------------------------------------------------------------------------

def split_refine(positions, normals, vertex_material, faces, face_material, materials, lights,
                 eye, q, max_depth=DEFAULT_REFINE_DEPTH, *, edges=None, tables=None) -> SplitResult:
    """Conforming refinement where Gouraud's specular error over a face exceeds q (module
    docstring); the same inputs and SplitResult as split_paper. tables: refine_tables(
    positions, faces[, normals]) if already known (view-independent; with the normals given
    here, the faces' cones are reused too); checked, a mismatch raises ValueError. edges:
    accepted and not used (the refinement keys edges by welded positions, which tables
    holds). stats adds split_capped and split_budget (cap_warning words
    a capped run), split_decisions (face decisions after the first pass) and split_inherited
    (those a parent's model or quiet bound settled, with no sampling)."""
    t_start = time.perf_counter()
    source_faces, source_normals = faces, normals
    same_mesh = (tables is not None and getattr(tables, "faces", None) is faces
                 and getattr(tables, "normals", None) is normals
                 and getattr(tables, "positions", None) is positions)
    seen = tables.materials_checked if same_mesh else None
    known_materials = (seen[2] if seen is not None and seen[0] is vertex_material
                       and seen[1] is face_material else 0)
    source_materials = vertex_material, face_material
    (positions, normals, vertex_material, faces, face_material, materials, lights, eye,
     q) = coerce_inputs(positions, normals, vertex_material, faces, face_material, materials,
                        lights, eye, q, same_mesh and tables.mesh_checked, known_materials)
    if same_mesh:
        tables.mesh_checked = True
        if not (known_materials and len(materials) >= known_materials):
            tables.materials_checked = source_materials + (len(materials),)
    max_depth = int(max_depth)
    if max_depth < 0 or max_depth > 127:
        raise ValueError("max_depth must be in 0..127 (face_depth is int8)")
    if tables is None:
        tables = refine_tables(positions, faces, normals)
        arrays = tuple(tables)
    else:
        arrays = _checked_tables(tables, positions, faces, source_faces)
    cones = getattr(tables, "cones", None)
    if (cones is not None and getattr(tables, "normals", None) is source_normals
            and getattr(tables, "faces", None) is source_faces):
        unit, (order, clusters) = tables.unit_normals, tables.clusters
    else:
        unit = unit_copy(normals)
        cones, (order, clusters) = face_cones(positions, unit, faces)
    n_f0 = faces.shape[0]
    budget = budget_triangles(n_f0)
    kind, vector, shininess, two_sided, scale, cos_thr = lighting_arrays(materials, lights, q)
    requested = 0
    # The parallel loops deal their chunks out by thread count (_interleaved; any count gives
    # the same result).
    threads = np.int64(numba.get_num_threads())
    t_first = t_refined = time.perf_counter()
    if max_depth > 0 and len(kind):
        cluster_material = _cached_cluster_materials(tables, source_materials[1], order,
                                                     face_material, len(clusters))
        args = (cones, order, clusters, cluster_material, positions, unit, faces,
                face_material, kind, vector, shininess, two_sided, scale, cos_thr, eye, q)
        if n_f0 >= PARALLEL_MIN_FACES:
            first_request, first_model, first_state, requested = _first_requests(*args,
                                                                                 threads)
        else:
            first_request, first_model, first_state, requested = _first_serial(*args)
        t_refined = time.perf_counter()
    ticks = np.zeros(len(PHASES), np.int64)
    if not requested:
        # Nothing to refine: the input as it is.
        stats = dict(split_2=0, split_3=0, split_4=0, interior=0, depth_reached=0,
                     vertices_added=0, triangles_out=n_f0, split_capped=False,
                     split_budget=budget, split_decisions=0, split_inherited=0,
                     split_phases_ms=_phases_ms(t_start, t_first, t_refined, t_refined, ticks))
        return SplitResult(positions, normals, vertex_material, faces,
                           np.arange(n_f0, dtype=np.int32), np.zeros(n_f0, np.int8),
                           np.zeros(n_f0, np.int8), stats)
    (all_p, all_n, all_m, out_faces, parent, cls, depth, counts, n_new, depth_reached, capped,
     decided, inherited) = _refine(
        positions, normals, unit, vertex_material, faces, face_material, *arrays,
        first_request, first_model, first_state, kind, vector, shininess, two_sided, scale,
        cos_thr, eye, q, np.int64(max_depth), np.int64(budget), threads, ticks)
    t_end = time.perf_counter()
    stats = dict(split_2=int(counts[2]), split_3=int(counts[3]), split_4=int(counts[4]),
                 interior=0, depth_reached=int(depth_reached), vertices_added=int(n_new),
                 triangles_out=len(out_faces), split_capped=bool(capped), split_budget=budget,
                 split_decisions=int(decided), split_inherited=int(inherited))
    stats["split_phases_ms"] = _phases_ms(t_start, t_first, t_refined, t_end, ticks)
    return SplitResult(all_p, all_n, all_m, out_faces, parent, cls, depth, stats)


def _cached_cluster_materials(tables, source, order, face_material, n_clusters):
    """cluster_materials for this split, kept on the tables for the face_material array given
    (source; its clusters are the tables' own) so later frames skip the O(F) gather."""
    kept = getattr(tables, "cluster_material", None)
    if kept is not None and kept[0] is source and kept[1] is order:
        return kept[2]
    out = cluster_materials(order, face_material, n_clusters)
    if (isinstance(tables, RefineTables) and tables.clusters is not None
            and order is tables.clusters[0]):
        tables.cluster_material = (source, order, out)
    return out


@njit
def cluster_materials(order, face_material, n_clusters):
    """(n_clusters,) int32: the material of the faces order[c * CLUSTER:(c + 1) * CLUSTER] where
    they all have one, else -1."""
    out = np.empty(n_clusters, np.int32)
    n = order.shape[0]
    for c in range(n_clusters):
        first = c * CLUSTER
        m = face_material[order[first]] if first < n else -1
        for i in range(first + 1, min(first + CLUSTER, n)):
            if face_material[order[i]] != m:
                m = -1
        out[c] = m
    return out


def _phases_ms(t_start, t_first, t_refined, t_end, ticks):
    """{phase: ms} of one split (README "Stats JSON"): first_pass (the first pass's bounds and
    estimates over every input face), PHASES (the refinement's cycles per phase, scaled to its
    wall time; None where the CPU has no cycle counter) and glue (the checks and conversions
    around the kernels)."""
    refine_ms = (t_end - t_refined) * 1e3
    counts = ticks.tolist()  # (Python ints: each numpy scalar operation costs more)
    total = sum(counts)
    out = {"first_pass": (t_refined - t_first) * 1e3}
    for name, count in zip(PHASES, counts):
        out[name] = (refine_ms * count / total if total > 0 else
                     (0.0 if refine_ms == 0.0 else None))
    out["glue"] = (t_first - t_start) * 1e3
    return out
