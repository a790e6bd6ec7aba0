"""Loading: file normals kept, smooth normals computed over merged positions, repairs."""
import os

import numpy as np
import pytest

from gouraud.errors import UserError
from gouraud.geometry.mesh import smooth_normals
from gouraud.io.mesh_file import load_mesh
from tests import naive_mesh
from tests import mesh_generators as gen
from tests.conftest import generated_mesh, shared_mesh
from tests.render_helpers import write
from tests.tolerances import FILE_NORMAL_ATOL, FLOAT64_ATOL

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
    np.testing.assert_allclose(np.linalg.norm(mesh.normals, axis=1), 1.0, atol=FLOAT64_ATOL)
    centroid = mesh.positions.mean(axis=0)
    assert (np.einsum("ij,ij->i", mesh.normals, mesh.positions - centroid) > 0).all()
    # Vertex 0 sits at a corner with three right angles: equal angle weights, so its normal is
    # the normalized sum of the three face normals (-x, -y, -z).
    v0 = np.argmin(np.linalg.norm(mesh.positions, axis=1))
    np.testing.assert_allclose(mesh.normals[v0], -np.ones(3) / np.sqrt(3), atol=FLOAT64_ATOL)


def test_angle_weighting_against_hand_computed_normal():
    # A vertex shared by a 90-degree corner of face A (normal +z) and a 45-degree corner of
    # face B (normal +x): the weighted normal is unit(pi/2 * z + pi/4 * x).
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, -1], [0, 1, -1]], float)
    faces = np.array([[0, 1, 2], [0, 4, 3]])  # second face lies in x = 0, corner angle 45 deg
    n = smooth_normals(pos, faces)[0]
    fn_b = np.cross(pos[4] - pos[0], pos[3] - pos[0])
    fn_b /= np.linalg.norm(fn_b)
    expected = np.pi / 2 * np.array([0, 0, 1.0]) + np.pi / 4 * fn_b
    np.testing.assert_allclose(n, expected, atol=FLOAT64_ATOL)


def test_file_normals_are_kept():
    path = shared_mesh("suzanne.obj")
    mesh, report = load_mesh(path)
    assert report.had_file_normals
    # Read the file's vn lines and check every loaded normal is one of them.
    vn = np.array([list(map(float, l.split()[1:4])) for l in open(path) if l.startswith("vn ")])
    vn /= np.linalg.norm(vn, axis=1, keepdims=True)
    d = np.abs(mesh.normals[:, None, :] - vn[None, :, :]).max(axis=2).min(axis=1)
    assert d.max() < FILE_NORMAL_ATOL


def test_flat_file_normals_stay_flat():
    mesh, _ = load_mesh(shared_mesh("cube_compressed.obj"))
    n = mesh.normals
    assert np.allclose(np.abs(n).max(axis=1), 1.0, atol=FILE_NORMAL_ATOL)  # axis aligned (the file)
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
    np.testing.assert_allclose(np.linalg.norm(mesh.normals, axis=1), 1.0, atol=FLOAT64_ATOL)


def test_uv_seams_do_not_crease_shading():
    # spot.obj has UV seams (3,225 loaded vertices on 2,930 positions): merged for normals and
    # welded, so no two vertices share a position with different normals.
    mesh, _ = load_mesh(shared_mesh("spot.obj"))
    assert len(mesh.positions) == 2930
    _, counts = np.unique(mesh.positions, axis=0, return_counts=True)
    assert counts.max() == 1


# ---- The same properties on generated files (a lone clone checks them too) -------------------

def test_file_normals_are_kept_generated(tmp_path):
    text, _ = gen.polygon_cylinder_obj()
    path = write(str(tmp_path / "cyl.obj"), text)
    mesh, report = load_mesh(path)
    assert report.had_file_normals
    vn = np.array([list(map(float, l.split()[1:4])) for l in text.splitlines()
                   if l.startswith("vn ")])
    d = np.abs(mesh.normals[:, None, :] - vn[None, :, :]).max(axis=2).min(axis=1)
    assert d.max() < FILE_NORMAL_ATOL
    # Hard cap edges: each rim position carries a side normal and a cap normal, kept apart.
    _, counts = np.unique(mesh.positions, axis=0, return_counts=True)
    assert counts.max() == 2 and (counts == 2).sum() == 2 * 20


