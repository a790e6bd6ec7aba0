"""The effect plan: only what a scene calls for is simulated, and the stats say so."""
import os
from dataclasses import replace

import numpy as np
from click.testing import CliRunner

from gouraud_cli.main import main
from tests.render_helpers import render
from gouraud.plan import plan_effects
from gouraud.io.scene import load_scene, with_overrides
from gouraud.kernels.lighting import TERMS_AMBIENT_DIFFUSE
from tests.conftest import SCENES
from tests.render_helpers import quad_scene, read_image
from tests.tolerances import ANALYTIC_ATOL, HALF_FLOAT_NORM_ATOL


def matte(scene):
    return replace(scene, objects=tuple(replace(o, material=replace(o.material, ks=0.0))
                                        for o in scene.objects))


def skipped_names(stats):
    return {s["effect"] for s in stats["skipped"]}


def test_diffuse_only_scene_runs_no_classification():
    scene = with_overrides(matte(load_scene(f"{SCENES}/lowpoly_sphere.toml")), width=96,
                           height=72)
    plan = plan_effects(with_overrides(scene, shading="adaptive"))
    assert plan.terms == TERMS_AMBIENT_DIFFUSE and plan.split_objects == ()
    a = render(with_overrides(scene, shading="adaptive"))
    g = render(with_overrides(scene, shading="gouraud"))
    assert "highlight_split" in skipped_names(a.stats)
    assert not any(e.startswith("specular") for e in a.stats["effects"])
    assert "split_2" not in a.stats and "split" not in a.extras
    assert a.stats["timings_ms"]["split"] == 0.0
    assert a.stats["lighting_terms"] == "ambient+diffuse"
    np.testing.assert_array_equal(a.image, g.image)


def test_diffuse_only_image_matches_the_diffuse_formula(tmp_path):
    # ks = 0 on the analytic quad: every pixel is ka*Ia + kd*Il, through the specialised kernel.
    path = quad_scene(str(tmp_path), material="color = [1.0, 1.0, 1.0]\nka = 0.5\nkd = 0.7\nks = 0.0")
    for mode in ("gouraud", "adaptive", "phong"):
        r = render(with_overrides(load_scene(path), shading=mode))
        assert r.stats["lighting_terms"] == "ambient+diffuse"
        covered = r.extras["vis"].face >= 0
        np.testing.assert_allclose(r.image[covered], 0.5 * 0.3 + 0.7 * 0.9, atol=ANALYTIC_ATOL)


def test_no_lights_renders_ambient_only(tmp_path):
    path = quad_scene(str(tmp_path), material="color = [1.0, 0.5, 0.25]\nka = 0.5\nks = 0.8",
                      lights="")
    for mode in ("gouraud", "adaptive", "phong"):
        r = render(with_overrides(load_scene(path), shading=mode))
        assert r.stats["effects"][0] == "ambient"
        assert not any(e.startswith(("diffuse", "specular", "highlight")) for e in r.stats["effects"])
        assert {"diffuse", "specular"} <= skipped_names(r.stats)
        assert r.stats["lighting_terms"] == "ambient"
        covered = r.extras["vis"].face >= 0
        expected = np.broadcast_to(np.array([1.0, 0.5, 0.25]) * 0.15, r.image[covered].shape)
        np.testing.assert_allclose(r.image[covered], expected, atol=ANALYTIC_ATOL)


def test_matte_object_beside_a_shiny_one_is_not_split():
    scene = with_overrides(load_scene(f"{SCENES}/shapes.toml"), width=160, height=90,
                           shading="adaptive")
    r = render(scene)
    split = r.extras["split"]
    ground = 2  # the third object, ks = 0
    parents_ground = r.extras["world"].face_material == ground
    assert parents_ground.sum() == 2  # its two triangles, whole
    assert (split.face_class[parents_ground] == 0).all()
    assert split.face_class[~parents_ground].max() > 0  # the shiny ones were split
    assert "highlight_split[object 2]" in skipped_names(r.stats)


