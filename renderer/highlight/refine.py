"""Conforming highlight refinement: split faces until Gouraud's specular error over each is <= q.

Method (issue 12, replacing split_adaptive's per-edge sampling):
- A face whose estimated error anywhere over it exceeds q (refine_error.face_error) requests all
  three of its edges; an edge splits if any face beside it requests it, so both sides always
  agree and no T-junction forms. A face then becomes 2, 3 or 4 pieces by how many of its
  edges split (two: the quadrilateral is cut along its shorter diagonal). Up to max_depth
  passes, each deciding on the previous pass's pieces only (a face left whole sees the same
  data next pass, so its answer would not change); a request may still split an older
  neighbour, whose pieces then join the next pass.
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
import numpy as np
from numba import prange

from ..jit import njit, njit_inline, njit_parallel
from ..kernels.lighting import unit3
from .refine_error import face_error, lighting_arrays
from ..geometry.edges import mesh_edges
from ..types import SplitResult
from .common import coerce_inputs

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

# A pass decides in parallel from this many faces up (waking the threads costs ~50-80 us on
# the 2-core machine, more than deciding a few thousand rejected faces serially).
PARALLEL_MIN_FACES = 8192
REQUEST_CHUNK = 1024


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
    """refine_tables' result: the tuple (position_id, edge_p0, edge_p1, face_edge), remembering
    the faces array it was built from, so a split given the same array skips the O(F) check."""

    def __new__(cls, arrays, faces):
        self = super().__new__(cls, arrays)
        self.faces = faces
        return self


def refine_tables(positions, faces):
    """(position_id (V,) int32, edge_p0 (E,) int32, edge_p1 (E,) int32, face_edge (F, 3) int32):
    vertices with equal positions share a position id; the geometric edges are mesh_edges of
    the faces in position ids (edge k of face f joins the ids of v_k and v_{k+1})."""
    source = faces
    positions = np.ascontiguousarray(positions, np.float64).reshape(-1, 3)
    faces = np.ascontiguousarray(faces, np.int32).reshape(-1, 3)
    if len(positions) == 0:
        return RefineTables((np.zeros(0, np.int32),) + mesh_edges(faces, 0), source)
    # + 0.0 turns -0.0 into 0.0, so equal values weld whatever their sign bit.
    _, position_id = np.unique(positions + 0.0, axis=0, return_inverse=True)
    position_id = np.ascontiguousarray(position_id.reshape(-1), np.int32)
    edge_p0, edge_p1, face_edge = mesh_edges(position_id[faces], int(position_id.max()) + 1)
    return RefineTables((position_id, edge_p0, edge_p1, face_edge), source)


def _checked_tables(tables, positions, faces, source_faces=None):
    """The tables as int32 arrays, checked against positions and faces (source_faces: the faces
    argument as given; the face check is skipped where the tables were built from it)."""
    try:
        position_id, edge_p0, edge_p1, face_edge = (np.ascontiguousarray(x, np.int32)
                                                    for x in tables)
    except (TypeError, ValueError):
        raise ValueError("tables must be refine_tables(positions, faces)") from None
    n_e = len(edge_p0)
    if (position_id.shape != (len(positions),) or edge_p1.shape != (n_e,)
            or face_edge.shape != (len(faces), 3)):
        raise ValueError("tables do not belong to these positions and faces")
    built_from_these = source_faces is not None and getattr(tables, "faces", None) is source_faces
    if not built_from_these and _tables_mismatch(faces, position_id, edge_p0, edge_p1,
                                                 face_edge):
        raise ValueError("tables do not belong to these faces (not refine_tables(positions, "
                         "faces))")
    return position_id, edge_p0, edge_p1, face_edge


@njit
def _tables_mismatch(faces, position_id, edge_p0, edge_p1, face_edge):
    """True unless every face's edge k joins the position ids of v_k and v_{k+1}."""
    n_e = edge_p0.shape[0]
    n_v = position_id.shape[0]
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
def _request_range(lo, hi, fv, froot, face_material, vp, vn, light_kind, light_vector,
                   shininess, two_sided, scale, cos_thr, eye, q, out):
    """out[lo:hi]: whether face record f requests its edges (estimated error > q)."""
    for f in range(lo, hi):
        out[f] = face_error(vp, vn, fv[f, 0], fv[f, 1], fv[f, 2], face_material[froot[f]],
                            light_kind, light_vector, shininess, two_sided, scale, cos_thr,
                            eye, q) > q


