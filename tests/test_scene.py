"""Scene files: values parsed, and every mistake named by file and key."""
import pytest

from gouraud.errors import UserError
from gouraud.io.scene import load_scene, parse_scene_text, with_overrides
from tests.render_helpers import quad_scene, write


def test_parses_values(tmp_path):
    path = quad_scene(str(tmp_path), material="ks = 0.25\nshininess = 12")
    scene = load_scene(path)
    assert (scene.width, scene.height) == (64, 48)
    assert scene.camera.fov_y == 90.0
    assert scene.objects[0].material.ks == 0.25 and scene.objects[0].material.shininess == 12
    assert scene.lights[0].type == "directional"
    assert scene.ambient == pytest.approx((0.3, 0.3, 0.3))


def test_cli_overrides_win(tmp_path):
    scene = with_overrides(load_scene(quad_scene(str(tmp_path))), width=10, shading="phong")
    assert scene.width == 10 and scene.height == 48 and scene.render.shading == "phong"


BAD = [
    ("[image]\nwidht = 3\n", "image.widht: unknown key (did you mean 'width'?)"),
    ("[image]\nwidth = 'big'\n", "image.width: expected an integer"),
    ("[image]\nwidth = -4\n", "image.width: -4 is out of range"),
    ("[camera]\neye = [0,0,1]\ntarget = [0,0,0]\nfov_y = 180\n", "camera.fov_y"),
    ("[camera]\neye = [0,0,1]\ntarget = [0,0,0]\nfov_y = 0\n", "camera.fov_y"),
    ("[camera]\neye = [0,0,1]\ntarget = [0,0,0]\nnear = 5\nfar = 1\n", "camera.near: must be less"),
    ("[camera]\neye = [0,0,1]\ntarget = [0,0,0]\nnear = 0\n", "camera.near"),
    ("[camera]\neye = [0,1,0]\ntarget = [0,0,0]\n", "camera.up: is parallel"),
    ("[[lights]]\ntype = 'spot'\n", "lights[0].type: 'spot' is not one of"),
    ("[[lights]]\ndirection = [0, 0, 0]\n", "lights[0].direction: must not be the zero vector"),
    ("[[lights]]\ndirection = [0, 0, -1]\nintensity = -1\n", "lights[0].intensity"),
    ("[render]\nshading = 'gourad'\n", "(did you mean 'gouraud'?)"),
    ("[image\n", "TOML syntax error"),
    # Found by the fuzzer: a finite but huge intensity overflowed the float32 image.
    ("[ambient]\nintensity = 4.253529459746671e+38\n", "ambient.intensity: 4.253529459746671e+38 is out of range [0, 1e+06]"),
    ("[[lights]]\ndirection = [0, 0, -1]\ncolor = [1e9, 1, 1]\n", "lights[0].color[0]"),
    ("[camera]\neye = [1e300, 0, 1]\ntarget = [0, 0, 0]\n", "camera.eye[0]: 1e+300 is out of range"),
]


@pytest.mark.parametrize("text,message", BAD)
def test_errors_name_file_and_key(tmp_path, text, message):
    write(str(tmp_path / "quad.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    path = str(tmp_path / "s.toml")
    full = text + "\n[[objects]]\nmesh = 'quad.obj'\n" if "objects" not in text else text
    if text.startswith("[image\n"):
        full = text
    write(path, full)
    with pytest.raises(UserError) as info:
        load_scene(path)
    assert str(info.value).startswith(path)
    assert message in str(info.value)


def test_missing_mesh_is_named_relative_to_scene(tmp_path):
    path = write(str(tmp_path / "s.toml"), "[[objects]]\nmesh = 'nope/missing.obj'\n")
    with pytest.raises(UserError, match=r"objects\[0\]\.mesh: file not found: .*nope/missing.obj"):
        load_scene(path)


def test_negative_shininess_and_unknown_material_key(tmp_path):
    write(str(tmp_path / "m.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    for body, msg in [("shininess = -2", "material.shininess"),
                      ("shinyness = 2", "did you mean 'shininess'")]:
        text = f"[[objects]]\nmesh = 'm.obj'\n[objects.material]\n{body}\n"
        with pytest.raises(UserError, match=msg):
            parse_scene_text(text, str(tmp_path / "x.toml"))
