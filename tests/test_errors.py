"""Bad input and faults: one clear `error:` line, a non-zero exit, nothing partial on disk."""
import os

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings, strategies as st

from gouraud_cli.main import main
from gouraud.errors import UserError
from gouraud.memory import check_fits, estimate_bytes
from tests import mesh_generators as gen
from tests.conftest import any_mesh
from tests.real_meshes import mesh_path
from tests.render_helpers import quad_scene, read_image, write


def run(*args):
    return CliRunner().invoke(main, list(args))


def assert_clean_error(result, *fragments, code=1):
    assert result.exit_code == code, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    for f in fragments:
        assert f in lines[0], (f, lines[0])
    assert "Traceback" not in result.output


def test_directory_as_input(tmp_path):
    assert_clean_error(run("render", str(tmp_path)), str(tmp_path), "is a directory")


@pytest.mark.skipif(os.geteuid() == 0, reason="root can read files without read permission")
def test_unreadable_file(tmp_path):
    p = tmp_path / "m.obj"
    p.write_text("v 0 0 0\n")
    p.chmod(0)
    assert_clean_error(run("render", str(p), "-o", str(tmp_path / "o.png")), "permission denied")


@pytest.mark.parametrize("name,data,fragment", [
    ("empty.obj", b"", "no triangles"),
    ("garbage.ply", bytes(range(256)) * 8, "cannot read mesh"),
    ("garbage.obj", bytes(range(256)) * 8, "no triangles"),
    ("garbage.stl", b"\x00\x01" * 300, ""),
    ("points.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no triangles"),
    ("oob.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "out of range"),
    ("nan.obj", b"v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "NaN"),
    ("inf.obj", b"v inf 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "NaN or Inf"),
    ("flat.obj", b"v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n", "zero area"),
    # Found by the fuzz test: a vertex line with two coordinates.
    ("short.obj", b"v 0 0 0\nv 1 0 \nv 0 0 1\nvn 0 0 1\nf 1//1 2//1 3//1\nfU\xf5\xcd", "malformed"),
    ("strips.ply", b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                   b"property float z\nelement tristrips 1\nproperty list int int vertex_indices\n"
                   b"end_header\n0 0 0\n1 0 0\n0 1 0\n1 1 0\n5 0 1 2 3\n", "triangle strips"),
    ("strips_range.ply", b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\n"
                         b"property float y\nproperty float z\nelement tristrips 1\n"
                         b"property list int int vertex_indices\nend_header\n0 0 0\n1 0 0\n"
                         b"0 1 0\n1 1 0\n4 0 1 2 9\n", "out of range"),
    ("strips_only_restarts.ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                                 b"property float y\nproperty float z\nelement tristrips 1\n"
                                 b"property list int int vertex_indices\nend_header\n0 0 0\n"
                                 b"1 0 0\n0 1 0\n4 0 1 -1 2\n", "no triangles"),
])
def test_bad_mesh_files(tmp_path, name, data, fragment):
    p = tmp_path / name
    p.write_bytes(data)
    out = tmp_path / "o.png"
    assert_clean_error(run("render", str(p), "-o", str(out)), str(p), fragment)
    assert not out.exists()


@pytest.mark.parametrize("names", [("bunny.ply", "teapot.obj"),
                                   ("scan_with_defects", "noisy_bumpy_sphere")],
                         ids=["shared", "generated"])
def test_truncated_files(tmp_path, names):
    for name in names:
        path = any_mesh(name)
        data = open(path, "rb").read()
        p = tmp_path / os.path.basename(path)
        p.write_bytes(data[: len(data) // 50])
        r = run("render", str(p), "-o", str(tmp_path / "o.png"), "--width", "32", "--height", "24")
        # A truncated file either still holds some triangles (rendered, exit 0) or is refused.
        assert r.exit_code in (0, 1) and "Traceback" not in r.output
        if r.exit_code == 1:
            assert_clean_error(r, str(p))


def test_repairs_are_counted_in_a_warning(tmp_path):
    p = write(str(tmp_path / "m.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\n"
                                        "f 1 2 3\nf 1 2 3\nf 1 2 4\n")
    r = run("render", p, "-o", str(tmp_path / "o.png"), "--width", "16", "--height", "16")
    assert r.exit_code == 0
    assert "dropped 1 zero-area faces" in r.output and "dropped 1 duplicate faces" in r.output


def test_mesh_outside_the_view_warns_and_renders_background(tmp_path):
    write(str(tmp_path / "m.obj"), "v 100 100 100\nv 101 100 100\nv 100 101 100\nf 1 2 3\n")
    scene = write(str(tmp_path / "s.toml"), """
        [camera]
        eye = [0, 0, 5]
        target = [0, 0, 0]
        [[objects]]
        mesh = "m.obj"
        """)
    out = tmp_path / "o.png"
    r = run("render", scene, "-o", str(out), "--width", "16", "--height", "16")
    assert r.exit_code == 0 and "no triangle is inside the view frustum" in r.output
    assert out.exists()


@pytest.mark.parametrize("args,fragment", [
    (["-o", "/no/such/folder/x.png"], "does not exist"),
    (["-o", "x.nosuchformat"], "cannot write '.nosuchformat'"),
    (["--stats-json", "/no/such/folder/s.json"], "does not exist"),
])
def test_bad_outputs_are_refused_before_rendering(tmp_path, args, fragment):
    path = quad_scene(str(tmp_path))
    args = [a if not a.startswith("x.") else str(tmp_path / a) for a in args]
    assert_clean_error(run("render", path, *args), fragment)


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write into read-only folders")
def test_unwritable_output_folder(tmp_path):
    path = quad_scene(str(tmp_path))
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    assert_clean_error(run("render", path, "-o", str(ro / "x.png")), "not writable")


def test_threads_zero_is_a_usage_error(tmp_path):
    r = run("render", quad_scene(str(tmp_path)), "--threads", "0")
    assert r.exit_code == 2 and "--threads" in r.output


def test_memory_estimate_refuses_with_the_figure():
    with pytest.raises(UserError, match=r"needs about 16\.0 GiB, but only 1\.0 GiB"):
        check_fits(16384, 16384, 0, 0, "scene.toml", available=2**30)
    check_fits(64, 64, 100, 100, "scene.toml", available=2**30)  # fits: no error
    # A frame buffer already allocated (passed in as out) is not counted twice.
    need = estimate_bytes(4096, 4096, 0, 0)
    frame = 4096 * 4096 * 12
    with pytest.raises(UserError):
        check_fits(4096, 4096, 0, 0, "scene.toml", available=need - frame)
    check_fits(4096, 4096, 0, 0, "scene.toml", available=need - frame, held=frame)


def test_failed_write_keeps_the_old_image(tmp_path, monkeypatch):
    import OpenImageIO as oiio

    from gouraud.io import image as image_io

    out = tmp_path / "keep.png"
    out.write_bytes(b"old image")

    class Broken:
        has_error = False

        def __init__(self, real):
            self.real = real

        def open(self, *a):
            return self.real.open(*a)

        def write_image(self, *a):
            return False

        def close(self):
            return self.real.close()

        def geterror(self):
            return "disk full (simulated)"

    real_create = oiio.ImageOutput.create
    monkeypatch.setattr(image_io, "_create_output", lambda p: Broken(real_create(p)))
    with pytest.raises(UserError, match="disk full"):
        image_io.write_image(str(out), np.zeros((4, 4, 3), np.float32))
    assert out.read_bytes() == b"old image"
    assert [f for f in os.listdir(tmp_path) if f.startswith(".tmp-")] == []


# ---- Fuzzing -------------------------------------------------------------------------------

toml_scalar = st.one_of(st.integers(-10**6, 10**6), st.floats(allow_nan=True, allow_infinity=True),
                        st.booleans(), st.text(max_size=8))
toml_value = st.recursive(toml_scalar, lambda inner: st.lists(inner, max_size=4), max_leaves=6)
KEYS = ["image", "camera", "ambient", "render", "width", "height", "eye", "target", "up", "fov_y",
        "near", "far", "color", "intensity", "shading", "q", "type", "direction", "position",
        "mesh", "material", "ks", "shininess", "outputs", "zzz"]


def toml_literal(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if v != v:
            return "nan"
        if v in (float("inf"), float("-inf")):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.encode("unicode_escape").decode("ascii").replace('"', '\\"') + '"'
    return "[" + ", ".join(toml_literal(x) for x in v) + "]"


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(st.sampled_from(["image", "camera", "ambient", "render", "lights",
                                           "objects", "objects.material"]),
                          st.sampled_from(KEYS), toml_value), max_size=8))
def test_fuzz_scene_parser(tmp_path, entries):
    write(str(tmp_path / "m.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    lines = ["[[objects]]", 'mesh = "m.obj"']
    tables = {}
    for table, key, value in entries:
        tables.setdefault(table, {})[key] = value
    for table, kv in tables.items():
        header = f"[[{table}]]" if table == "lights" else f"[{table}]"
        if table == "objects":
            header = "[[objects]]"
        lines.append(header)
        lines += [f"{k} = {toml_literal(v)}" for k, v in kv.items()]
    path = tmp_path / "fuzz.toml"
    path.write_text("\n".join(lines) + "\n")
    out = tmp_path / "fuzz.png"
    r = run("render", str(path), "-o", str(out), "--width", "16", "--height", "12")
    assert r.exit_code in (0, 1), r.output
    assert "Traceback" not in r.output and "internal error" not in r.output, r.output
    if r.exit_code == 1:
        assert r.output.startswith("error: "), r.output
    else:
        assert np.isfinite(read_image(str(out))).all()


def mutate(data, rng):
    data = bytearray(data)
    for _ in range(rng.integers(1, 6)):
        op = rng.integers(0, 3)
        pos = int(rng.integers(0, max(len(data), 1)))
        if op == 0 and data:
            data[pos % len(data)] = int(rng.integers(0, 256))
        elif op == 1:
            del data[pos:pos + int(rng.integers(1, 64))]
        else:
            data[pos:pos] = bytes(rng.integers(0, 256, int(rng.integers(1, 16))).astype(np.uint8))
    return bytes(data)


FUZZ_PLY = gen.ply_bytes(gen.noisy(gen.icosphere(1)), "ascii", normals=False, extra=True)
SMALL_OBJ = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nvn 0 0 1\nf 1//1 2//1 3//1\nf 1//1 3//1 4//1\n"


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.integers(0, 2**32 - 1), st.sampled_from(["obj", "ply", "stl", "off"]),
       st.booleans())
def test_fuzz_mesh_loading(tmp_path, seed, ext, random_bytes):
    rng = np.random.default_rng(seed)
    if random_bytes:
        data = rng.integers(0, 256, int(rng.integers(0, 400))).astype(np.uint8).tobytes()
    else:
        base = SMALL_OBJ
        if ext == "ply":
            # A real scan's header and first rows where the shared folder has one, else a
            # generated PLY of the same kind (ASCII, an extra vertex property).
            base = (open(mesh_path("bunny.ply"), "rb").read()[:4000] if mesh_path("bunny.ply")
                    else FUZZ_PLY)
        data = mutate(base, rng)
    p = tmp_path / f"fuzz.{ext}"
    p.write_bytes(data)
    out = tmp_path / "fuzz.png"
    r = run("render", str(p), "-o", str(out), "--width", "16", "--height", "12")
    assert r.exit_code in (0, 1), r.output
    assert "Traceback" not in r.output and "internal error" not in r.output, r.output
    if r.exit_code == 0:
        assert np.isfinite(read_image(str(out))).all()


def test_a_mesh_with_millions_of_triangles_renders(tmp_path):
    # 2 x 710^2 = 1,008,200 triangles, built in memory (writing and parsing an OBJ of that size
    # would only test trimesh).
    from gouraud.pipeline import WorldMesh
    from tests.render_helpers import render
    from gouraud.io.scene import Camera, Light, Scene, SceneObject

    n = 710
    ys, xs = np.mgrid[0:n + 1, 0:n + 1]
    pos = np.stack([xs.ravel() / n * 2 - 1, ys.ravel() / n * 2 - 1,
                    0.1 * np.sin(xs.ravel() * 0.05)], axis=1)
    nrm = np.tile([0.0, 0.0, 1.0], (len(pos), 1))
    a = (ys[:-1, :-1] * (n + 1) + xs[:-1, :-1]).ravel()
    faces = np.concatenate([np.stack([a, a + 1, a + n + 2], 1), np.stack([a, a + n + 2, a + n + 1], 1)])
    world = WorldMesh(pos, nrm, faces.astype(np.int32), np.zeros(len(pos), np.int32),
                      np.zeros(len(faces), np.int32))
    scene = Scene(source="<grid>", width=96, height=96,
                  camera=Camera((0.0, 0.0, 3.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 45.0, 0.5, 10.0),
                  lights=(Light("directional", (0.0, 0.0, -1.0)),), objects=(SceneObject("<grid>"),))
    r = render(scene, world=world)
    assert r.stats["triangles_in"] > 1_000_000
    assert np.isfinite(r.image).all() and (r.extras["vis"].face >= 0).mean() > 0.5


def test_available_bytes_reads_memavailable():
    # The fast raw read must agree with reading /proc/meminfo line by line.
    import os

    from gouraud.memory import _read_available_bytes

    if not os.path.exists("/proc/meminfo"):
        pytest.skip("no /proc/meminfo")
    with open("/proc/meminfo") as fh:
        kib = [int(line.split()[1]) for line in fh if line.startswith("MemAvailable:")]
    got = _read_available_bytes()  # the reading itself, not one reused from a render
    assert kib and abs(got - kib[0] * 1024) < 64 * 2**20  # memory moves between the two reads


def test_available_bytes_reuses_a_recent_reading(monkeypatch):
    # Within AVAILABLE_REUSE_S a reading is reused (the per-frame check costs nothing in a run
    # of frames); after it, memory is read again.
    from gouraud import memory

    reads = []
    monkeypatch.setattr(memory, "_read_available_bytes", lambda: reads.append(1) or len(reads))
    monkeypatch.setattr(memory, "_last_available", (-memory.AVAILABLE_REUSE_S, None))
    assert memory.available_bytes(now=100.0) == 1
    assert memory.available_bytes(now=100.0 + 0.9 * memory.AVAILABLE_REUSE_S) == 1
    assert memory.available_bytes(now=100.0 + 1.1 * memory.AVAILABLE_REUSE_S) == 2
    assert len(reads) == 2
