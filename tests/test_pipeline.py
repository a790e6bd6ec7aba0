"""Whole-pipeline properties: determinism across thread counts, mirrored transforms."""
import numba
import numpy as np
import pytest

from renderer.pipeline import render
from renderer.scene import load_scene, with_overrides
from tests.conftest import SCENES


@pytest.mark.parametrize("mode", ["flat", "gouraud", "phong"])
def test_image_identical_for_one_and_two_threads(mode):
    scene = with_overrides(load_scene(f"{SCENES}/shapes.toml"), width=160, height=90, shading=mode)
    images = []
    for n in (1, 2):
        numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
        images.append(render(scene).image)
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    np.testing.assert_array_equal(images[0], images[1])


def test_mirroring_scale_keeps_faces_front(tmp_path):
    # scale -1 in x mirrors the mesh; winding is flipped with it so back-face culling keeps the
    # visible side.
    text = open(f"{SCENES}/lowpoly_sphere.toml").read().replace(
        'mesh = "meshes/sphere_lowpoly.obj"',
        f'mesh = "{SCENES}/meshes/sphere_lowpoly.obj"\n[objects.transform]\nscale = [-1.0, 1.0, 1.0]')
    path = tmp_path / "m.toml"
    path.write_text(text)
    scene = with_overrides(load_scene(str(path)), width=64, height=48, cull_backfaces=True)
    plain = with_overrides(load_scene(f"{SCENES}/lowpoly_sphere.toml"), width=64, height=48,
                           cull_backfaces=True)
    a = render(scene).extras["vis"].triangle >= 0
    b = render(plain).extras["vis"].triangle >= 0
    assert a.sum() > 100 and abs(int(a.sum()) - int(b.sum())) < 0.02 * b.sum()