def test_flat_file_normals_stay_flat_generated():
    mesh, _ = load_mesh(generated_mesh("flat_cube"))
    assert np.allclose(np.abs(mesh.normals).max(axis=1), 1.0, atol=FILE_NORMAL_ATOL)
    assert len(mesh.positions) == 24 and len(mesh.faces) == 12


def test_quads_and_ngons_are_triangulated_generated(tmp_path):
    text, triangles = gen.polygon_cylinder_obj(20, 10)
    mesh, _ = load_mesh(write(str(tmp_path / "cyl.obj"), text))
    assert len(mesh.faces) == triangles == 436 and mesh.faces.shape[1] == 3
    # Quads split along a diagonal keep the area: the side is 2 pi r h for a 20-gon's perimeter.
    tri = mesh.positions[mesh.faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    side = 20 * 2 * 0.5 * np.sin(np.pi / 20) * 2.0
    cap = 20 * 0.5 * 0.5 ** 2 * np.sin(2 * np.pi / 20)
    np.testing.assert_allclose(area.sum(), side + 2 * cap, rtol=1e-9)


@pytest.mark.parametrize("fmt", gen.PLY_FORMATS)
def test_ply_defects_and_zero_length_normals_repaired_generated(tmp_path, fmt):
    messy, defects = gen.with_defects(gen.noisy(gen.icosphere(3), 0.003, seed=4))
    path = tmp_path / "scan.ply"
    path.write_bytes(gen.ply_bytes(messy, fmt, extra=True))
    mesh, report = load_mesh(str(path))
    assert report.dropped_degenerate_faces == defects.zero_area
    assert report.dropped_duplicate_faces == defects.duplicates
    assert report.repaired_normals == defects.fin_vertices
    assert len(mesh.faces) == len(messy.faces) - defects.zero_area - defects.duplicates
    assert np.isfinite(mesh.normals).all()
    np.testing.assert_allclose(np.linalg.norm(mesh.normals, axis=1), 1.0, atol=FLOAT64_ATOL)


def test_bad_winding_is_reported_and_kept(tmp_path):
    mesh, flipped = gen.flipped_winding(gen.icosphere(2), 0.25, seed=3)
    loaded, report = load_mesh(write(str(tmp_path / "w.obj"), gen.obj_text(mesh, normals=False)))
    assert flipped > 0 and report.inconsistent_winding_edges > 0
    assert len(loaded.faces) == len(mesh.faces)  # rendered as they are


def test_uv_seams_do_not_crease_shading_generated():
    path = generated_mesh("uv_sphere_seams")
    vt = sum(1 for l in open(path) if l.startswith("vt "))
    v = sum(1 for l in open(path) if l.startswith("v "))
    assert vt > v  # the seam really splits vertices in the file
    mesh, _ = load_mesh(path)
    assert len(mesh.positions) == v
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


# ---- Plain OBJ / PLY read without trimesh ----------------------------------------------------

def _ply_bytes(positions, faces, fmt="binary_little_endian", normals=None, vertex_type="float",
               index_type="int", extra=None):
    """A PLY file's bytes: x y z [nx ny nz] [extra uchar property] per vertex, `3 a b c` faces."""
    types = {"float": "f4", "double": "f8", "int": "i4", "uint": "u4", "uchar": "u1"}
    end = {"binary_little_endian": "<", "binary_big_endian": ">", "ascii": "<"}[fmt]
    names = ["x", "y", "z"] + (["nx", "ny", "nz"] if normals is not None else [])
    vd = [(n, end + types[vertex_type]) for n in names] + ([("red", "u1")] if extra else [])
    vert = np.zeros(len(positions), vd)
    for i, n in enumerate("xyz"):
        vert[n] = positions[:, i]
    if normals is not None:
        for i, n in enumerate(("nx", "ny", "nz")):
            vert[n] = normals[:, i]
    if extra:
        vert["red"] = np.arange(len(positions)) % 256
    face = np.zeros(len(faces), [("n", "u1"), ("i", end + types[index_type], (3,))])
    face["n"], face["i"] = 3, faces
    header = ["ply", f"format {fmt} 1.0", "comment made by the tests", f"element vertex {len(vert)}"]
    header += [f"property {vertex_type} {n}" for n in names] + (["property uchar red"] if extra else [])
    header += [f"element face {len(face)}", f"property list uchar {index_type} vertex_indices",
               "end_header"]
    head = ("\n".join(header) + "\n").encode()
    if fmt != "ascii":
        return head + vert.tobytes() + face.tobytes()
    rows = [" ".join(repr(float(v)) if vertex_type in ("float", "double") else str(int(v))
                     for v in row) for row in vert.tolist()]
    rows += ["3 " + " ".join(map(str, f)) for f in faces]
    return head + ("\n".join(rows) + "\n").encode()


def _grid(n=6, rng=None):
    ys, xs = np.mgrid[0:n + 1, 0:n + 1]
    z = np.zeros(xs.shape) if rng is None else rng.uniform(-0.2, 0.2, xs.shape)
    pos = np.stack([xs.ravel() / n, ys.ravel() / n, z.ravel()], axis=1)
    a = (ys[:-1, :-1] * (n + 1) + xs[:-1, :-1]).ravel()
    faces = np.concatenate([np.stack([a, a + 1, a + n + 2], 1), np.stack([a, a + n + 2, a + n + 1], 1)])
    return pos, faces


def _same_parts(path):
    """Assert the plain reader accepted the file and gives trimesh's arrays, bit for bit."""
    from gouraud.io.mesh_file import _parts_trimesh, _read_plain

    plain = _read_plain(path)
    assert plain is not None, path
    reference = _parts_trimesh(path)
    assert len(plain) == len(reference) == 1
    for mine, theirs in zip(plain[0], reference[0]):
        if theirs is None:
            assert mine is None
        else:
            assert mine.dtype == theirs.dtype and mine.shape == theirs.shape
            assert np.array_equal(mine.view(np.uint8), theirs.view(np.uint8))


@pytest.mark.parametrize("name,plain", [("stanford-bunny.obj", True), ("bunny.ply", True),
                                        ("teapot.obj", True), ("spot.obj", False),
                                        ("suzanne.obj", False), ("cylinder.obj", False),
                                        ("cube_compressed.obj", False)])
def test_plain_reader_on_shared_meshes(name, plain):
    from gouraud.io.mesh_file import _read_plain

    path = shared_mesh(name)
    if plain:
        _same_parts(path)  # the plain files most meshes are: no trimesh, same arrays
    else:
        assert _read_plain(path) is None  # vt / vn / quads: trimesh reads these


@pytest.mark.parametrize("name,plain", [("noisy_bumpy_sphere", True), ("bumpy_sphere", True),
                                        ("scan_with_defects", True), ("torus", False),
                                        ("uv_sphere_seams", False), ("creased_cylinder", False),
                                        ("flat_cube", False)])
def test_plain_reader_on_generated_meshes(name, plain):
    from gouraud.io.mesh_file import _read_plain

    path = generated_mesh(name)
    if plain:
        _same_parts(path)
    else:
        assert _read_plain(path) is None


@pytest.mark.parametrize("fmt", ["binary_little_endian", "binary_big_endian", "ascii"])
@pytest.mark.parametrize("normals,vertex_type,index_type,extra", [
    (False, "float", "int", False), (True, "float", "uint", True), (True, "double", "int", False),
    (False, "int", "int", True)])
def test_plain_ply_matches_trimesh(tmp_path, rng, fmt, normals, vertex_type, index_type, extra):
    pos, faces = _grid(rng=rng)
    pos = pos * (7 if vertex_type == "int" else 1)
    nrm = rng.normal(size=pos.shape) if normals else None
    path = tmp_path / "m.ply"
    path.write_bytes(_ply_bytes(pos, faces, fmt, nrm, vertex_type, index_type, extra))
    _same_parts(str(path))


def test_plain_obj_matches_trimesh(tmp_path, rng):
    pos, faces = _grid(rng=rng)
    lines = ["# comment, then a blank line", ""]
    lines += [f"v {float(x)!r} {float(y)!r} {z:.6e}" for x, y, z in pos[:20]]
    lines += ["f " + " ".join(str(i + 1) for i in f) for f in faces[:30]]  # faces between vertices
    lines += [f"v {x} {y}   {z} " for x, y, z in pos[20:]] + ["v 9 9 9"]  # unreferenced vertex
    lines += ["f " + " ".join(str(i + 1) for i in f) for f in faces[30:]]
    path = tmp_path / "m.obj"
    path.write_text("\n".join(lines))  # no final newline
    _same_parts(str(path))
    mesh, _ = load_mesh(str(path))
    assert len(mesh.faces) == len(faces) and not (mesh.positions == 9).all(axis=1).any()


@pytest.mark.parametrize("text", [
    TETRA_OBJ.replace("f 1 3 2", "f 1//1 3//1 2//1") + "vn 0 0 1\n",    # normals
    TETRA_OBJ + "vt 0 0\n",                                              # a record trimesh reads
    "o thing\n" + TETRA_OBJ, "g part\n" + TETRA_OBJ, "s 1\n" + TETRA_OBJ,
    "mtllib x.mtl\n" + TETRA_OBJ, TETRA_OBJ.replace("f 1 3 2", "usemtl red\nf 1 3 2"),
    TETRA_OBJ.replace("f 1 3 2", "f -4 -2 -3"),                          # relative indices
    TETRA_OBJ.replace("f 1 3 2", "f 1 3 2 4"),                           # a quad
    TETRA_OBJ.replace("f 1 3 2", "f 1 3"), TETRA_OBJ.replace("v 1 0 0", "v 1 0"),
    TETRA_OBJ.replace("v 1 0 0", "v 1 0 0 1"), TETRA_OBJ.replace("v 1 0 0", "v 1 0 0 0.5 0.5 0.5"),
    TETRA_OBJ.replace("v 1 0 0", "v 1 0 x"), TETRA_OBJ.replace("f 1 3 2", "f 1 3 2.5"),
    TETRA_OBJ.replace("f 1 3 2", "f 1 3 9"), TETRA_OBJ.replace("f 1 3 2", "f 0 3 2"),
    TETRA_OBJ.replace("\n", "\r\n"), TETRA_OBJ.replace("v 1 0 0", "v 1 \\\n0 0"),
    " " + TETRA_OBJ, TETRA_OBJ.replace("v 1 0 0", "v\t1 0 0"), TETRA_OBJ.replace("v 1 0 0", "v 1.0-e1 0 0"),
    "v 0 0 0\nv 1 0 0\nv 0 1 0\n",                                       # no faces
    TETRA_OBJ + "# caf\u00e9\n",                                          # not ASCII
])
def test_obj_outside_the_plain_form_goes_to_trimesh(tmp_path, text):
    from gouraud.io.mesh_file import _read_plain

    path = tmp_path / "m.obj"
    path.write_bytes(text.encode())
    assert _read_plain(str(path)) is None


def test_ply_outside_the_plain_form_goes_to_trimesh(tmp_path):
    from gouraud.io.mesh_file import _read_plain

    pos, faces = _grid()
    good = _ply_bytes(pos, faces)
    head, body = good.split(b"end_header\n")
    cases = {
        "truncated": good[:-5], "padded": good + b"\0",
        "edge element": head + b"element edge 0\nproperty int vertex1\nend_header\n" + body,
        "face colour": head.replace(b"end_header", b"") + b"property uchar red\nend_header\n" + body,
        "not 3": good[:len(head) + 11 + len(pos) * 12] + b"\x04" + good[len(head) + 12 + len(pos) * 12:],
        "ascii tabs": _ply_bytes(pos, faces, "ascii").replace(b"3 ", b"3\t", 1),
        "ascii short row": _ply_bytes(pos, faces, "ascii").replace(b"\n3 ", b" 0\n3 ", 1),
        "no end_header": good.replace(b"end_header", b"end_head"),
        "unknown type": good.replace(b"property float x", b"property float128 x"),
    }
    for label, data in cases.items():
        path = tmp_path / "m.ply"
        path.write_bytes(data)
        assert _read_plain(str(path)) is None, label
    assert _read_plain(str(tmp_path / "absent.ply")) is None


def test_plain_files_load_without_importing_trimesh(tmp_path):
    # trimesh (with scipy) costs 0.5 s to import, more than the rest of a bunny render.
    import subprocess
    import sys

    obj = write(str(tmp_path / "t.obj"), TETRA_OBJ)
    ply = tmp_path / "g.ply"
    ply.write_bytes(_ply_bytes(*_grid()))
    code = ("import sys; from gouraud import api; from gouraud.io.mesh_file import load_mesh; "
            f"api.load_input({obj!r}); load_mesh({obj!r}); load_mesh({str(ply)!r}); "
            "print('trimesh' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_signed_zeros_merge_and_load_as_positive(tmp_path):
    # -0.0 and 0.0 are one position (exact equality): one welded vertex, stored as +0.0.
    text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv -0.0 -0.0 -0.0\nv 0 -1 0\nf 1 2 3\nf 4 5 2\n"
    mesh, _ = load_mesh(write(str(tmp_path / "z.obj"), text))
    assert len(mesh.positions) == 4 and not np.signbit(mesh.positions[mesh.positions == 0]).any()
    assert not np.signbit(mesh.normals[mesh.normals == 0]).any()


def test_unique_rows_matches_numpy(rng):
    from gouraud.geometry.mesh import unique_rows

    rows = rng.integers(0, 3, (500, 4)).astype(np.float64) * 0.5  # many repeats
    unique, inverse = unique_rows(rows)
    ref_unique, ref_inverse = np.unique(rows, axis=0, return_inverse=True)
    np.testing.assert_array_equal(unique, ref_unique)
    np.testing.assert_array_equal(inverse, ref_inverse.reshape(-1))


@pytest.mark.parametrize("creases", [False, True])
def test_weld_matches_np_unique_over_position_and_normal(rng, creases):
    from gouraud.geometry.mesh import weld

    pos = rng.integers(0, 4, (300, 3)).astype(np.float64)  # many shared positions
    _, group = np.unique(pos, axis=0, return_inverse=True)
    normals = rng.normal(size=(group.max() + 1, 3))[group.reshape(-1)]  # one per position
    if creases:
        normals[::7] = rng.normal(size=normals[::7].shape)
    faces = rng.integers(0, len(pos), (400, 3))
    for mine, ref in zip(weld(pos, normals, faces), naive_mesh.weld(pos, normals, faces)):
        np.testing.assert_array_equal(mine, ref)


@pytest.mark.parametrize("case", ["random", "one face", "reversed", "a hub", "shuffled grid"])
def test_fetch_order_matches_a_walk_over_the_corners(rng, case):
    from gouraud.geometry.mesh import fetch_order

    if case == "random":
        n = 300
        faces = rng.integers(0, n, (400, 3))
        faces[:100] = rng.permutation(n)[:300].reshape(100, 3)  # every vertex used
    elif case == "one face":
        n, faces = 3, np.array([[2, 0, 1]])
    elif case == "reversed":  # first used last to first
        n = 90
        faces = np.arange(n)[::-1].reshape(-1, 3)
    elif case == "a hub":  # vertex 0 in every face, met last
        n = 41
        faces = np.stack([np.arange(1, n), np.r_[np.arange(2, n), 1], np.zeros(n - 1, int)], 1)
    else:
        side = 20
        ids = rng.permutation(side * side).reshape(side, side)
        quads = [(ids[i, j], ids[i + 1, j], ids[i, j + 1], ids[i + 1, j + 1])
                 for i in range(side - 1) for j in range(side - 1)]
        faces = np.array([f for a, b, c, d in quads for f in ((a, b, c), (c, b, d))])
        n = side * side
    order, renumbered = fetch_order(faces, n)
    ref_order, ref_faces = naive_mesh.fetch_order(faces, n)
    np.testing.assert_array_equal(order, ref_order)
    np.testing.assert_array_equal(renumbered, ref_faces)
    assert renumbered.dtype == np.int32
    # The same corners, face for face: the renumbered faces index the reordered vertices.
    np.testing.assert_array_equal(order[renumbered], faces)


def test_loaded_vertices_come_in_first_use_order(tmp_path):
    mesh, _ = load_mesh(write(str(tmp_path / "t.obj"), TETRA_OBJ))
    flat = mesh.faces.reshape(-1)
    _, first = np.unique(flat, return_index=True)
    np.testing.assert_array_equal(np.argsort(first), np.arange(len(mesh.positions)))
    # Still the tetrahedron: its faces' corner positions, face for face, as the file lists them.
    file_positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    file_faces = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    np.testing.assert_array_equal(mesh.positions[mesh.faces], file_positions[file_faces])


def test_smooth_normals_keep_the_bits_of_the_per_corner_sum(rng):
    # The np.add.at formulation the bincount one replaced, corner by corner.
    from gouraud.geometry.mesh import face_normals

    pos, faces = _grid(12, rng)
    pos = np.concatenate([pos, pos[:20]])  # duplicated positions merge
    faces = np.concatenate([faces, rng.integers(len(pos) - 20, len(pos), (5, 3))])
    ref = naive_mesh.smooth_normals(pos, faces, face_normals(pos, faces))
    assert np.array_equal(smooth_normals(pos, faces).view(np.uint64), ref.view(np.uint64))


def test_slices_do_not_change_the_result(tmp_path, monkeypatch, rng):
    # Work done a slice of faces at a time (for memory) gives the bits of one slice.
    from gouraud.geometry import mesh as mesh_module

    pos, faces = _grid(20, rng)
    faces = np.concatenate([faces, faces[:9], faces[:5, ::-1]])  # duplicates and fins
    path = tmp_path / "g.ply"
    path.write_bytes(_ply_bytes(pos, faces))
    whole, report = load_mesh(str(path))
    monkeypatch.setattr(mesh_module, "CHUNK", 7)
    sliced, sliced_report = load_mesh(str(path))
    assert report == sliced_report and report.dropped_duplicate_faces == 9
    for a, b in zip(whole, sliced):
        assert np.array_equal(a, b)


def test_edge_defect_counts_against_counting_every_edge(rng, monkeypatch):
    from gouraud.geometry import mesh as mesh_module

    # Dense faces over 12 vertices (crowded edges) and sparse ones over 60 (open edges).
    faces = np.concatenate([rng.integers(0, 12, (150, 3)), rng.integers(0, 60, (60, 3))])
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2])
                  & (faces[:, 0] != faces[:, 2])]
    expected = naive_mesh.edge_defects(faces)
    assert min(expected) > 0  # random faces have every defect
    ids, positions = np.arange(60), np.zeros((60, 3))
    cross = np.ones((len(faces), 3))  # read only by a closed mesh's volumes
    found = mesh_module.closure(faces, ids, 60, positions, cross)
    assert found[:3] == expected
    # The keys without face bits (meshes over the bit budget) count the same; and slices of 7.
    monkeypatch.setattr(mesh_module, "KEY_BITS", 8)
    monkeypatch.setattr(mesh_module, "CHUNK", 7)
    assert mesh_module.closure(faces, ids, 60, positions, cross) == found


