"""Slow, plain-numpy twins of the mesh code (welding, smooth normals, the edge table, edge
defects and parts) and the mesh measurements the tests check results with."""
from collections import Counter

import numpy as np


def triangle_areas(positions, faces):
    """(F,) float64 area of each face."""
    p = positions[faces]
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)


def edge_use_counts(faces):
    """dict (lo, hi) -> number of faces using that undirected edge."""
    counts = {}
    for f in faces:
        for k in range(3):
            a, b = int(f[k]), int(f[(k + 1) % 3])
            key = (min(a, b), max(a, b))
            counts[key] = counts.get(key, 0) + 1
    return counts


def edges(faces, n_vertices):
    """Twin of the mesh edge table (mesh_edges): np.unique over the canonical edge keys
    lo * n_vertices + hi. Returns edge_lo, edge_hi (E,) int32 sorted by (lo, hi), and
    face_edge (F, 3) int32, the edge of v_k -> v_k+1."""
    a = faces.astype(np.int64)
    b = np.roll(a, -1, axis=1)
    key = np.minimum(a, b) * n_vertices + np.maximum(a, b)
    unique, inverse = np.unique(key.ravel(), return_inverse=True)
    return ((unique // n_vertices).astype(np.int32), (unique % n_vertices).astype(np.int32),
            inverse.reshape(-1, 3).astype(np.int32))


def edge_defects(faces):
    """(open edges: undirected edges used by one face, non-manifold edges: used by more than 2
    faces, inconsistently wound edges: directed edges used more than once), by counting every
    edge (twin of geometry.mesh.closure's counts, faces given in position ids)."""
    directed = Counter((int(f[k]), int(f[(k + 1) % 3])) for f in faces for k in range(3))
    undirected = Counter(tuple(sorted(e)) for e in directed.elements())
    return (sum(c == 1 for c in undirected.values()), sum(c > 2 for c in undirected.values()),
            sum(c > 1 for c in directed.values()))


def part_labels(a, b, n):
    """Twin of geometry.mesh.part_labels: (labels (n,), count) by breadth-first search from each
    unvisited node in index order."""
    neighbours = [[] for _ in range(n)]
    for x, y in zip(a, b):
        neighbours[x].append(y)
        neighbours[y].append(x)
    labels = np.full(n, -1)
    count = 0
    for v in range(n):
        if labels[v] >= 0:
            continue
        labels[v] = count
        queue = [v]
        while queue:
            x = queue.pop()
            for y in neighbours[x]:
                if labels[y] < 0:
                    labels[y] = count
                    queue.append(y)
        count += 1
    return labels, count


def part_volumes(positions, faces):
    """Signed volume of each edge-connected part of a closed mesh (faces over welded positions),
    parts numbered as part_labels numbers faces: the divergence theorem summed per part with
    np.linalg.det of (p0, p1, p2) / 6, no centring."""
    sides = {}
    for f, face in enumerate(faces):
        for k in range(3):
            sides.setdefault(tuple(sorted((int(face[k]), int(face[(k + 1) % 3])))), []).append(f)
    pairs = [fs for fs in sides.values() if len(fs) == 2]
    labels, count = part_labels([p[0] for p in pairs], [p[1] for p in pairs], len(faces))
    volume = np.zeros(count)
    for f, face in enumerate(faces):
        volume[labels[f]] += np.linalg.det(positions[face]) / 6.0
    return volume


def weld(positions, normals, faces):
    """Twin of geometry.mesh.weld: np.unique over (position, normal) rows. Returns positions,
    normals and faces re-indexed to the unique rows."""
    unique, inverse = np.unique(np.concatenate([positions, normals], axis=1), axis=0,
                                return_inverse=True)
    return unique[:, :3], unique[:, 3:], inverse.reshape(-1)[faces]


def smooth_normals(positions, faces, face_normals):
    """Twin of geometry.mesh.smooth_normals given its face normals (F, 3): (V, 3) angle-weighted
    sums, not normalized, over positions merged by exact equality; added corner by corner with
    np.add.at, the order whose bits the library's sum keeps."""
    unique, merged = np.unique(positions, axis=0, return_inverse=True)
    merged = merged.reshape(-1)
    acc = np.zeros((len(unique), 3))
    for corner in range(3):
        a = positions[faces[:, corner]]
        b = positions[faces[:, (corner + 1) % 3]] - a
        c = positions[faces[:, (corner + 2) % 3]] - a
        angle = np.arctan2(np.linalg.norm(np.cross(b, c), axis=1), np.einsum("ij,ij->i", b, c))
        np.add.at(acc, merged[faces[:, corner]], face_normals * angle[:, None])
    return acc[merged]


def fetch_order(faces, vertex_count):
    """geometry.mesh.fetch_order by a walk over the corners: each vertex takes the next new
    number where a face first uses it."""
    renumbered = [-1] * vertex_count
    order = []
    for v in np.asarray(faces).reshape(-1).tolist():
        if renumbered[v] < 0:
            renumbered[v] = len(order)
            order.append(v)
    return np.array(order, np.int64), np.array(renumbered)[np.asarray(faces)]
