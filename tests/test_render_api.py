"""gouraud.render from a path, a trimesh.Trimesh or arrays: same images as the scene path, an
Image with linear, sRGB and PNG views, checked arguments; the README example runs; importing
the library sets no process-wide setting."""
import os
import re
import subprocess
import sys

import numpy as np
import pytest

import gouraud
from gouraud.errors import UserError
from tests import mesh_generators as gen
from tests.conftest import PROJECT


@pytest.fixture
def sphere_file(tmp_path):
    return gen.write(str(tmp_path / "s.obj"), gen.obj_text(gen.bumpy_sphere(2), normals=False))


def srgb8_reference(linear):
    """float64 sRGB curve (IEC 61966-2-1), rounded to 8 bits."""
    c = np.clip(linear.astype(np.float64), 0, 1)
    s = np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)
    return np.round(s * 255)


def test_path_trimesh_and_arrays_render_the_same_image(sphere_file):
    import trimesh

    kw = dict(width=64, height=48, shading="phong", material={"ks": 0.5, "shininess": 80})
    from_path = gouraud.render(sphere_file, **kw)
    tm = trimesh.load(sphere_file, process=False)
    from_trimesh = gouraud.render(tm, **kw)
    from_arrays = gouraud.render(np.asarray(tm.vertices), faces=np.asarray(tm.faces), **kw)
    # The scene-file route, built by hand: the same scene through the old interface.
    scene = gouraud.scene_for_mesh(sphere_file)
    from dataclasses import replace
    scene = replace(gouraud.with_overrides(scene, width=64, height=48, shading="phong"),
                    objects=tuple(replace(o, material=replace(o.material, ks=0.5, shininess=80.0))
                                  for o in scene.objects))
    from gouraud.pipeline import render as pipeline_render
    reference = pipeline_render(scene).image
    assert (reference > 0).any(axis=2).mean() > 0.1
    for img in (from_path, from_trimesh, from_arrays):
        np.testing.assert_array_equal(img.linear, reference)


def test_image_views(sphere_file, tmp_path):
    img = gouraud.render(sphere_file, width=40, height=30)
    assert isinstance(img, gouraud.RenderResult) and img.linear is img.image
    assert img.linear.dtype == np.float32 and img.linear.shape == (30, 40, 3)
    assert img.srgb8.dtype == np.uint8 and img.srgb8.shape == (30, 40, 3)
    diff = np.abs(img.srgb8.astype(np.float64) - srgb8_reference(img.linear))
    assert diff.max() <= 1 and (diff == 0).mean() > 0.99  # rounding ties at most one step
    png = tmp_path / "shown.png"
    png.write_bytes(img._repr_png_())
    # The PNG read back by OpenImageIO: the same 8-bit code values.
    np.testing.assert_array_equal(read_raw(str(png)), img.srgb8)
    assert "40x30" in repr(img)


def read_raw(path):
    import OpenImageIO as oiio

    buf = oiio.ImageBuf(path)
    return buf.get_pixels(oiio.UINT8)[..., :3]


def test_camera_lights_material_keywords(sphere_file):
    base = gouraud.render(sphere_file, width=48, height=48, ambient=(0, 0, 0),
                          camera={"eye": [0, 0, 5], "target": [0, 0, 0]},
                          lights={"direction": [0, 0, -1]}, material={"ks": 0.0, "kd": 1.0})
    # Lit head-on with kd = 1 and no ambient: the brightest pixel is close to the albedo 0.8.
    assert 0.7 < base.linear.max() <= 0.8 + 1e-6
    red = gouraud.render(sphere_file, width=48, height=48, ambient=(0, 0, 0),
                         camera={"eye": [0, 0, 5], "target": [0, 0, 0]},
                         lights=[{"direction": [0, 0, -1]}],
                         material={"ks": 0.0, "kd": 1.0, "color": [1, 0, 0]})
    np.testing.assert_allclose(red.linear[..., 0], base.linear[..., 0] / 0.8, rtol=1e-5,
                               atol=1e-6)
    assert red.linear[..., 1:].max() == 0
    assert base.stats["camera"]["eye"] == [0.0, 0.0, 5.0]
    with pytest.warns(UserWarning, match="no triangle is inside the view frustum"):
        back = gouraud.render(sphere_file, width=8, height=8, background=(0.25, 0.5, 1.0),
                              camera={"eye": [0, 0, 5], "target": [0, 0, 10]})  # looking away
    np.testing.assert_array_equal(back.linear[0, 0], [0.25, 0.5, 1.0])


@pytest.mark.parametrize("kwargs,fragment", [
    (dict(material={"ks": -1}), "material.ks"),
    (dict(material={"shine": 3}), "material.shine: unknown key"),
    (dict(lights={"type": "point", "direction": [0, 0, 1]}), "lights[0].direction"),
    (dict(camera={"eye": [0, 0, 1]}), "camera.target: missing"),
    (dict(shading="fancy"), "shading"),
    (dict(width=0), "width"),
    (dict(background=[1, 2]), "background"),
])
def test_bad_arguments_name_the_key(sphere_file, kwargs, fragment):
    with pytest.raises(UserError, match=re.escape(fragment)):
        gouraud.render(sphere_file, **kwargs)


