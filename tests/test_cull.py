"""Back-face culling: each mesh's closure found at load (closed, consistently wound, outward),
the auto rule that culls only where the image cannot change, and its overrides."""
import json
import os

import numpy as np
import pytest
from click.testing import CliRunner

import gouraud
from gouraud.errors import UserError
from gouraud.geometry.mesh import mesh_closure, part_labels
from gouraud.io.mesh_file import load_mesh
from gouraud.types import CULL_AUTO, RenderSettings
from gouraud_cli.main import main
from tests import mesh_generators as gen
from tests import naive_mesh
from tests.conftest import GENERATED_NAMES, SCENES, any_mesh
from tests.render_helpers import write

CLOSED = {"icosphere_0": gen.icosphere(0), "icosphere_3": gen.icosphere(3),
          "torus": gen.torus(), "uv_sphere": gen.sphere(),
          "flat_cube": gen.flat_cube(), "creased_cylinder": gen.creased_cylinder(),
          "bumpy_sphere": gen.bumpy_sphere()}


def loaded(tmp_path, mesh, name="m"):
    """The mesh as load_mesh reads it from an OBJ file (the loader's own closure)."""
    return load_mesh(gen.write(str(tmp_path / f"{name}.obj"), gen.obj_text(mesh)))[0]


def picture(mesh, **kw):
    """gouraud.render of a mesh given as arrays at 160x120 (framed from +Z unless camera=)."""
    return gouraud.render(mesh.positions, faces=mesh.faces, normals=mesh.normals, width=160,
                          height=120, warn=False, **kw)


def view(path, azimuth=0.0, elevation=0.0, **overrides):
    """RenderResult of a scene or mesh file at 160x120, a bare mesh framed automatically from
    (azimuth, elevation) degrees."""
    from gouraud.api import load_input
    from gouraud.io.scene import with_overrides
    from gouraud.pipeline import render

    scene = load_input(path, [("camera.azimuth", azimuth), ("camera.elevation", elevation)]
                       if not path.endswith(".toml") else [])
    return render(with_overrides(scene, width=160, height=120, **overrides))


VIEWS = ((0.0, 0.0), (35.0, 25.0), (-120.0, -60.0))


# ---- Closure at load -----------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(CLOSED))
def test_generated_closed_meshes_are_solid(tmp_path, name):
    c = loaded(tmp_path, CLOSED[name]).closure
    assert c.closed and c.consistent and c.solid
    assert (c.open_edges, c.non_manifold_edges, c.inconsistent_edges) == (0, 0, 0)
    assert (c.parts, c.inward_parts) == (1, 0)


def test_flat_cube_welds_its_creases():
    # 24 vertices, none shared by index: only welded positions make its edges meet.
    cube = gen.flat_cube()
    assert naive_mesh.edge_defects(cube.faces)[0] == 24  # by vertex index: each side's rim
    assert mesh_closure(cube.positions, cube.faces).solid


def test_one_flipped_face_is_inconsistent(tmp_path):
    mesh = gen.icosphere(2)
    faces = mesh.faces.copy()
    faces[7] = faces[7, ::-1]
    c = loaded(tmp_path, mesh._replace(faces=faces)).closure
    assert c.closed and not c.consistent and not c.solid
    assert c.inconsistent_edges == 3  # each of its edges now runs the way its neighbour's does


def test_a_removed_face_opens_the_mesh(tmp_path):
    mesh = gen.icosphere(2)
    c = loaded(tmp_path, mesh._replace(faces=np.delete(mesh.faces, 11, axis=0))).closure
    assert not c.closed and c.consistent and not c.solid and c.open_edges == 3


def test_an_inverted_mesh_is_not_outward(tmp_path):
    mesh = gen.torus()
    c = loaded(tmp_path, mesh._replace(faces=mesh.faces[:, ::-1].copy())).closure
    assert c.closed and c.consistent and not c.solid
    assert (c.parts, c.inward_parts) == (1, 1)


def test_an_inverted_part_is_found_beside_an_outward_one():
    # The total volume is positive (the sphere is larger), the small inside-out torus is not.
    big, small = gen.icosphere(3), gen.torus(minor=0.2)
    positions = np.concatenate([big.positions * 3.0, small.positions + [6.0, 0.0, 0.0]])
    faces = np.concatenate([big.faces, small.faces[:, ::-1] + len(big.positions)])
    c = mesh_closure(positions, faces)
    assert c.closed and c.consistent and (c.parts, c.inward_parts) == (2, 1)
    expected = naive_mesh.part_volumes(positions, faces)
    assert expected[0] > 0 > expected[1] and -expected[1] < expected[0]


