"""Scenes whose images are known in closed form (furnace-style tests)."""
import numpy as np
import pytest

from tests.render_helpers import render
from gouraud.io.scene import load_scene, with_overrides
from tests.conftest import any_mesh
from tests.render_helpers import quad_scene
from tests.tolerances import ANALYTIC_ATOL, FLAT_NORMALS_ATOL

MODES = ["flat", "gouraud", "phong"]


@pytest.mark.parametrize("mode", MODES)
def test_quad_lit_along_normal_is_ka_ia_plus_kd_il(tmp_path, mode):
    path = quad_scene(str(tmp_path), material="color = [1.0, 1.0, 1.0]\nka = 0.5\nkd = 0.7\nks = 0.0")
    scene = with_overrides(load_scene(path), shading=mode)
    result = render(scene)
    covered = result.extras["vis"].face >= 0
    assert covered.mean() > 0.3  # the quad fills a third of the view
    expected = 0.5 * 0.3 + 0.7 * 0.9
    np.testing.assert_allclose(result.image[covered], expected, atol=ANALYTIC_ATOL)
    np.testing.assert_allclose(result.image[~covered], 0.0)


def test_quad_with_no_lights_is_ambient_only(tmp_path):
    path = quad_scene(str(tmp_path), material="color = [1.0, 0.5, 0.25]\nka = 0.5", lights="")
    for mode in MODES:
        result = render(with_overrides(load_scene(path), shading=mode))
        covered = result.extras["vis"].face >= 0
        expected = np.broadcast_to(np.array([1.0, 0.5, 0.25]) * 0.15, result.image[covered].shape)
        np.testing.assert_allclose(result.image[covered], expected, atol=ANALYTIC_ATOL)


@pytest.mark.parametrize("name", ["cube_compressed.obj", "flat_cube"])
def test_flat_normals_gouraud_equals_phong(tmp_path, name):
    # The cube's file normals are flat: with a directional light and no specular (whose H varies
    # across a face under a local viewer), the lighting is constant over each face, so Gouraud,
    # Phong and flat agree up to interpolation rounding.
    mesh = any_mesh(name)
    path = tmp_path / "cube.toml"
    path.write_text(f"""
[image]
width = 96
height = 96
[camera]
eye = [2.5, 2.0, 3.0]
target = [0.0, 0.0, 0.0]
[[lights]]
type = "directional"
direction = [-0.3, -1.0, -0.5]
[[objects]]
mesh = "{mesh}"
[objects.material]
ks = 0.0
""")
    scene = load_scene(str(path))
    g = render(with_overrides(scene, shading="gouraud"))
    p = render(with_overrides(scene, shading="phong"))
    f = render(with_overrides(scene, shading="flat"))
    np.testing.assert_array_equal(g.extras["vis"].face, p.extras["vis"].face)
    np.testing.assert_allclose(g.image, p.image, atol=FLAT_NORMALS_ATOL)
    np.testing.assert_allclose(f.image, p.image, atol=FLAT_NORMALS_ATOL)
    assert (g.extras["vis"].face >= 0).mean() > 0.2


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("names", [("bunny.ply", "suzanne.obj", "cylinder.obj"),
                                   ("scan_with_defects", "uv_sphere_seams", "creased_cylinder")],
                         ids=["shared", "generated"])
def test_no_nan_or_inf_on_meshes(mode, names):
    from gouraud.io.scene import scene_for_mesh

    for name in names:
        scene = with_overrides(scene_for_mesh(any_mesh(name)), width=96, height=72,
                               shading=mode)
        result = render(scene)
        assert np.isfinite(result.image).all()
        assert (result.extras["vis"].face >= 0).mean() > 0.05