@njit_parallel
def _requests_parallel(lo, hi, fv, froot, face_material, vp, vn, light_kind, light_vector,
                       shininess, two_sided, scale, cos_thr, eye, q, out):
    """_request_range in parallel over chunks of faces (one call per chunk: passing the arrays
    per face would count references on every call)."""
    n_chunks = (hi - lo + REQUEST_CHUNK - 1) // REQUEST_CHUNK
    for c in prange(n_chunks):
        start = lo + c * REQUEST_CHUNK
        _request_range(start, min(start + REQUEST_CHUNK, hi), fv, froot, face_material, vp, vn,
                       light_kind, light_vector, shininess, two_sided, scale, cos_thr, eye, q,
                       out)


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
def _refine(positions, unit_normals, vertex_material, faces, face_material, position_id,
            edge_p0, edge_p1, face_edge, light_kind, light_vector, shininess, two_sided, scale,
            cos_thr, eye, q, max_depth, budget):
    """The whole multi-pass refinement (module docstring) in arrays grown before each pass.
    Returns the vertex arrays, the leaf faces grouped by input face, their class and depth,
    depth_reached and whether the budget stopped it."""
    n_v0 = positions.shape[0]
    n_f0 = faces.shape[0]
    n_e0 = edge_p0.shape[0]
    # Arrays start at the input's size and grow before a pass to what it can make (a pass of
    # A new triangles from D dying faces over S split edges adds <= A vertices, A + D face
    # records and 2 S + A edges): memory and page faults in proportion to the output, not
    # the budget.
    cap_v = n_v0 + 16
    cap_f = n_f0 + 16
    cap_e = n_e0 + 16
    # Vertices: position, Phong normal, material, position id.
    vp = np.empty((cap_v, 3))
    vn = np.empty((cap_v, 3))
    vm = np.empty(cap_v, np.int32)
    vid = np.empty(cap_v, np.int32)
    vfall = np.empty(cap_v, np.int32)  # where a cancelling Phong normal takes its normal from
    n_pid = 0
    for v in range(n_v0):
        for c in range(3):
            vp[v, c] = positions[v, c]
            vn[v, c] = unit_normals[v, c]
        vm[v] = vertex_material[v]
        vid[v] = position_id[v]
        n_pid = max(n_pid, position_id[v] + 1)
    n_v = n_v0
    # Face records: vertices, geometric edges, input face, class, depth, replaced by pieces.
    fv = np.empty((cap_f, 3), np.int32)
    fe = np.empty((cap_f, 3), np.int32)
    froot = np.empty(cap_f, np.int32)
    fcls = np.empty(cap_f, np.int8)
    fdep = np.empty(cap_f, np.int8)
    dead = np.empty(cap_f, np.bool_)
    request = np.empty(cap_f, np.bool_)
    for f in range(n_f0):
        for k in range(3):
            fv[f, k] = faces[f, k]
            fe[f, k] = face_edge[f, k]
        froot[f] = f
        fcls[f] = 0
        fdep[f] = 0
        dead[f] = False
    n_f = n_f0
    # Geometric edges: end ids, split state (0 whole, 1 requested, 2 split), midpoint id,
    # halves at the p0 and p1 ends, and two slots (lower vertex, higher vertex, midpoint
    # vertex) so the faces on one side of a crease share their midpoint vertex.
    e0 = np.empty(cap_e, np.int32)
    e1 = np.empty(cap_e, np.int32)
    esplit = np.zeros(cap_e, np.int8)
    emid = np.empty(cap_e, np.int32)
    ehalf = np.empty((cap_e, 2), np.int32)
    eslot = np.empty((cap_e, 6), np.int32)
    for e in range(n_e0):
        e0[e] = edge_p0[e]
        e1[e] = edge_p1[e]
    n_e = n_e0

    mids = np.empty(3, np.int32)    # per split face: vertex on edge k, or -1
    half_a = np.empty(3, np.int32)  # half of edge k at v_k
    half_b = np.empty(3, np.int32)  # half of edge k at v_{k+1}
    leaves = n_f0
    lo = 0
    hi = n_f0
    depth_reached = 0
    capped = False
    for level in range(1, max_depth + 1):
        # Decide: which faces of the last pass request their edges.
        if hi - lo >= PARALLEL_MIN_FACES:
            _requests_parallel(lo, hi, fv, froot, face_material, vp, vn, light_kind,
                               light_vector, shininess, two_sided, scale, cos_thr, eye, q,
                               request)
        else:
            _request_range(lo, hi, fv, froot, face_material, vp, vn, light_kind,
                           light_vector, shininess, two_sided, scale, cos_thr, eye, q,
                           request)
        n_split_edges = 0
        for f in range(lo, hi):
            if request[f]:
                for k in range(3):
                    e = fe[f, k]
                    if esplit[e] == 0:
                        esplit[e] = 1
                        n_split_edges += 1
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
        need_v = n_v + added
        vp = _grown2(vp, need_v, n_v)
        vn = _grown2(vn, need_v, n_v)
        vm = _grown1(vm, need_v, n_v)
        vid = _grown1(vid, need_v, n_v)
        vfall = _grown1(vfall, need_v, n_v)
        need_f = n_f + added + dying
        fv = _grown2(fv, need_f, n_f)
        fe = _grown2(fe, need_f, n_f)
        froot = _grown1(froot, need_f, n_f)
        fcls = _grown1(fcls, need_f, n_f)
        fdep = _grown1(fdep, need_f, n_f)
        dead = _grown1(dead, need_f, n_f)
        request = _grown1(request, need_f, n_f)
        need_e = n_e + 2 * n_split_edges + added
        e0 = _grown1(e0, need_e, n_e)
        e1 = _grown1(e1, need_e, n_e)
        esplit = _grown1(esplit, need_e, n_e)
        emid = _grown1(emid, need_e, n_e)
        ehalf = _grown2(ehalf, need_e, n_e)
        eslot = _grown2(eslot, need_e, n_e)

        # Split the requested edges: a midpoint id and two halves each, in face order.
        for f in range(lo, hi):
            if not request[f]:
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

        # Replace every face with a split edge by its pieces.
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
                small = min(a, b)
                large = max(a, b)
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
                    at_a = 0 if a < b else 1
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
        lo = n_f_before
        hi = n_f
        depth_reached = level

    # Leaves, grouped by input face in order (a counting sort keeps creation order within).
    start = np.zeros(n_f0 + 1, np.int64)
    for f in range(n_f):
        if not dead[f]:
            start[froot[f] + 1] += 1
    for i in range(n_f0):
        start[i + 1] += start[i]
    n_out = start[n_f0]
    out_faces = np.empty((n_out, 3), np.int32)
    out_parent = np.empty(n_out, np.int32)
    out_class = np.empty(n_out, np.int8)
    out_depth = np.empty(n_out, np.int8)
    for f in range(n_f):
        if dead[f]:
            continue
        o = start[froot[f]]
        start[froot[f]] += 1
        out_faces[o, 0] = fv[f, 0]
        out_faces[o, 1] = fv[f, 1]
        out_faces[o, 2] = fv[f, 2]
        out_parent[o] = froot[f]
        out_class[o] = fcls[f]
        out_depth[o] = fdep[f]
    # Shading normals of the new vertices: unit(nt); where nt cancels (antiparallel ends),
    # the lower endpoint's.
    out_normals = np.empty((n_v - n_v0, 3))
    for v in range(n_v0, n_v):
        x, y, z = unit3(vn[v, 0], vn[v, 1], vn[v, 2])
        if x == 0.0 and y == 0.0 and z == 0.0:
            w = vfall[v]
            if w < n_v0:
                x, y, z = unit_normals[w, 0], unit_normals[w, 1], unit_normals[w, 2]
            else:
                w -= n_v0
                x, y, z = out_normals[w, 0], out_normals[w, 1], out_normals[w, 2]
        out_normals[v - n_v0, 0] = x
        out_normals[v - n_v0, 1] = y
        out_normals[v - n_v0, 2] = z
    return (vp[:n_v].copy(), out_normals, vm[:n_v].copy(), out_faces, out_parent, out_class,
            out_depth, depth_reached, capped)


