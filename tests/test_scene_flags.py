"""The scene flags of `render` and `compare` on a bare mesh (--up, --azimuth, --elevation, --fov,
--background, --color, --ks, --shininess, --light-dir) and --set KEY=VALUE: what they change,
checked against numpy geometry, and their errors."""
import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from gouraud_cli.main import main
from gouraud.errors import UserError
from gouraud.io.scene import load_scene, parse_setting, scene_for_mesh
from tests.conftest import SCENES
from tests.render_helpers import QUAD_OBJ, quad_scene, read_image, write

# A 2x2 square standing in the XZ plane (normal -Y), as a Z-up file would hold a wall.
WALL_OBJ = """
    v -1 0 0
    v 1 0 0
    v 1 0 2
    v -1 0 2
    f 1 2 3
    f 1 3 4
    """


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def render_stats(tmp_path, mesh, *flags):
    out, stats = tmp_path / "o.tif", tmp_path / "s.json"
    r = run("render", mesh, "-o", out, "--width", 64, "--height", 48, "--stats-json", stats,
            *flags)
    assert r.exit_code == 0, r.output
    return json.loads(stats.read_text()), read_image(out)


def eye_direction(stats):
    eye, target = (np.array(stats["camera"][k]) for k in ("eye", "target"))
    d = eye - target
    return d / np.linalg.norm(d)


def test_up_z_sees_a_z_up_wall_face_on(tmp_path):
    mesh = write(str(tmp_path / "wall.obj"), WALL_OBJ)
    default, _ = render_stats(tmp_path, mesh)
    z_up, _ = render_stats(tmp_path, mesh, "--up", "+z")
    assert default["pixels_covered"] == 0          # seen edge-on from +Z
    assert z_up["pixels_covered"] > 0.2 * 64 * 48  # from -Y: face on
    assert np.allclose(eye_direction(z_up), [0, -1, 0], atol=1e-12)


@pytest.mark.parametrize("up, azimuth, elevation", [
    ("+y", 90, 0), ("+y", 0, 30), ("+z", 90, 45), ("-y", 30, -20), ("+x", 0, 60)])
def test_view_direction_from_angles(tmp_path, up, azimuth, elevation):
    # The eye direction from first principles: start at the front axis (+Z, or -Y for a Z up
    # axis), turn about `up` by azimuth towards up x front, then tilt towards `up`.
    axis = {"+y": [0, 1, 0], "-y": [0, -1, 0], "+z": [0, 0, 1], "+x": [1, 0, 0]}[up]
    front = np.array([0.0, -1.0, 0.0]) if up == "+z" else np.array([0.0, 0.0, 1.0])
    u = np.array(axis, float)
    side = np.cross(u, front)
    a, e = math.radians(azimuth), math.radians(elevation)
    expected = math.cos(e) * (math.cos(a) * front + math.sin(a) * side) + math.sin(e) * u
    mesh = write(str(tmp_path / "quad.obj"), QUAD_OBJ)
    stats, _ = render_stats(tmp_path, mesh, "--up", up, "--azimuth", azimuth,
                            "--elevation", elevation)
    assert np.allclose(eye_direction(stats), expected, atol=1e-9)


def test_default_view_and_light_unchanged(tmp_path):
    scene = scene_for_mesh(write(str(tmp_path / "quad.obj"), QUAD_OBJ))
    assert scene.camera is None and np.allclose(scene.lights[0].vector, [1, -1, -1])
    assert scene.framing.fov_y == 40.0 and scene.framing.up == (0.0, 1.0, 0.0)


def test_fov_narrows_the_view(tmp_path):
    mesh = write(str(tmp_path / "quad.obj"), QUAD_OBJ)
    wide, _ = render_stats(tmp_path, mesh, "--fov", 60)
    narrow, _ = render_stats(tmp_path, mesh, "--fov", 20)
    assert wide["camera"]["fov_y"] == 60 and narrow["camera"]["fov_y"] == 20
    # The framing keeps the bounding sphere in view: the same coverage, a farther eye.
    assert np.linalg.norm(narrow["camera"]["eye"]) > 2 * np.linalg.norm(wide["camera"]["eye"])


