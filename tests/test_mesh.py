"""Loading: file normals kept, smooth normals computed over merged positions, repairs."""
import numpy as np
import pytest

from renderer.errors import UserError
from renderer.mesh import load_mesh, smooth_normals
from tests.conftest import shared_mesh
from tests.render_helpers import write

TETRA_OBJ = """v 0 0 0
v 1 0 0
v 0 1 0
v 0 0 1
f 1 3 2
f 1 2 4
f 1 4 3
f 2 3 4
"""


def test_obj_without_normals_gets_unit_outward_smooth_normals(tmp_path):
    mesh, report = load_mesh(write(str(tmp_path / "t.obj"), TETRA_OBJ))
    assert not report.had_file_normals
    np.testing.assert_allclose(np.linalg.norm(mesh.normals, axis=1), 1.0, atol=1e-12)
    centroid = mesh.positions.mean(axis=0)
    assert (np.einsum("ij,ij->i", mesh.normals, mesh.positions - centroid) > 0).all()
    # Vertex 0 sits at a corner with three right angles: equal angle weights, so its normal is
    # the normalized sum of the three face normals (-x, -y, -z).
    v0 = np.argmin(np.linalg.norm(mesh.positions, axis=1))
    np.testing.assert_allclose(mesh.normals[v0], -np.ones(3) / np.sqrt(3), atol=1e-12)


def test_angle_weighting_against_hand_computed_normal():
    # A vertex shared by a 90-degree corner of face A (normal +z) and a 45-degree corner of
    # face B (normal +x): the weighted normal is unit(pi/2 * z + pi/4 * x).
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, -1], [0, 1, -1]], float)
    faces = np.array([[0, 1, 2], [0, 4, 3]])  # second face lies in x = 0, corner angle 45 deg
    n = smooth_normals(pos, faces)[0]
    fn_b = np.cross(pos[4] - pos[0], pos[3] - pos[0])
    fn_b /= np.linalg.norm(fn_b)
    expected = np.pi / 2 * np.array([0, 0, 1.0]) + np.pi / 4 * fn_b
    np.testing.assert_allclose(n, expected, atol=1e-12)


def test_file_normals_are_kept():
    path = shared_mesh("suzanne.obj")
    mesh, report = load_mesh(path)
    assert report.had_file_normals
    # Read the file's vn lines and check every loaded normal is one of them.
    vn = np.array([list(map(float, l.split()[1:4])) for l in open(path) if l.startswith("vn ")])
    vn /= np.linalg.norm(vn, axis=1, keepdims=True)
    d = np.abs(mesh.normals[:, None, :] - vn[None, :, :]).max(axis=2).min(axis=1)
    assert d.max() < 1e-6


def test_flat_file_normals_stay_flat():
    mesh, _ = load_mesh(shared_mesh("cube_compressed.obj"))
    n = mesh.normals
    assert np.allclose(np.abs(n).max(axis=1), 1.0, atol=1e-6)  # axis aligned, as in the file
    assert len(mesh.positions) == 24  # 8 corners x 3 sides: hard edges are not welded


def test_quads_and_ngons_are_triangulated():
    mesh, _ = load_mesh(shared_mesh("cylinder.obj"))
    assert len(mesh.faces) == 436 and mesh.faces.shape[1] == 3


def test_ply_and_zero_length_normals_repaired():
    mesh, report = load_mesh(shared_mesh("bunny.ply"))
    assert len(mesh.faces) == 16301 - 6  # 6 exact duplicates (same corners, same winding) dropped
    assert report.dropped_duplicate_faces == 6
    assert report.repaired_normals == 22  # the used vertices SOURCES.md lists as zero-length
    assert np.isfinite(mesh.normals).all()
    np.testing.assert_allclose(np.linalg.norm(mesh.normals, axis=1), 1.0, atol=1e-12)


def test_uv_seams_do_not_crease_shading():
    # spot.obj has UV seams (3,225 loaded vertices on 2,930 positions): merged for normals and
    # welded, so no two vertices share a position with different normals.
    mesh, _ = load_mesh(shared_mesh("spot.obj"))
    assert len(mesh.positions) == 2930
    _, counts = np.unique(mesh.positions, axis=0, return_counts=True)
    assert counts.max() == 1


def test_quad_obj_with_normals(tmp_path):
    text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 2\nf 1//1 2//1 3//1 4//1\n"
    mesh, report = load_mesh(write(str(tmp_path / "q.obj"), text))
    assert report.had_file_normals and len(mesh.faces) == 2
    np.testing.assert_allclose(mesh.normals, [[0, 0, 1.0]] * len(mesh.normals))


def test_degenerate_faces_dropped_and_counted(tmp_path):
    text = TETRA_OBJ + "f 1 1 2\nv 2 0 0\nf 1 2 5\n"  # repeated index; collinear corners
    mesh, report = load_mesh(write(str(tmp_path / "d.obj"), text))
    assert report.dropped_degenerate_faces == 2 and len(mesh.faces) == 4


@pytest.mark.parametrize("content,message", [
    ("", "no triangles"),
    ("v 0 0 0\nv 1 0 0\n", "no triangles"),
    ("v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "NaN"),
])
def test_bad_mesh_content_is_a_user_error(tmp_path, content, message):
    path = write(str(tmp_path / "bad.obj"), content)
    with pytest.raises(UserError, match=message):
        load_mesh(path)


def test_multi_part_scene_is_flattened_with_transforms(tmp_path):
    import trimesh

    box = trimesh.creation.box()
    scene = trimesh.Scene()
    scene.add_geometry(box, node_name="a", transform=trimesh.transformations.translation_matrix([5, 0, 0]))
    scene.add_geometry(box, node_name="b",
                       transform=trimesh.transformations.rotation_matrix(np.pi / 2, [0, 0, 1]) @
                       trimesh.transformations.translation_matrix([0, 0, -5]))
    path = str(tmp_path / "two.glb")
    scene.export(path)
    mesh, _ = load_mesh(path)
    assert len(mesh.faces) == 24
    centres = sorted(map(tuple, np.round([mesh.positions[mesh.positions[:, 0] > 2].mean(0),
                                          mesh.positions[mesh.positions[:, 2] < -2].mean(0)], 6)))
    assert centres == [(0.0, 0.0, -5.0), (5.0, 0.0, 0.0)]
    # Normals stay outward after the transforms.
    for sel in (mesh.positions[:, 0] > 2, mesh.positions[:, 2] < -2):
        c = mesh.positions[sel].mean(0)
        assert (np.einsum("ij,ij->i", mesh.normals[sel], mesh.positions[sel] - c) > 0).all()