def test_a_two_sided_fin_encloses_no_volume():
    # A face and its reverse: every edge used twice, in opposite directions, volume zero.
    positions = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.3]])
    c = mesh_closure(positions, np.array([[0, 1, 2], [2, 1, 0]]))
    assert c.closed and c.consistent and not c.solid and c.inward_parts == c.parts == 1


def test_parts_without_face_bits_join_at_positions(monkeypatch):
    # Over the key's bit budget, parts are found from shared positions: the same for parts
    # that touch nowhere.
    from gouraud.geometry import mesh as mesh_module

    a, b = gen.icosphere(1), gen.torus(12, 6)
    positions = np.concatenate([a.positions, b.positions + [4.0, 0.0, 0.0]])
    faces = np.concatenate([a.faces, b.faces[:, ::-1] + len(a.positions)])
    packed = mesh_closure(positions, faces)
    monkeypatch.setattr(mesh_module, "KEY_BITS", 8)
    assert mesh_closure(positions, faces) == packed == (0, 0, 0, 2, 1)


def test_part_labels_kernel_against_its_twin(rng):
    for n, pairs in ((1, 0), (50, 30), (200, 150), (300, 600)):
        a = rng.integers(0, n, pairs).astype(np.int32)
        b = rng.integers(0, n, pairs).astype(np.int32)
        labels, count = part_labels(a, b, np.int64(n))
        expected, expected_count = naive_mesh.part_labels(a, b, n)
        assert count == expected_count
        np.testing.assert_array_equal(labels, expected)
    assert len(part_labels.signatures) == 1


def test_a_world_built_in_code_gets_its_shapes():
    from gouraud.types import WorldMesh
    from gouraud.world import with_shapes

    sphere, torus = gen.icosphere(2), gen.torus(12, 6)
    positions = np.concatenate([sphere.positions, torus.positions + [3.0, 0.0, 0.0]])
    faces = np.concatenate([sphere.faces, torus.faces[:, ::-1] + len(sphere.positions)])
    material = np.repeat([0, 1], [len(sphere.faces), len(torus.faces)]).astype(np.int32)
    world = WorldMesh(positions, positions.copy(), faces.astype(np.int32),
                      np.zeros(len(positions), np.int32), material)
    assert world.shapes is None
    shapes = with_shapes(world, ("ball", "ring")).shapes
    assert [s.name for s in shapes] == ["ball", "ring"]
    assert shapes[0].closure.solid and not shapes[1].closure.solid  # the ring is inside out
    np.testing.assert_array_equal(shapes[1].box_lo, positions[len(sphere.positions):].min(0))


def test_closure_is_the_same_loaded_in_slices(tmp_path, monkeypatch):
    from gouraud.geometry import mesh as mesh_module

    path = gen.write(str(tmp_path / "t.obj"), gen.obj_text(gen.torus(), normals=False))
    whole = load_mesh(path)[0].closure
    monkeypatch.setattr(mesh_module, "CHUNK", 7)
    assert load_mesh(path)[0].closure == whole and whole.solid


# ---- The auto rule ---------------------------------------------------------------------------

def test_the_default_is_auto():
    assert RenderSettings().cull_backfaces == CULL_AUTO


@pytest.mark.parametrize("shading", ["flat", "gouraud", "paper", "adaptive", "phong", "hybrid"])
@pytest.mark.parametrize("name", ["icosphere_3", "torus", "flat_cube", "bumpy_sphere"])
def test_auto_culling_leaves_the_image_unchanged(tmp_path, name, shading):
    path = gen.write(str(tmp_path / f"{name}.obj"), gen.obj_text(CLOSED[name]))
    for azimuth, elevation in VIEWS:
        auto = view(path, azimuth, elevation, shading=shading)
        drawn = view(path, azimuth, elevation, shading=shading, cull_backfaces=False)
        assert auto.stats["backfaces_culled"] and not drawn.stats["backfaces_culled"]
        assert auto.stats["triangles_rasterized"] < drawn.stats["triangles_rasterized"]
        # Culling only removes faces no pixel shows: the same bits.
        np.testing.assert_array_equal(auto.image, drawn.image)