def test_the_memory_benchmark_torus_loads_clean(tmp_path):
    # benchmarks/bench_memory.py's generated meshes: closed, no defects, file normals kept.
    import importlib.util

    from tests.conftest import PROJECT

    spec = importlib.util.spec_from_file_location(
        "bench_memory", os.path.join(PROJECT, "benchmarks", "bench_memory.py"))
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    for normals in (False, True):
        pos, nrm, faces = bench.torus(5000, normals)
        path = str(tmp_path / "t.ply")
        bench.write_ply(path, pos, nrm, faces)
        _same_parts(path)
        mesh, report = load_mesh(path)
        assert len(mesh.faces) == len(faces) >= 5000 and len(mesh.positions) == len(pos)
        assert report == (0, 0, normals, 0, 0, 0, ())
        if normals:  # the file's analytic normals, welded with their positions
            assert np.abs(np.linalg.norm(mesh.normals, axis=1) - 1).max() < FILE_NORMAL_ATOL


def test_real_meshes_come_only_from_the_setting(tmp_path, monkeypatch):
    # GOURAUD_TEST_MESHES names the folder (relative paths from the project root); a mesh it
    # lacks skips the test with the setting's value and the mesh in the reason.
    from tests.real_meshes import PROJECT

    (tmp_path / "here.obj").write_text(TETRA_OBJ)
    monkeypatch.setenv("GOURAUD_TEST_MESHES", str(tmp_path))
    assert shared_mesh("here.obj") == str(tmp_path / "here.obj")
    with pytest.raises(pytest.skip.Exception,
                       match=f"GOURAUD_TEST_MESHES={tmp_path} has no bunny.ply; set it"):
        shared_mesh("bunny.ply")
    monkeypatch.setenv("GOURAUD_TEST_MESHES", os.path.relpath(tmp_path, PROJECT))
    assert shared_mesh("here.obj") == str(tmp_path / "here.obj")


