"""Uniform midpoint subdivision: counts, area, no T-junctions, winding, seams."""
import os

import numpy as np
import pytest

from gouraud.io.mesh_file import load_mesh
from gouraud.pipeline import WorldMesh
from gouraud.geometry.subdivide import subdivide_once, subdivision_levels, uniform_subdivide
from tests.conftest import SCENES
from tests.naive_mesh import edge_use_counts, triangle_areas
from tests.tolerances import FLOAT64_ATOL, SUBDIVIDE_AREA_RTOL

def world_from_file(name):
    mesh, _ = load_mesh(os.path.join(SCENES, "meshes", name))
    v, f = len(mesh.positions), len(mesh.faces)
    return WorldMesh(mesh.positions, mesh.normals, mesh.faces, np.zeros(v, np.int32),
                     np.zeros(f, np.int32))


@pytest.mark.parametrize("faces, target, k", [
    (120, 184, 0),         # 120 is 64 away, 480 is 296 away
    (120, 400, 1),
    (120, 300, 0),         # 120 and 480 are both 180 away: the smaller k
    (100, 1_000_000, 6),   # 409,600 (590,400 away) beats 1,638,400 (638,400 away)
    (120, 10, 0),
    (0, 1000, 0),
])
def test_levels_closest_to_target(faces, target, k):
    assert subdivision_levels(faces, target) == k


def test_counts_and_shared_midpoints():
    world = world_from_file("sphere_lowpoly.obj")
    n_edges = len(edge_use_counts(world.faces))
    once = subdivide_once(world)
    # One new vertex per undirected edge: shared edges are split once.
    assert len(once.positions) == len(world.positions) + n_edges
    assert len(once.faces) == 4 * len(world.faces)
    out, k = uniform_subdivide(world, 120 * 16)
    assert k == 2 and len(out.faces) == 120 * 4 ** 2
    assert out.faces.dtype == np.int32 and out.vertex_material.dtype == np.int32
    assert len(out.face_material) == len(out.faces)
    assert len(out.vertex_material) == len(out.positions)


def test_zero_levels_returns_input():
    world = world_from_file("sphere_lowpoly.obj")
    out, k = uniform_subdivide(world, 1)
    assert k == 0 and out is world


def test_uniform_subdivision_renumbers_vertices_in_first_use_order():
    world = world_from_file("torus_lowpoly.obj")
    out, k = uniform_subdivide(world, 16 * len(world.faces))
    assert k == 2
    twice = subdivide_once(subdivide_once(world))
    flat = out.faces.reshape(-1)
    _, first = np.unique(flat, return_index=True)
    np.testing.assert_array_equal(np.argsort(first), np.arange(len(out.positions)))
    # The same surface, face for face and corner for corner, only the vertices renumbered.
    for name in ("positions", "normals", "vertex_material"):
        np.testing.assert_array_equal(getattr(out, name)[out.faces],
                                      getattr(twice, name)[twice.faces])
    np.testing.assert_array_equal(out.face_material, twice.face_material)
    assert len(out.positions) == len(twice.positions)


def test_area_kept_per_parent():
    world = world_from_file("torus_lowpoly.obj")
    out = subdivide_once(world)
    # Pieces of parent i are rows 4i..4i+3 and tile it exactly (midpoints stay in its plane).
    pieces = triangle_areas(out.positions, out.faces).reshape(-1, 4).sum(axis=1)
    np.testing.assert_allclose(pieces, triangle_areas(world.positions, world.faces),
                               rtol=SUBDIVIDE_AREA_RTOL)


def test_closed_mesh_stays_closed_and_oriented():
    world = world_from_file("sphere_lowpoly.obj")
    assert set(edge_use_counts(world.faces).values()) == {2}
    out, _ = uniform_subdivide(world, 120 * 64)
    # Every edge has exactly two faces: a T-junction would leave edges with one.
    assert set(edge_use_counts(out.faces).values()) == {2}
    # Consistent winding: each directed edge appears once (its twin runs the other way).
    f = out.faces
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    assert len(np.unique(directed, axis=0)) == len(directed)


def test_midpoints_and_unit_normals():
    world = world_from_file("sphere_lowpoly.obj")
    out = subdivide_once(world)
    p = out.positions
    a, b, c = (out.faces[3::4, i] for i in range(3))      # the centre piece (ab, bc, ca)
    parents = world.faces
    np.testing.assert_array_equal(p[a], (world.positions[parents[:, 0]] +
                                         world.positions[parents[:, 1]]) * 0.5)
    np.testing.assert_array_equal(p[c], (world.positions[parents[:, 2]] +
                                         world.positions[parents[:, 0]]) * 0.5)
    np.testing.assert_allclose(np.linalg.norm(out.normals, axis=1), 1.0, atol=FLOAT64_ATOL)
    expected = world.normals[parents[:, 1]] + world.normals[parents[:, 2]]
    expected /= np.linalg.norm(expected, axis=1, keepdims=True)
    np.testing.assert_allclose(out.normals[b], expected, atol=FLOAT64_ATOL)


def test_seam_with_split_indices_has_no_crack():
    # Two triangles share the edge (1,0,0)-(0,1,0) by position but through different vertex
    # indices (as at a UV seam); both must put the midpoint at bitwise the same place.
    positions = np.array([[1.0, 0, 0], [0.0, 1, 0], [0.0, 0, 0],
                          [0.0, 1, 0], [1.0, 0, 0], [1.0, 1, 0]]) * 0.3
    normals = np.tile([0.0, 0.0, 1.0], (6, 1))
    faces = np.array([[0, 1, 2], [3, 4, 5]], np.int32)
    world = WorldMesh(positions, normals, faces, np.zeros(6, np.int32), np.zeros(2, np.int32))
    out = subdivide_once(world)
    mid_first = out.positions[out.faces[0, 1]]   # piece (a, ab, ca) of face 0: ab is v0-v1
    mid_second = out.positions[out.faces[4, 1]]  # face 1's ab is v3-v4, the same positions
    assert np.array_equal(mid_first, mid_second)


def test_antiparallel_normals_fall_back():
    positions = np.array([[0.0, 0, 0], [1.0, 0, 0], [0.0, 1, 0]])
    normals = np.array([[0.0, 0, 1], [0.0, 0, -1], [0.0, 0, 1]])
    world = WorldMesh(positions, normals, np.array([[0, 1, 2]], np.int32),
                      np.zeros(3, np.int32), np.zeros(1, np.int32))
    out = subdivide_once(world)
    assert np.isfinite(out.normals).all()
    np.testing.assert_allclose(np.linalg.norm(out.normals, axis=1), 1.0, atol=FLOAT64_ATOL)