def test_material_light_background_flags_analytic(tmp_path):
    # A quad facing the camera, lit along its normal: every covered pixel is
    # ka*Ia*albedo + kd*albedo*1 (ks = 0), every other one the background.
    mesh = write(str(tmp_path / "quad.obj"), QUAD_OBJ)
    stats, img = render_stats(tmp_path, mesh, "--light-dir", "0,0,-1", "--color", "1,0.5,0",
                              "--ks", 0, "--background", "0,0,0.25", "--shading", "phong")
    covered = img[24, 32]
    expected = (0.05 + 0.7) * np.array([1.0, 0.5, 0.0])
    assert np.allclose(covered, expected, atol=1e-6)
    assert np.allclose(img[0, 0], [0, 0, 0.25])


def test_shininess_and_ks_reach_every_object(tmp_path):
    scene_path = f"{SCENES}/shapes.toml"
    from gouraud.api import flag_settings

    scene = load_scene(scene_path, flag_settings(ks=0.9, shininess=7.0))
    assert len(scene.objects) > 1
    assert all(o.material.ks == 0.9 and o.material.shininess == 7.0 for o in scene.objects)


def test_set_overrides_any_key(tmp_path):
    path = quad_scene(str(tmp_path))
    scene = load_scene(path, [parse_setting("render.q=0.005"), parse_setting("render.shading=phong"),
                              parse_setting("lights[0].intensity=2"),
                              parse_setting("objects[0].material.color=[0.1, 0.2, 0.3]"),
                              parse_setting('lights[1]={type = "point", position = [0, 2, 0]}')])
    assert scene.render.q == 0.005 and scene.render.shading == "phong"
    assert scene.lights[0].intensity == 2 and scene.lights[1].type == "point"
    assert scene.objects[0].material.color == (0.1, 0.2, 0.3)


def test_set_on_a_bare_mesh_sees_the_key_light(tmp_path):
    mesh = write(str(tmp_path / "quad.obj"), QUAD_OBJ)
    scene = scene_for_mesh(mesh, [parse_setting("lights[0].intensity=3"),
                                  parse_setting("camera.up=[0, 0, 1]")])
    assert len(scene.lights) == 1 and scene.lights[0].intensity == 3
    # The key light turned with the view: from the upper left as the camera sees it.
    from gouraud.geometry.camera import framing_basis

    toward_eye, right, up = framing_basis(scene.framing)
    assert np.allclose(scene.lights[0].vector, right - up - toward_eye)


@pytest.mark.parametrize("setting, message", [
    ("render.qq=1", "--set render.qq: unknown key (did you mean 'q'?)"),
    ("image.width=0", "--set image.width: 0 is out of range [1, 16384]"),
    ("camera.fov_y=200", "--set camera.fov_y: 200 is out of range (0, 180)"),
    ("render.shading=blinn", "--set render.shading: 'blinn' is not one of"),
    ("objects[*].material.ks=abc", "--set objects[*].material.ks: objects[0].material.ks: "
                                   "expected a number"),
    ("lights[4].intensity=1", "--set lights[4].intensity: lights[4]: no such entry"),
    ("image.background=[1,2", "--set image.background: cannot read the value"),
    ("image..width=1", "is not a key name"),
    ("no_equals_sign", "is not KEY=VALUE"),
])
def test_set_errors(tmp_path, setting, message):
    # A bad --set is a usage error (exit 2, as click's own): one line naming the setting, not
    # the scene file it was applied to.
    path = quad_scene(str(tmp_path))
    out = tmp_path / "x.png"
    r = run("render", path, "-o", out, "--set", setting)
    assert r.exit_code == 2, r.output
    assert message in r.stderr and "Traceback" not in r.output
    if setting != "no_equals_sign":  # click's own usage message for a malformed --set
        assert len(r.stderr.strip().splitlines()) == 1 and r.stderr.startswith("error: ")
        assert path not in r.stderr
    assert not out.exists()