def test_a_mirrored_closed_mesh_is_still_culled_and_unchanged(tmp_path):
    path = write(str(tmp_path / "s.toml"), f"""
        [[objects]]
        mesh = "{SCENES}/meshes/sphere_smooth.obj"
        [objects.transform]
        scale = [-1.0, 1.0, 1.0]
        rotate_deg = [20.0, 30.0, 0.0]
        """)
    auto, drawn = view(path), view(path, cull_backfaces=False)
    assert auto.stats["backfaces_culled"]
    np.testing.assert_array_equal(auto.image, drawn.image)


def test_eye_inside_is_not_culled():
    # Inside a closed sphere every face is a back face: culling would leave only background.
    mesh = gen.icosphere(3)
    inside = {"eye": [0.0, 0.0, 0.3], "target": [0.0, 0.0, -1.0], "near": 0.01, "far": 10.0}
    auto = picture(mesh, camera=inside)
    forced = picture(mesh, camera=inside, cull_backfaces=True)
    assert not auto.stats["backfaces_culled"]
    assert "the eye is inside its bounding box" in auto.stats["backface_culling"]
    assert {"effect": "backface_culling", "reason": auto.stats["backface_culling"]} in \
        auto.stats["skipped"]
    assert auto.stats["pixels_covered"] == 160 * 120 and forced.stats["pixels_covered"] == 0


def test_a_near_plane_cutting_into_the_box_is_not_culled():
    # The eye is outside the box, but the near plane reaches into it: the cut opens the solid.
    mesh = gen.icosphere(3)
    close = {"eye": [0.0, 0.0, 1.05], "target": [0.0, 0.0, 0.0], "near": 0.2, "far": 10.0}
    auto = picture(mesh, camera=close)
    assert not auto.stats["backfaces_culled"]
    assert "near plane reaches into its bounding box" in auto.stats["backface_culling"]
    clear = picture(mesh, camera=dict(close, near=0.01))
    assert clear.stats["backfaces_culled"]


@pytest.mark.parametrize("change, reason", [
    ("flip", "3 edges with inconsistent winding"), ("remove", "3 open edges"),
    ("invert", "1 of its 1 parts wound inside out")])
def test_defects_turn_auto_culling_off(change, reason):
    mesh = gen.icosphere(2)
    faces = mesh.faces.copy()
    if change == "flip":
        faces[5] = faces[5, ::-1]
    elif change == "remove":
        faces = faces[1:]
    else:
        faces = faces[:, ::-1]
    result = picture(mesh._replace(faces=faces))
    assert not result.stats["backfaces_culled"]
    assert reason in result.stats["backface_culling"]
    assert result.stats["backface_culling"].endswith("(auto)")


def test_a_two_sided_material_is_not_culled():
    result = picture(gen.torus(), material={"two_sided": True})
    assert not result.stats["backfaces_culled"]
    assert "its material is two-sided" in result.stats["backface_culling"]


def test_every_object_must_qualify():
    # shapes.toml: two closed shiny objects on a two-sided ground quad.
    result = gouraud.render(f"{SCENES}/shapes.toml", width=80, height=60, warn=False)
    assert not result.stats["backfaces_culled"]
    assert result.stats["backface_culling"].startswith("object 2 (ground.obj)")


def test_an_explicit_setting_wins():
    closed, open_grid = gen.icosphere(2), gen.grid(4)
    off = picture(closed, cull_backfaces=False)
    assert not off.stats["backfaces_culled"] and "forced off" in off.stats["backface_culling"]
    behind = {"eye": [0.0, 0.0, -3.0], "target": [0.0, 0.0, 0.0]}
    on = picture(open_grid, cull_backfaces=True, camera=behind)
    assert on.stats["backfaces_culled"] and "forced on" in on.stats["backface_culling"]
    assert on.stats["pixels_covered"] == 0  # the grid seen from behind: all back faces
    assert picture(open_grid, camera=behind).stats["pixels_covered"] > 0


