"""--depth: float32 linear camera-space depth in channel Z (EXR and TIFF), window depth on
request; read back with OpenImageIO and compared with depth computed in numpy by casting a ray
through each pixel centre."""
import math

import numpy as np
import OpenImageIO as oiio
import pytest
from click.testing import CliRunner

from gouraud_cli.main import main
from tests.render_helpers import write

W, H = 40, 30
EYE = np.array([0.3, 0.8, 6.0])
TARGET = np.array([0.0, 0.0, 0.0])
FOV_Y = 50.0
NEAR, FAR = 0.5, 40.0
# A tilted plane: z = A x + B y + C, far enough for the half floats of an old writer to show.
A, B, C = 0.4, -0.3, -3.0


def plane_scene(folder):
    # A large quad in the plane (corners beyond the view), so every pixel sees it.
    corners = [(-20, -20), (20, -20), (20, 20), (-20, 20)]
    obj = "".join(f"v {x} {y} {A * x + B * y + C}\n" for x, y in corners) + "f 1 2 3\nf 1 3 4\n"
    write(f"{folder}/plane.obj", obj)
    return write(f"{folder}/plane.toml", f"""
        [image]
        width = {W}
        height = {H}
        [camera]
        eye = {EYE.tolist()}
        target = {TARGET.tolist()}
        fov_y = {FOV_Y}
        near = {NEAR}
        far = {FAR}
        [[lights]]
        direction = [0, 0, -1]
        [[objects]]
        mesh = "plane.obj"
        """)


def numpy_depth():
    """(H, W) camera-space depth of the plane at each pixel centre, by ray casting in float64
    with the README's conventions (OpenGL look-at, row 0 at the top, centres at +0.5)."""
    forward = (TARGET - EYE) / np.linalg.norm(TARGET - EYE)
    right = np.cross(forward, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    tan_half = math.tan(math.radians(FOV_Y) / 2)
    xs = ((np.arange(W) + 0.5) / W * 2 - 1) * tan_half * W / H
    ys = (1 - (np.arange(H) + 0.5) / H * 2) * tan_half
    rays = (forward + xs[None, :, None] * right + ys[:, None, None] * up)   # depth 1 per unit t
    normal = np.array([A, B, -1.0])         # the plane: normal . p + C = 0
    t = -(EYE @ normal + C) / (rays @ normal)
    # rays have unit length along forward, so the camera-space depth is t itself.
    return t


def read_z(path):
    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    try:
        spec = inp.spec()
        return spec, np.asarray(inp.read_image("float"))
    finally:
        inp.close()


@pytest.mark.parametrize("ext", [".exr", ".tif"])
def test_camera_depth_matches_ray_casting(tmp_path, ext):
    scene = plane_scene(str(tmp_path))
    depth_path = tmp_path / f"d{ext}"
    r = CliRunner().invoke(main, ["render", scene, "-o", str(tmp_path / "c.png"),
                                  "--depth", str(depth_path)])
    assert r.exit_code == 0, r.output
    spec, z = read_z(depth_path)
    assert spec.nchannels == 1
    if ext == ".exr":   # TIFF stores no channel names (readers call one channel Y)
        assert spec.channelnames == ("Z",)
    assert spec.format == oiio.FLOAT          # 32-bit floats, not half
    expected = numpy_depth()
    assert expected.min() > 3.0 and expected.max() < 20.0
    # float32 storage and float32 barycentrics: a few parts in 1e6 of the depth.
    np.testing.assert_allclose(z[..., 0], expected, rtol=2e-5)
    assert len(np.unique(z)) > W * H // 2   # not quantised to a few hundred values


def test_window_depth_on_request(tmp_path):
    scene = plane_scene(str(tmp_path))
    r = CliRunner().invoke(main, ["render", scene, "-o", str(tmp_path / "c.png"),
                                  "--depth", str(tmp_path / "w.exr"), "--depth-kind", "window"])
    assert r.exit_code == 0, r.output
    spec, z = read_z(tmp_path / "w.exr")
    d = numpy_depth()
    # OpenGL: ndc = (f + n)/(f - n) - 2 f n / ((f - n) d), window = (ndc + 1) / 2.
    ndc = (FAR + NEAR) / (FAR - NEAR) - 2 * FAR * NEAR / ((FAR - NEAR) * d)
    np.testing.assert_allclose(z[..., 0], (ndc + 1) / 2, atol=1e-6)
    assert spec.channelnames == ("Z",) and spec.format == oiio.FLOAT


def test_background_is_zero(tmp_path):
    write(f"{tmp_path}/tri.obj", "v -1 -1 0\nv 1 -1 0\nv 0 1 0\nf 1 2 3\n")
    r = CliRunner().invoke(main, ["render", f"{tmp_path}/tri.obj", "-o", str(tmp_path / "c.png"),
                                  "--width", "32", "--height", "24",
                                  "--depth", str(tmp_path / "d.exr")])
    assert r.exit_code == 0, r.output
    _, z = read_z(tmp_path / "d.exr")
    assert z[0, 0, 0] == 0.0 and z.max() > 0 and np.isfinite(z).all()


def test_camera_depth_refuses_8_bit(tmp_path):
    scene = plane_scene(str(tmp_path))
    r = CliRunner().invoke(main, ["render", scene, "-o", str(tmp_path / "c.png"),
                                  "--depth", str(tmp_path / "d.png")])
    assert r.exit_code == 1 and "needs a float image format" in r.stderr
    assert not (tmp_path / "c.png").exists()