@njit
def _grown1(a, need, used):
    """a, or a copy of its first `used` rows in a larger array, with room for `need` rows."""
    if a.shape[0] >= need:
        return a
    b = np.empty(max(need, 2 * a.shape[0]), a.dtype)
    b[:used] = a[:used]
    return b


@njit
def _grown2(a, need, used):
    """_grown1 for (N, k) arrays."""
    if a.shape[0] >= need:
        return a
    b = np.empty((max(need, 2 * a.shape[0]), a.shape[1]), a.dtype)
    b[:used] = a[:used]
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


@njit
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


@njit
def _unit_normals(normals):
    out = np.empty_like(normals)
    for i in range(normals.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = unit3(normals[i, 0], normals[i, 1], normals[i, 2])
    return out


# ---------------------------------------------------------------------------------------------
# Python wrapper
# ---------------------------------------------------------------------------------------------

def split_refine(positions, normals, vertex_material, faces, face_material, materials, lights,
                 eye, q, max_depth=DEFAULT_REFINE_DEPTH, *, edges=None, tables=None) -> SplitResult:
    """Conforming refinement where Gouraud's specular error over a face exceeds q (module
    docstring); the same inputs and SplitResult as split_adaptive. tables: refine_tables(
    positions, faces) if already known (view-independent); checked, a mismatch raises
    ValueError. edges: accepted for split_adaptive's signature and not used (the refinement
    keys edges by welded positions, which tables holds). stats adds split_capped and
    split_budget (cap_warning words a capped run)."""
    source_faces = faces
    (positions, normals, vertex_material, faces, face_material, materials, lights, eye,
     q) = coerce_inputs(positions, normals, vertex_material, faces, face_material, materials, lights,
                  eye, q)
    max_depth = int(max_depth)
    if max_depth < 0 or max_depth > 127:
        raise ValueError("max_depth must be in 0..127 (face_depth is int8)")
    tables = (refine_tables(positions, faces) if tables is None
              else _checked_tables(tables, positions, faces, source_faces))
    n_v0, n_f0 = positions.shape[0], faces.shape[0]
    budget = budget_triangles(n_f0)
    unit = _unit_normals(normals)
    kind, vector, shininess, two_sided, scale, cos_thr = lighting_arrays(materials, lights, q)
    (vp, vn, vm, out_faces, parent, cls, depth, depth_reached, capped) = _refine(
        positions, unit, vertex_material, faces, face_material, *tables, kind, vector,
        shininess, two_sided, scale, cos_thr, eye, q, np.int64(max_depth), np.int64(budget))
    out_normals = np.concatenate([normals, vn])
    first = np.zeros(n_f0, np.int8)
    first[parent] = cls
    counts = np.bincount(first, minlength=5)
    stats = dict(split_2=int(counts[2]), split_3=int(counts[3]), split_4=int(counts[4]),
                 interior=0, depth_reached=int(depth_reached), vertices_added=len(vp) - n_v0,
                 triangles_out=len(out_faces), split_capped=bool(capped), split_budget=budget)
    return SplitResult(vp, out_normals, vm, out_faces, parent, cls, depth, stats)