def test_the_scene_key_takes_auto_and_booleans(tmp_path):
    for value, culled in (('"auto"', True), ("true", True), ("false", False)):
        path = write(str(tmp_path / "s.toml"), f"""
            [[objects]]
            mesh = "{SCENES}/meshes/sphere_lowpoly.obj"
            [render]
            cull_backfaces = {value}
            """)
        assert gouraud.render(path, width=40, height=30).stats["backfaces_culled"] == culled
    path = write(str(tmp_path / "bad.toml"), f"""
        [[objects]]
        mesh = "{SCENES}/meshes/sphere_lowpoly.obj"
        [render]
        cull_backfaces = "yes"
        """)
    with pytest.raises(UserError, match=r"render\.cull_backfaces.*true, false or \"auto\""):
        gouraud.render(path)
    with pytest.raises(UserError, match="cull_backfaces"):
        picture(gen.icosphere(1), cull_backfaces="sometimes")


def test_the_command_explains_and_reports_culling(tmp_path):
    scene = f"{SCENES}/torus.toml"
    args = ["render", scene, "-o", str(tmp_path / "t.png"), "--width", "48", "--height", "36",
            "--stats-json", str(tmp_path / "t.json"), "--explain"]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    assert ("+ backface_culling: every object is closed, consistently wound and outward, and "
            "seen from outside (auto)") in r.output
    stats = json.loads((tmp_path / "t.json").read_text())
    assert stats["backfaces_culled"] is True and "backface_culling" in stats["effects"]
    r = CliRunner().invoke(main, args + ["--no-cull-backfaces"])
    assert r.exit_code == 0, r.output
    assert "- backface_culling: forced off (cull_backfaces = false)" in r.output
    assert json.loads((tmp_path / "t.json").read_text())["backfaces_culled"] is False


def test_batch_manifests_take_the_same_values(tmp_path):
    from gouraud.batch.jobs import manifest_specs

    manifest = tmp_path / "jobs.toml"
    manifest.write_text('[[jobs]]\ninput = "x.obj"\ncull_backfaces = "auto"\n'
                        '[[jobs]]\ninput = "y.obj"\ncull_backfaces = false\n')
    specs = manifest_specs(str(manifest), None, None, {})
    assert [dict(s.settings)["cull_backfaces"] for s in specs] == [CULL_AUTO, False]
    manifest.write_text('[[jobs]]\ninput = "x.obj"\ncull_backfaces = "yes"\n')
    with pytest.raises(UserError, match=r"jobs\[0\]\.cull_backfaces"):
        manifest_specs(str(manifest), None, None, {})


def test_the_command_rejects_a_bad_scene_value(tmp_path):
    r = CliRunner().invoke(main, ["render", f"{SCENES}/torus.toml", "-o", str(tmp_path / "t.png"),
                                  "--set", "render.cull_backfaces=maybe"])
    assert r.exit_code == 2
    assert r.output.strip().splitlines()[-1].startswith("error: ") and "cull_backfaces" in r.output


# ---- Real meshes -------------------------------------------------------------------------------

REAL = ["stanford-bunny.obj", "bunny.ply", "teapot.obj", "suzanne.obj", "spot.obj",
        "cube_compressed.obj", "cylinder.obj"]


# The real meshes' checks run on the generated stand-ins too, so a lone clone makes them. Not
# against trimesh on scan_with_defects: the loader drops its duplicate faces (a repair), which
# trimesh counts on their edges (test_defects_turn_auto_culling_off and the fin test cover it).
@pytest.mark.parametrize("name", REAL + sorted(set(GENERATED_NAMES) - {"scan_with_defects"}))
def test_real_mesh_closure_agrees_with_trimesh(name):
    import trimesh

    path = any_mesh(name)
    c = load_mesh(path)[0].closure
    # trimesh reads the file itself; merging vertices by position alone (its rounding to 1e-8
    # digits) matches the loader's exact weld on these files.
    other = trimesh.load(path, force="mesh", process=True)
    other.merge_vertices(merge_tex=True, merge_norm=True)
    assert c.closed == other.is_watertight
    if other.is_watertight:  # trimesh judges winding over manifold edges only
        assert c.consistent == other.is_winding_consistent
        assert c.solid == (c.consistent and other.volume > 0)


@pytest.mark.parametrize("name", REAL + sorted(GENERATED_NAMES))
def test_real_meshes_cull_only_when_the_image_cannot_change(name):
    path = any_mesh(name)
    c = load_mesh(path)[0].closure
    for azimuth, elevation in VIEWS:
        auto = view(path, azimuth, elevation)
        drawn = view(path, azimuth, elevation, cull_backfaces=False)
        assert auto.stats["backfaces_culled"] == c.solid
        np.testing.assert_array_equal(auto.image, drawn.image)