@pytest.mark.parametrize("command", ["render", "compare"])
def test_set_errors_on_a_bare_mesh_name_the_setting(tmp_path, command):
    mesh = write(str(tmp_path / "wall.obj"), WALL_OBJ)
    r = run(command, mesh, "--set", "lights[0].intensity=-1", "--set", "render.q=0.01",
            *(["-o", tmp_path / "x.png"] if command == "render" else
              ["--out-dir", tmp_path / "c", "--no-flip"]))
    assert r.exit_code == 2, r.output
    assert r.stderr.strip() == "error: --set lights[0].intensity: -1 is out of range [0, 1e+06]"


def test_a_bad_scene_file_stays_the_files_error(tmp_path):
    # The file's own bad key is the file's (exit 1), whatever --set adds beside it.
    path = quad_scene(str(tmp_path), extra="[render]\n        q = -1")
    for extra in ([], ["--set", "render.shading=phong"], ["--set", "image.width=0"]):
        r = run("render", path, "-o", tmp_path / "x.png", *extra)
        assert r.exit_code == 1, r.output
        assert r.stderr.strip() == f"error: {path}: render.q: -1 is out of range [0, inf]"
    # ... and a --set that repairs it is fine.
    assert run("render", path, "-o", tmp_path / "x.png", "--width", 16, "--height", 12,
               "--set", "render.q=0.01").exit_code == 0


def test_angles_need_an_automatic_camera(tmp_path):
    # A flag the scene's own checks refuse is a usage error naming the flag.
    r = run("render", quad_scene(str(tmp_path)), "-o", tmp_path / "x.png", "--azimuth", 10)
    assert r.exit_code == 2
    assert r.stderr.startswith("error: --azimuth: only for a camera framed automatically")
    r = run("render", quad_scene(str(tmp_path)), "-o", tmp_path / "x.png", "--color", "2e7")
    assert r.exit_code == 2
    assert r.stderr.startswith("error: --color: objects[0].material.color[0]: ")


@pytest.mark.parametrize("flags", [("--up", "+w"), ("--elevation", "90"), ("--fov", "0"),
                                   ("--color", "1,2"), ("--light-dir", "0,0,0"), ("--ks", "-1")])
def test_flag_values_are_usage_errors(tmp_path, flags):
    r = run("render", quad_scene(str(tmp_path)), "-o", tmp_path / "x.png", *flags)
    assert r.exit_code == 2 and "Traceback" not in r.output


def test_compare_takes_the_same_flags(tmp_path):
    mesh = write(str(tmp_path / "wall.obj"), WALL_OBJ)
    r = run("compare", mesh, "--out-dir", tmp_path / "c", "--methods", "gouraud,phong",
            "--no-flip", "--repeats", 1, "--width", 32, "--height", 24, "--up", "+z",
            "--set", "objects[0].material.shininess=8")
    assert r.exit_code == 0, r.output
    assert read_image(tmp_path / "c" / "wall_phong.png").std() > 0.01   # not background only


def test_parse_setting_values():
    assert parse_setting("render.q = 0.5") == ("render.q", 0.5)
    assert parse_setting("render.shading=phong") == ("render.shading", "phong")
    assert parse_setting("a.b=true") == ("a.b", True)
    assert parse_setting("a=[1, 2, 3]") == ("a", [1, 2, 3])
    with pytest.raises(UserError):
        parse_setting("=3")


def test_cross3_has_the_bits_of_np_cross(rng):
    # The camera's cross product (geometry/camera.py) must not move a pixel: same bits as
    # np.cross, over coordinates spanning many orders of magnitude and both signs.
    from gouraud.geometry.camera import cross3

    v = rng.choice([-1.0, 1.0], size=(2000, 2, 3)) * 10.0 ** rng.uniform(-8, 8, (2000, 2, 3))
    got = np.array([cross3(a, b) for a, b in v])
    np.testing.assert_array_equal(got.view(np.uint64), np.cross(v[:, 0], v[:, 1]).view(np.uint64))