def test_requested_outputs_appear_and_others_do_not(tmp_path):
    scene = os.path.join(SCENES, "lowpoly_sphere.toml")
    runner = CliRunner()
    out = tmp_path / "a.png"
    r = runner.invoke(main, ["render", scene, "-o", str(out), "--width", "64", "--height", "48",
                             "--shading", "adaptive"])
    assert r.exit_code == 0, r.output
    assert sorted(os.listdir(tmp_path)) == ["a.png"]
    r = runner.invoke(main, ["render", scene, "-o", str(out), "--width", "64", "--height", "48",
                             "--shading", "adaptive", "--debug-splits", str(tmp_path / "s.png"),
                             "--depth", str(tmp_path / "d.exr"), "--normals",
                             str(tmp_path / "n.exr"), "--error-map", str(tmp_path / "e.png"),
                             "--stats-json", str(tmp_path / "st.json")])
    assert r.exit_code == 0, r.output
    assert sorted(os.listdir(tmp_path)) == ["a.png", "d.exr", "e.png", "n.exr", "s.png", "st.json"]
    depth = read_image(str(tmp_path / "d.exr"))
    normals = read_image(str(tmp_path / "n.exr"))
    # Camera-space depth: 0 on background, the eye's distance along the view axis elsewhere.
    assert depth.shape == (48, 64, 1) and depth.min() == 0.0 and depth.max() > 0.0
    covered = depth[..., 0] > 0
    np.testing.assert_allclose(np.linalg.norm(normals[covered], axis=1), 1.0,
                               atol=HALF_FLOAT_NORM_ATOL)  # half floats
    import json
    stats = json.loads((tmp_path / "st.json").read_text())
    assert {"output[debug_splits]", "output[depth]", "output[normals]", "output[error]",
            "phong_reference[error map]"} <= set(stats["effects"])


def test_scene_outputs_key_writes_default_names(tmp_path):
    text = open(os.path.join(SCENES, "lowpoly_sphere.toml")).read()
    text = text.replace('mesh = "meshes/', f'mesh = "{SCENES}/meshes/')
    text = text.replace('shading = "gouraud"', 'shading = "adaptive"\noutputs = ["depth", "debug_splits"]')
    path = tmp_path / "s.toml"
    path.write_text(text)
    r = CliRunner().invoke(main, ["render", str(path), "-o", str(tmp_path / "img.png"),
                                  "--width", "32", "--height", "24"])
    assert r.exit_code == 0, r.output
    assert sorted(os.listdir(tmp_path)) == ["img.png", "img_debug_splits.png", "img_depth.exr",
                                            "s.toml"]


def test_explain_prints_the_plan(tmp_path):
    r = CliRunner().invoke(main, ["render", os.path.join(SCENES, "shapes.toml"), "-o",
                                  str(tmp_path / "x.png"), "--width", "32", "--height", "24",
                                  "--explain"])
    assert r.exit_code == 0
    assert "+ specular[light 0]" in r.output
    assert "- highlight_split: shading 'gouraud' does not split triangles" in r.output


def test_kernels_compile_once(tmp_path):
    from gouraud import warmup
    from gouraud.kernels import lighting as shading
    from gouraud.kernels import tiles
    # One machine-code version per kernel whatever the scene's effects: the mask is a run-time
    # value that picks passes (a specialisation per mask did not survive numba's disk cache).
    # Warm up (which renders a grid large enough for the parallel paths) every mode with two
    # different masks, then each kernel must have exactly one signature, and the tile kernel
    # one per pixel pass (its shade function is a compile-time argument).
    matte = quad_scene(str(tmp_path / "matte"), material="ks = 0.0")
    shiny = quad_scene(str(tmp_path / "shiny"), material="ks = 0.8")
    for path in (matte, shiny):
        for mode in ("flat", "gouraud", "phong", "hybrid"):
            warmup.warm_up(with_overrides(load_scene(path), shading=mode))
    assert len(shading._shade_vertices.signatures) == 1
    assert len(tiles._tiles.signatures) == len(tiles.SHADE)
