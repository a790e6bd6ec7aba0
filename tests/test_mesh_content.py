"""What a mesh file holds beyond triangles: triangle strips decoded, materials and textures
named once in a warning, trimesh's log kept from the user, bad files one line naming them."""
import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings, strategies as st

from gouraud.errors import UserError
from gouraud.io.mesh_file import load_mesh, strip_triangles
from gouraud_cli.main import main
from tests import mesh_generators as gen


def naive_strip_triangles(strips):
    """Each strip's triangles one at a time, the textbook way: list of lists of indices."""
    out = []
    for strip in strips:
        for k in range(len(strip) - 2):
            a, b, c = strip[k], strip[k + 1], strip[k + 2]
            out.append((a, b, c) if k % 2 == 0 else (b, a, c))
    return out


@settings(max_examples=200, deadline=None)
@given(st.lists(st.lists(st.integers(0, 9), max_size=9), max_size=5))
def test_strip_decoding_matches_the_textbook(strips):
    indices = np.array([i for s in strips for i in list(s) + [-1]], np.int64)
    got = strip_triangles(indices)
    assert got.dtype == np.int64 and got.shape[1:] == (3,)
    assert list(map(tuple, got.tolist())) == naive_strip_triangles(strips)


def corner_sets(positions, faces):
    out = []
    for t in np.round(positions[faces], 6).tolist():
        k = t.index(min(t))
        out.append(tuple(map(tuple, t[k:] + t[:k])))
    return sorted(out)


@pytest.mark.parametrize("fmt", gen.PLY_FORMATS)
@pytest.mark.parametrize("normals", [False, True])
def test_triangle_strip_ply_decodes_with_winding(tmp_path, fmt, normals):
    grid = gen.grid(5)
    grid = grid._replace(normals=np.tile([0.0, 0.0, 1.0], (len(grid.positions), 1)))
    strips, triangles = gen.strips_of_grid(5)
    path = gen.write(str(tmp_path / "strips.ply"),
                     gen.ply_bytes(grid, fmt, normals=normals, strips=strips))
    mesh, report = load_mesh(path)
    assert corner_sets(mesh.positions, mesh.faces) == corner_sets(grid.positions, triangles)
    # Every decoded triangle faces +z, as the grid does: the alternation kept the winding.
    tri = mesh.positions[mesh.faces]
    assert (np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])[:, 2] > 0).all()
    assert report.had_file_normals == normals and report.warning(path) is None


def test_stitched_strips_drop_their_degenerate_triangles(tmp_path):
    # One strip over two rows joined by repeated indices (the stitch a stripifier writes instead
    # of a restart): the stitch triangles have zero area and are dropped, counted.
    grid = gen.grid(2)
    (row_strip,), _ = gen.strips_of_grid(2)
    first, second = row_strip[:row_strip.index(-1)], row_strip[row_strip.index(-1) + 1:]
    stitched = first + [first[-1], second[0]] + second
    path = gen.write(str(tmp_path / "s.ply"), gen.ply_bytes(grid, "ascii", normals=False,
                                                             strips=[stitched]))
    mesh, report = load_mesh(path)
    assert len(mesh.faces) == 8
    assert report.dropped_degenerate_faces == len(stitched) - 2 - 8
    assert "zero-area faces" in report.warning(path)


@pytest.mark.parametrize("fmt", ["binary_little_endian", "binary_big_endian"])
@pytest.mark.parametrize("cut", [1, 5, 30])
def test_truncated_binary_strips_are_one_line_errors(tmp_path, fmt, cut):
    grid = gen.grid(3)
    strips, _ = gen.strips_of_grid(3)
    data = gen.ply_bytes(grid, fmt, normals=False, strips=strips)
    path = gen.write(str(tmp_path / "t.ply"), data[:-cut])
    with pytest.raises(UserError, match="t.ply: cannot decode the triangle strips"):
        load_mesh(path)


def run(*args):
    return CliRunner().invoke(main, list(args))