@pytest.mark.parametrize("args,kwargs,fragment", [
    ((np.zeros((3, 3)),), {}, "need faces="),
    (([[0, 0, 0], [1, 0, 0], [0, 1, 0]],), dict(faces=[[0, 1, 5]]), "out of range"),
    (([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]],), dict(faces=[[0, 1, 2]]), "NaN"),
    (([[0, 0, 0], [1, 0, 0], [0, 1, 0]],), dict(faces=[[0.0, 1.0, 2.0]]), "integer"),
    ((object(),), {}, "cannot render a object"),
])
def test_bad_arrays_are_user_errors(args, kwargs, fragment):
    with pytest.raises(UserError, match=re.escape(fragment)):
        gouraud.render(*args, **kwargs)


def test_repairs_warn_from_arrays():
    v = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0]]
    with pytest.warns(UserWarning, match="dropped 1 zero-area faces"):
        img = gouraud.render(v, faces=[[0, 1, 2], [0, 1, 3]], width=8, height=8)
    assert img.warnings and img.stats["triangles_in"] == 1


def test_scene_form_is_kept():
    from gouraud.pipeline import render as pipeline_render

    scene = gouraud.with_overrides(gouraud.load_scene(os.path.join(PROJECT, "scenes",
                                                                   "torus.toml")),
                                   width=48, height=36)
    img = gouraud.render(scene, keep_visibility=True)
    assert "vis" in img.extras
    np.testing.assert_array_equal(img.image, pipeline_render(scene).image)
    image, stats, warnings, extras = img  # still a RenderResult tuple


def readme_example():
    text = open(os.path.join(PROJECT, "README.md"), encoding="utf-8").read()
    block = re.search(r"<!-- python-api-example -->\n```python\n(.*?)```", text, re.S)
    assert block, "README has no marked Python API example"
    return block.group(1)


def test_readme_example_runs():
    # In a fresh interpreter from the project root, as a reader would run it.
    proc = subprocess.run([sys.executable, "-c", readme_example()], cwd=PROJECT,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    lines = dict(l.split(" ", 1) for l in proc.stdout.splitlines())
    assert set(lines) == {"gouraud", "adaptive", "phong"}
    peak = {m: float(re.search(r"peak ([\d.]+)", v).group(1)) for m, v in lines.items()}
    # The point of the project, in the example: plain Gouraud loses the highlight on 8 faces,
    # adaptive recovers it next to Phong.
    assert peak["gouraud"] < 0.8 * peak["phong"] and peak["adaptive"] > 0.9 * peak["phong"]


ENV_PROBE = """
import logging, os, signal, sys, warnings
import numba, numpy as np

def state():
    loggers = {name: (lg.level, len(lg.handlers), lg.propagate, lg.disabled)
               for name, lg in logging.root.manager.loggerDict.items()
               if isinstance(lg, logging.Logger) and (lg.level or lg.handlers or lg.disabled
                                                       or not lg.propagate)}
    return dict(environ=dict(os.environ), root_logger=(logging.root.level,
                len(logging.root.handlers), logging.root.manager.disable), loggers=loggers,
                warnings=list(warnings.filters), numpy_errors=np.geterr(),
                threading_layer=numba.config.THREADING_LAYER, threads=numba.get_num_threads(),
                signals=[signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)])

before = state()
import gouraud
img = gouraud.render([[0, 0, 0], [1, 0, 0], [0, 1, 0]], faces=[[0, 1, 2]], width=8, height=8)
import trimesh
gouraud.render(trimesh.creation.icosphere(1), shading="adaptive", width=8, height=8)
after = state()
changed = sorted(k for k in before if before[k] != after[k])
changed += sorted(f"environ {k}" for k in set(before["environ"]) | set(after["environ"])
                  if before["environ"].get(k) != after["environ"].get(k))
print(changed)
"""


def test_importing_and_rendering_change_no_environment():
    # Nothing process-wide a program using the library did not ask for: environment, logging
    # configuration, warning filters, numpy's error state, Numba's threading layer and thread
    # count, signal handlers.
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    proc = subprocess.run([sys.executable, "-c", ENV_PROBE], env=env, cwd=PROJECT,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


CLI_PROBE = """
import os, sys
from click.testing import CliRunner
from gouraud_cli.main import main
r = CliRunner().invoke(main, ["render", sys.argv[1], "-o", sys.argv[2], "--width", "8",
                              "--height", "8"])
print(r.exit_code, os.environ.get("OMP_WAIT_POLICY"))
"""


@pytest.mark.parametrize("setting,expected", [(None, "PASSIVE"), ("active", "active")])
def test_the_command_asks_for_passive_waiting(sphere_file, tmp_path, setting, expected):
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    if setting:
        env["OMP_WAIT_POLICY"] = setting  # the user's own setting wins
    proc = subprocess.run([sys.executable, "-c", CLI_PROBE, sphere_file,
                           str(tmp_path / "o.png")], env=env, cwd=PROJECT, capture_output=True,
                          text=True, timeout=600)
    assert proc.stdout.split() == ["0", expected], proc.stderr
