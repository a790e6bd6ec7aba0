"""The adaptive split's driver: passes over the pieces the previous pass made, the growing vertex
store, and the SplitResult (the decisions are adaptive.py's, the pre-filters filters.py's)."""
import numpy as np

from ..geometry.edges import checked_edges, unique_edges
from ..kernels.lighting import unit3_rows
from ..types import SplitResult
from .adaptive import decide_edges, decide_interior, edge_points, interior_points
from .common import DEFAULT_MAX_DEPTH, coerce_inputs, threads_for
from .filters import classify_faces, edge_candidates, split_thresholds, vertex_halfways
from .pieces import merge_pieces, pieces


class _VertexStore:
    """Positions, unit normals and materials of the growing vertex set, with room to append
    (amortised doubling), so a pass does not copy every vertex to add a few."""

    def __init__(self, positions, normals, material, extra):
        n, cap = positions.shape[0], positions.shape[0] + max(extra, 64)
        self.n = n
        self.positions = np.empty((cap, 3), np.float64)
        self.positions[:n] = positions
        self.normals = np.empty((cap, 3), np.float64)
        with threads_for(n, 5):
            unit3_rows(normals, self.normals[:n])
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
    keep, and decide_edges would decide the same again (same edge, same data): it is skipped.
    Returns (face_split (A,) int8: 0 whole, 1-3 split edges, 4 interior vertex;
    edge_vertex (E,) int32: the vertex on each edge or -1; centre (A,) int32 or -1), or None
    when nothing splits."""
    edge_lo, edge_hi, face_edge = edges
    positions, normals, material = store.views()
    n_v = positions.shape[0]

    # Decide per unique edge: the filter, then decide_edges on the candidates.
    candidate = np.empty(edge_lo.shape[0], np.bool_)
    # Per-edge cost: a coarse test (whole mesh), or the fine one with its error bound (new edges).
    with threads_for(edge_lo.shape[0], 40 if vertex_h.shape[0] else 150):
        edge_candidates(edge_lo, edge_hi, n_old, positions, normals, material, materials,
                        lights, eye, q, thresholds, vertex_h, candidate)
    cand = np.flatnonzero(candidate)
    split_t = np.full(edge_lo.shape[0], -1.0)
    split_edges = np.zeros(0, np.int32)
    if cand.size:
        cand_t = np.empty(cand.size)
        with threads_for(cand.size, 2500):
            decide_edges(edge_lo[cand], edge_hi[cand], positions, normals, material, materials,
                         lights, eye, q, cand_t, np.empty(cand.size))
        split_t[cand] = cand_t
        split_edges = cand[cand_t > 0.0].astype(np.int32)

    # Decide per face: split edges, or an interior peak (the filter, then decide_interior).
    face_split = np.empty(act_faces.shape[0], np.int8)
    with threads_for(act_faces.shape[0], 40):
        classify_faces(act_faces, face_edge, split_t, positions, normals, act_material,
                       materials, lights, eye, vertex_h, face_split)
    cand_faces = np.flatnonzero(face_split < 0)
    cand_rows, cand_material = act_faces[cand_faces], act_material[cand_faces]
    weights = np.empty((cand_faces.size, 3))
    if cand_faces.size:
        with threads_for(cand_faces.size, 300):
            decide_interior(cand_rows, np.zeros(cand_faces.size, np.bool_), positions, normals,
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
    with threads_for(n_edge_new + n_centre_new, 60):
        if n_edge_new:
            edge_points(edge_lo, edge_hi, split_t, split_edges, positions, normals, material,
                        new_positions[:n_edge_new], new_normals[:n_edge_new],
                        new_material[:n_edge_new])
        if n_centre_new:
            interior_points(cand_rows, weights, interior_local, positions, normals,
                            cand_material, new_positions[n_edge_new:],
                            new_normals[n_edge_new:], new_material[n_edge_new:])
    edge_vertex = np.full(edge_lo.shape[0], -1, np.int32)
    edge_vertex[split_edges] = n_v + np.arange(n_edge_new, dtype=np.int32)
    centre = np.full(act_faces.shape[0], -1, np.int32)
    centre[cand_faces[has_centre]] = n_v + n_edge_new + np.arange(n_centre_new, dtype=np.int32)
    return face_split, edge_vertex, centre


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
    Only edges and faces the filters (edge_candidates, classify_faces) cannot rule out reach
    the decision kernels, so the result is the one deciding everything would give, bit for bit.
    The first pass keeps only the pieces of the faces it splits (few, on a large mesh); later
    passes work on those, and the whole faces are merged back in order at the end.
    edges: geometry.edges.mesh_edges(faces, len(positions)), if already known (it is
    view-independent); it is checked, and a mismatch raises ValueError.
    Shapes and units: common.py's conventions; q in units of the specular contribution."""
    (positions, normals, vertex_material, faces, face_material, materials, lights, eye,
     q) = coerce_inputs(positions, normals, vertex_material, faces, face_material, materials,
                        lights, eye, q)
    max_depth = int(max_depth)
    if max_depth < 0 or max_depth > 127:
        raise ValueError("max_depth must be in 0..127 (face_depth is int8)")
    n_v0, n_f0 = positions.shape[0], faces.shape[0]
    if edges is not None:
        edges = checked_edges(edges, faces, n_v0)
    if max_depth == 0 or n_f0 == 0:
        return _unsplit(positions, normals, vertex_material, faces)
    thresholds = np.empty((materials.shape[0], lights.shape[0]))
    split_thresholds(materials, lights, q, thresholds)
    store = _VertexStore(positions, normals, vertex_material, max(1024, n_v0 // 16))

    # Pass 1 over every face; keep the pieces of the faces that split.
    if edges is None:
        edges = unique_edges(faces, n_v0)
    vertex_h = np.empty((n_v0, lights.shape[0], 5))
    with threads_for(n_v0 * lights.shape[0], 20):
        vertex_halfways(positions, lights, eye, vertex_h)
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
    cur_faces, cur_parent, cur_class, cur_depth = pieces(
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
        act_edges = unique_edges(act_faces, store.n)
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
        cur_faces, cur_parent, cur_class, cur_depth = pieces(
            cur_faces, edge_point, centre_point, store.views()[0], cur_parent, cur_class,
            cur_depth, level)

    out_faces, out_parent, out_class, out_depth = merge_pieces(faces, cur_faces, cur_parent,
                                                               cur_class, cur_depth)
    out_positions, out_unit_normals, out_material = store.views()
    stats.update(depth_reached=depth_reached, vertices_added=store.n - n_v0,
                 triangles_out=out_faces.shape[0])
    return SplitResult(out_positions, np.concatenate([normals, out_unit_normals[n_v0:]]),
                       out_material, out_faces, out_parent, out_class, out_depth, stats)
