"""Whole-pipeline properties: determinism across thread counts, mirrored transforms."""
import numba
import numpy as np
import pytest

from tests.render_helpers import render
from gouraud.io.scene import load_scene, with_overrides
from tests.conftest import SCENES
from tests.tolerances import MIRROR_COVERAGE_RTOL, PEAK_RECOVERY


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
    a = render(scene).extras["vis"].face >= 0
    b = render(plain).extras["vis"].face >= 0
    assert a.sum() > 100 and abs(int(a.sum()) - int(b.sum())) < MIRROR_COVERAGE_RTOL * b.sum()


def test_hybrid_equals_gouraud_where_nothing_is_flagged_and_phong_like_where_it_is():
    scene = with_overrides(load_scene(f"{SCENES}/lowpoly_sphere.toml"), width=160, height=120)
    g = render(with_overrides(scene, shading="gouraud"))
    h = render(with_overrides(scene, shading="hybrid"))
    p = render(with_overrides(scene, shading="phong"))
    assert 0 < h.stats["highlight_faces"] < 120
    piece = g.extras["vis"].face
    covered = g.extras["vis"].face >= 0
    from gouraud.surface import highlight_faces
    from gouraud.world import frame_camera, scene_arrays
    world = g.extras["world"]
    materials, lights, _ = scene_arrays(scene)
    flags = highlight_faces(world, materials, lights, np.asarray(frame_camera(scene, world).eye),
                             scene.render)
    unflagged = covered & ~flags[piece]
    np.testing.assert_array_equal(h.image[unflagged], g.image[unflagged])
    # The highlight lies on flagged faces: hybrid shows Phong's peak there, Gouraud does not.
    assert h.image.max() >= PEAK_RECOVERY * p.image.max() > g.image.max()


@pytest.mark.parametrize("mode", ["gouraud", "adaptive", "phong", "hybrid"])
def test_scenes_rendered_again_reuse_unchanged_tables(mode):
    # A scene's plan and material/light tables are reused across renders (pipeline
    # _scene_tables): after renders of the scene and of a different one, the tables must still
    # equal freshly built ones (no stage wrote into them), the images must repeat exactly, and
    # the other scene must not get the first one's tables.
    from dataclasses import replace

    from gouraud.pipeline import _scene_tables
    from gouraud.plan import plan_effects
    from gouraud.world import scene_arrays

    scene = with_overrides(load_scene(f"{SCENES}/torus.toml"), width=96, height=72, shading=mode)
    red = replace(scene, lights=tuple(replace(l, color=(1.0, 0.2, 0.2)) for l in scene.lights))
    first = render(scene).image
    other = render(red).image
    again = render(scene).image
    np.testing.assert_array_equal(first, again)
    assert np.abs(other - first).max() > 0.05
    plan, arrays = _scene_tables(scene)
    assert plan == plan_effects(scene)
    for cached, fresh in zip(arrays, scene_arrays(scene, plan.active_lights)):
        np.testing.assert_array_equal(cached, fresh)


def test_scene_with_array_values_renders_as_with_tuples():
    # Scenes and cameras built in code may hold numpy arrays (unhashable): the per-scene caches
    # fall back to building the tables each time, with the same image.
    from dataclasses import replace

    from gouraud.world import frame_camera, load_world

    scene = with_overrides(load_scene(f"{SCENES}/lowpoly_sphere.toml"), width=64, height=48)
    cam = frame_camera(scene, load_world(scene, []))
    as_tuples = replace(scene, camera=cam)
    as_arrays = replace(scene, camera=replace(cam, eye=np.asarray(cam.eye)),
                        ambient=np.asarray(scene.ambient))
    np.testing.assert_array_equal(render(as_tuples).image, render(as_arrays).image)