FORMAT_VARIANTS = {
    "obj": lambda m: gen.obj_text(m, normals=False),
    "obj_normals": lambda m: gen.obj_text(m),
    "obj_negative_indices": lambda m: gen.obj_text(m, negative=True),
    "obj_uv_seams": lambda m: gen.obj_text(m, normals=False, uv=True),
    **{f"ply_{fmt}{suffix}": (lambda fmt, n: lambda m: gen.ply_bytes(m, fmt, normals=n))(fmt, n)
       for fmt in gen.PLY_FORMATS for suffix, n in (("", False), ("_normals", True))},
    "ply_extra_property": lambda m: gen.ply_bytes(m, "ascii", normals=False, extra=True),
    "stl_binary": lambda m: gen.stl_bytes(m),
    "stl_ascii": lambda m: gen.stl_bytes(m, binary=False),
    "off": gen.off_text,
}


@pytest.mark.parametrize("variant", sorted(FORMAT_VARIANTS))
def test_every_format_variant_gives_the_same_surface(tmp_path, variant):
    # One generated sphere written in each variant loads to the same triangles (as sets of
    # corner positions, float32-exact for the formats that store float32).
    mesh = gen.sphere(12, 6)
    ext = variant.split("_")[0]
    path = gen.write(str(tmp_path / f"m.{ext}"), FORMAT_VARIANTS[variant](mesh))
    loaded, report = load_mesh(path)
    assert report.had_file_normals == variant.endswith("_normals") or variant == "obj_negative_indices"

    def corners(positions, faces):
        out = []
        for t in np.round(positions[faces].astype(np.float32).astype(np.float64), 5).tolist():
            k = t.index(min(t))  # the smallest corner first, winding kept
            out.append(tuple(map(tuple, t[k:] + t[:k])))
        return sorted(out)

    assert corners(loaded.positions, loaded.faces) == corners(mesh.positions, mesh.faces)
