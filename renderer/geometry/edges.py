"""The mesh edge table: every undirected edge once, and the edge behind each side of each face.

faces (F, 3) int32; side k of face f joins v_k and v_{(k+1) % 3}. An undirected edge is
(lo, hi) = (min, max) of its endpoints, and tables list edges sorted by (lo, hi). The split
(highlight/) and uniform subdivision (subdivide.py) read this table; the mesh checks at load
(mesh.closure) sort its keys (edge_key) instead, which needs less memory and no kernel.
"""
import numpy as np

from ..jit import njit


def mesh_edges(faces, n_vertices):
    """The unique undirected edges of a mesh, validated.

    faces (F, 3) int, indices < n_vertices. Returns edge_lo (E,) int32 and edge_hi (E,) int32,
    the lower and higher vertex index of each edge, sorted by (lo, hi), and face_edge (F, 3)
    int32, the edge of side k (v_k -> v_{k+1}) of face f. It depends on the faces only, so it
    can be computed once per mesh and reused for every view."""
    faces = np.ascontiguousarray(faces, np.int32).reshape(-1, 3)
    n_vertices = int(n_vertices)
    if faces.size and (faces.min() < 0 or faces.max() >= n_vertices):
        raise ValueError("faces index a vertex out of range")
    return unique_edges(faces, n_vertices)


def edge_key(a, b, n_vertices):
    """int64 key of the undirected edge (a, b) (int64 arrays): lo * n_vertices + hi, so sorted
    keys list edges in mesh_edges' order (n_vertices^2 < 2^63 for any mesh that fits in
    memory). One 1-D sort of keys counts edge uses for a fraction of a table's memory."""
    return np.minimum(a, b) * n_vertices + np.maximum(a, b)


def checked_edges(edges, faces, n_vertices):
    """edges as the kernels take them (three int32 arrays), or ValueError where it cannot be
    mesh_edges(faces, n_vertices): shapes, then one O(F + E) pass over indices and endpoints."""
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
        reason = ("an index is out of range", "a face's edge has other endpoints")[why - 1]
        raise ValueError("edges do not belong to these faces (not mesh_edges(faces, n_vertices): "
                         + reason + ")")
    return edge_lo, edge_hi, face_edge


@njit
def unique_edges(faces, n_vertices):
    """mesh_edges without the checks, for callers whose faces are valid (the split's passes).

    A counting sort on the lower index, then a sort of each bucket; a few faces among many
    vertices are first renumbered 0..U-1 in index order (which keeps the order of the edges),
    so the work is O(F + U), not O(V)."""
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
    """unique_edges by a counting sort over all n_vertices buckets."""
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
            bucket_other = other[s:t].copy()
            bucket_half = half[s:t].copy()
            for i in range(t - s):  # (a loop: a slice copy compiles Numba's shape-error formatting)
                other[s + i] = bucket_other[order[i]]
                half[s + i] = bucket_half[order[i]]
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
    """0 if every index is in range and side k of every face f joins v_k and v_{k+1}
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


def edge_faces(face_edge, n_edges):
    """(start (E + 1,) int32, faces (3F,) int32): the faces beside each edge of face_edge
    (F, 3), as compressed rows: edge e's faces are faces[start[e]:start[e + 1]], in face order
    (a face using an edge twice is listed twice)."""
    flat = np.ascontiguousarray(face_edge, np.int32).reshape(-1)
    order = np.argsort(flat, kind="stable")
    start = np.zeros(int(n_edges) + 1, np.int64)
    np.cumsum(np.bincount(flat, minlength=int(n_edges)), out=start[1:])
    return start.astype(np.int32), (order // 3).astype(np.int32)