def texture_ply(tmp_path):
    """An ASCII PLY naming a missing uv.jpg with per-face texture coordinates (which the plain
    reader leaves to trimesh, whose loader logs a traceback when the image is missing)."""
    mesh = gen.icosphere(1)
    text = gen.ply_bytes(mesh, "ascii", normals=False, texture="uv.jpg").decode()
    text = text.replace("property list uchar int vertex_indices\n",
                        "property list uchar int vertex_indices\n"
                        "property list uchar float texcoord\n")
    head, body = text.split("end_header\n")
    rows = body.strip().split("\n")
    nv = len(mesh.positions)
    rows = [r + (" 6 0 0 1 0 0 1" if i >= nv else "") for i, r in enumerate(rows)]
    return gen.write(str(tmp_path / "tex.ply"), head + "end_header\n" + "\n".join(rows) + "\n")


def warning_lines(output):
    return [l for l in output.splitlines() if l.startswith("warning:")]


def test_missing_texture_is_named_once_and_no_traceback(tmp_path, capfd):
    path = texture_ply(tmp_path)
    r = run("render", path, "-o", str(tmp_path / "o.png"), "--width", "16", "--height", "16")
    captured = capfd.readouterr()  # trimesh's logging would go to the real stderr
    everything = r.output + captured.out + captured.err
    assert r.exit_code == 0, everything
    assert "Traceback" not in everything and "unable to load image" not in everything
    lines = warning_lines(r.output)
    assert len(lines) == 1 and lines[0].count("uv.jpg") == 1 and "(missing)" in lines[0]


def test_obj_materials_and_textures_named_in_one_line(tmp_path):
    (tmp_path / "paint.mtl").write_text("newmtl red\nKd 1 0 0\nmap_Kd red.png\n"
                                        "newmtl blue\nKd 0 0 1\n")
    (tmp_path / "red.png").write_bytes(b"not really a png")
    body = gen.obj_text(gen.icosphere(1), normals=False).split("f ", 1)
    text = "mtllib paint.mtl\nmtllib gone.mtl\n" + body[0] + "usemtl red\nf " + body[1]
    text = text.replace("\nf ", "\nusemtl blue\nf ", 1).replace("usemtl blue", "usemtl red", 0)
    path = gen.write(str(tmp_path / "m.obj"), text)
    r = run("render", path, "-o", str(tmp_path / "o.png"), "--width", "16", "--height", "16")
    assert r.exit_code == 0, r.output
    (line,) = warning_lines(r.output)
    for name in ("paint.mtl", "gone.mtl (missing)", "texture red.png", "material 'red'"):
        assert line.count(name) == 1, (name, line)
    assert "red.png (missing)" not in line


def test_plain_file_gives_no_content_warning(tmp_path):
    path = gen.write(str(tmp_path / "m.obj"), gen.obj_text(gen.icosphere(1)))
    _, report = load_mesh(path)
    assert report.ignored == () and report.warning(path) is None


@pytest.mark.parametrize("data,fragment", [
    (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
     b"property float z\nelement tristrips 1\nproperty list int int vertex_indices\nend_header\n"
     b"0 0 0\n1 0 0\n0 1 0\n3 0 1 2 7 7\n", "triangle strips"),
    (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
     b"property float z\nelement tristrips 1\nproperty list int int vertex_indices\nend_header\n"
     b"0 0 0\n1 0 0\n0 1 0\n3 0 1 -2\n", "triangle strips"),
    (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
     b"property float z\nelement tristrips 1\nproperty list int int vertex_indices\nend_header\n"
     b"0 0 0\n1 0 0\n0 1 0\n3 0 1 x\n", "triangle strips"),
])
def test_bad_strip_files_are_one_line_errors(tmp_path, data, fragment):
    path = tmp_path / "bad.ply"
    path.write_bytes(data)
    r = run("render", str(path), "-o", str(tmp_path / "o.png"))
    assert r.exit_code == 1 and "Traceback" not in r.output
    (line,) = [l for l in r.output.splitlines() if l.strip()][-1:]
    assert line.startswith("error: ") and str(path) in line and fragment in line
