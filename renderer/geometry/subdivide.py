"""Uniform 1-to-4 midpoint subdivision: the honest baseline for the adaptive split.

Adaptive Gouraud adds triangles only where the highlight needs them; the obvious alternative is
to add them everywhere. `uniform_subdivide` does that with the same budget: it splits every
triangle into four (three edge midpoints joined) k times, with k chosen so the triangle count is
closest to a target (in the benchmark: the adaptive mesh's count). It is view-independent
preprocessing, done once per mesh in plain numpy; the benchmark times it apart and leaves it out
of render times.
"""
import numpy as np

from ..kernels.lighting import unit_rows
from .edges import mesh_edges
from .mesh import fetch_order


def subdivision_levels(n_faces, target_triangles):
    """k >= 0 minimizing |n_faces * 4^k - target_triangles| (ties: the smaller k)."""
    if n_faces <= 0:
        return 0
    k = 0
    # The count grows 4x per level, so once it passes the target the next level is only worse.
    while n_faces * 4 ** k < target_triangles:
        below = target_triangles - n_faces * 4 ** k
        above = n_faces * 4 ** (k + 1) - target_triangles
        if above >= below:
            break
        k += 1
    return k


def subdivide_once(world):
    """One 1-to-4 midpoint subdivision of a WorldMesh (types.WorldMesh).

    Every undirected edge (by vertex index) gets one new vertex, shared by both faces that use
    it, so the result has no T-junctions and no cracks: V' = V + E, F' = 4 F.
    New positions are edge midpoints (so the pieces tile each parent exactly and the area is
    kept); new normals are unit(N_a + N_b), the mean direction of the endpoint normals, or N_a
    where those are antiparallel. Materials: the edge's first vertex's; each piece keeps its
    parent's face material. Winding is kept: parent (a, b, c) with midpoints ab, bc, ca gives
    (a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca)."""
    from ..types import WorldMesh

    faces = np.asarray(world.faces, np.int64)
    n_vertices = len(world.positions)
    # Sides ab, bc, ca of each face are its edges 0, 1, 2 in the table.
    edge_lo, edge_hi, face_edge = mesh_edges(faces, n_vertices)
    # (a + b) * 0.5 is commutative in IEEE arithmetic, so two faces that list the same position
    # pair under different vertex indices (a seam) still get bitwise identical midpoints.
    positions = world.positions
    normals = world.normals
    mid_positions = (positions[edge_lo] + positions[edge_hi]) * 0.5
    mid_normals = unit_rows(normals[edge_lo] + normals[edge_hi], normals[edge_lo])

    mid = n_vertices + face_edge.astype(np.int64)   # vertex index of midpoints ab, bc, ca
    va, vb, vc = faces[:, 0], faces[:, 1], faces[:, 2]
    ab, bc, ca = mid[:, 0], mid[:, 1], mid[:, 2]
    new_faces = np.stack([np.stack([va, ab, ca], 1), np.stack([ab, vb, bc], 1),
                          np.stack([ca, bc, vc], 1), np.stack([ab, bc, ca], 1)], axis=1)
    return WorldMesh(np.concatenate([positions, mid_positions]),
                     np.concatenate([normals, mid_normals]),
                     new_faces.reshape(-1, 3).astype(np.int32),
                     np.concatenate([world.vertex_material,
                                     world.vertex_material[edge_lo]]).astype(np.int32),
                     np.repeat(np.asarray(world.face_material, np.int32), 4))


def uniform_subdivide(world, target_triangles):
    """(WorldMesh, k): `world` subdivided 1-to-4 k times, k >= 0 chosen so the face count
    F * 4^k is closest to target_triangles (see subdivision_levels). k = 0 returns `world`."""
    k = subdivision_levels(len(world.faces), int(target_triangles))
    for _ in range(k):
        world = subdivide_once(world)
    if k:
        # The midpoints come per edge, after their parents' vertices: renumber the vertices in
        # the order the faces use them, as a loaded mesh's are (mesh.fetch_order).
        order, faces = fetch_order(world.faces, len(world.positions))
        world = world._replace(positions=world.positions[order], normals=world.normals[order],
                               faces=faces, vertex_material=world.vertex_material[order])
    return world, k
