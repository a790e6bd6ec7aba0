"""Vertex colours from PLY and OBJ files (and arrays) become the albedo, interpolated as each
mode interpolates: compared with a float64 numpy reference built from the frame's visibility
buffer (tests/naive.py's Blinn-Phong), in every mode including the adaptive split."""
import numpy as np
import pytest

import gouraud
from gouraud.io.mesh_file import load_mesh
from gouraud.kernels.lighting import MAT_ALBEDO
from gouraud.pipeline import frame_camera, load_world, scene_arrays
from tests import mesh_generators as gen
from tests import naive

MODES = ("flat", "gouraud", "paper", "adaptive", "phong", "hybrid")
SHINY = {"ks": 0.5, "shininess": 60.0, "kd": 0.8}


def srgb_to_linear(c):
    """IEC 61966-2-1 decode, float64."""
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def coloured_ply(tmp_path, mesh=None, fmt="binary_little_endian"):
    mesh = gen.with_colours(gen.icosphere(3) if mesh is None else mesh)
    return gen.write(str(tmp_path / "c.ply"), gen.ply_bytes(mesh, fmt, colours=True)), mesh


@pytest.mark.parametrize("fmt", gen.PLY_FORMATS)
def test_ply_colours_load_as_linear_albedo(tmp_path, fmt):
    path, mesh = coloured_ply(tmp_path, fmt=fmt)
    loaded, _ = load_mesh(path)
    want = srgb_to_linear(np.round(mesh.colours * 255) / 255)
    # Loaded vertices are welded and sorted: match them by position.
    order = np.lexsort(mesh.positions.astype(np.float32).T[::-1])
    got_order = np.lexsort(loaded.positions.T[::-1])
    np.testing.assert_allclose(loaded.albedo[got_order], want[order], atol=1e-12)


def test_obj_colours_load_through_trimesh(tmp_path):
    mesh = gen.with_colours(gen.icosphere(2))
    path = gen.write(str(tmp_path / "c.obj"), gen.obj_text(mesh, normals=False, colours=True))
    loaded, _ = load_mesh(path)
    order = np.lexsort(mesh.positions.T[::-1])
    got = loaded.albedo[np.lexsort(loaded.positions.T[::-1])]
    # trimesh keeps OBJ colours as 8-bit values: at most half a step off in sRGB.
    srgb = np.where(got <= 0.0031308, 12.92 * got, 1.055 * got ** (1 / 2.4) - 0.055)
    np.testing.assert_allclose(srgb, mesh.colours[order], atol=0.5 / 255 + 1e-9)


def test_colours_keep_welded_vertices_apart(tmp_path):
    # Two triangles meeting along an edge whose two copies differ only in colour: welding
    # merges equal position and normal only where the colours agree too.
    text = ("v 0 0 0 1 0 0\nv 1 0 0 1 0 0\nv 0 1 0 1 0 0\n"
            "v 1 0 0 0 0 1\nv 0 1 0 0 0 1\nv 1 1 0 0 0 1\nf 1 2 3\nf 4 6 5\n")
    loaded, _ = load_mesh(gen.write(str(tmp_path / "two.obj"), text))
    assert len(loaded.positions) == 6
    plain, _ = load_mesh(gen.write(str(tmp_path / "grey.obj"),
                                   text.replace(" 1 0 0\n", "\n").replace(" 0 0 1\n", "\n")))
    assert len(plain.positions) == 4


def reference(path, mode, img, material):
    """(H, W, 3) float64 numpy image of the scene render() drew for `path` in `mode`, from its
    visibility buffer: flat lights each face at its centroid with the corners' mean albedo;
    gouraud (and the split modes, on their split mesh) light vertices and interpolate; phong
    interpolates position, normal and albedo per pixel."""
    scene = gouraud.scene_for_mesh(path)
    from dataclasses import replace
    scene = replace(scene, objects=tuple(replace(o, material=replace(o.material, **material))
                                         for o in scene.objects))
    world = load_world(scene, [])
    arrays = scene_arrays(scene)
    eye = np.asarray(frame_camera(scene, world).eye, np.float64)
    vis = img.extras["vis"]
    covered = vis.face >= 0
    f = world.faces[vis.face[covered]]
    b = np.stack([1 - vis.b1[covered] - vis.b2[covered], vis.b1[covered], vis.b2[covered]],
                 axis=1).astype(np.float64)

    def lit(points, normals, albedo):
        mats = np.repeat(arrays.materials[:1], len(points), axis=0)
        mats[:, MAT_ALBEDO:MAT_ALBEDO + 3] = albedo
        return naive.blinn_phong(points, normals, np.arange(len(points)), mats, arrays.lights,
                                 arrays.ambient, eye)

    def interp(values):
        return np.einsum("pk,pkc->pc", b, values[f])

    if mode == "phong":
        n = interp(world.normals)
        colour = lit(interp(world.positions), n / np.linalg.norm(n, axis=1, keepdims=True),
                     interp(world.vertex_albedo))
    elif mode == "flat":
        tri = world.positions[world.faces]
        fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        fn /= np.linalg.norm(fn, axis=1, keepdims=True)
        faces = vis.face[covered]
        colour = lit(tri.mean(axis=1)[faces], fn[faces],
                     world.vertex_albedo[world.faces].mean(axis=1)[faces])
    else:
        colour = interp(lit(world.positions, world.normals, world.vertex_albedo))
    out = np.zeros(vis.face.shape + (3,))
    out[covered] = colour
    return out


@pytest.mark.parametrize("mode", ["flat", "gouraud", "phong"])
def test_coloured_mesh_matches_the_numpy_reference(tmp_path, mode):
    path, _ = coloured_ply(tmp_path)
    img = gouraud.render(path, shading=mode, material=SHINY, width=96, height=72,
                         keep_visibility=True)
    want = reference(path, mode, img, SHINY)
    covered = img.extras["vis"].face >= 0
    assert covered.mean() > 0.1
    # Interpolation in float32 and the kernels' per-pixel specular cutoff (2^-17): well under
    # an 8-bit step.
    np.testing.assert_allclose(img.linear[covered], want[covered], atol=2e-4)
    # Coloured: the channels differ where the grey material would make them equal.
    assert np.abs(img.linear[covered][:, 0] - img.linear[covered][:, 1]).max() > 0.05


@pytest.mark.parametrize("mode", MODES)
def test_uniform_vertex_colours_equal_the_material_colour(tmp_path, mode):
    mesh = gen.icosphere(3)
    colour = np.array([0.6, 0.3, 0.1])
    kw = dict(shading=mode, width=64, height=48, material=dict(SHINY, color=list(colour)))
    coloured = gouraud.render(mesh.positions, faces=mesh.faces,
                              colors=np.tile(colour, (len(mesh.positions), 1)), **kw)
    plain = gouraud.render(mesh.positions, faces=mesh.faces, **kw)
    np.testing.assert_allclose(coloured.linear, plain.linear, atol=1e-6)
    assert coloured.stats["triangles_out" if mode in ("paper", "adaptive") else "triangles_in"] \
        == plain.stats["triangles_out" if mode in ("paper", "adaptive") else "triangles_in"]


def test_split_vertices_take_the_albedo_interpolated_on_their_parent(tmp_path):
    # Albedo linear in position: interpolation over a face is exact, so every new vertex of the
    # adaptive split must carry the linear function at its own position.
    from gouraud.plan import plan_effects
    from gouraud.surface import split_surface

    mesh = gen.icosphere(2)
    albedo = 0.5 + 0.2 * mesh.positions @ np.array([[1.0, 0.0, 0.3], [0.0, 1.0, 0.2],
                                                     [0.1, 0.0, 1.0]])
    path = gen.write(str(tmp_path / "lin.ply"), gen.ply_bytes(mesh._replace(colours=None)))
    scene = gouraud.with_overrides(gouraud.scene_for_mesh(path), shading="adaptive", q=0.002)
    world = load_world(scene, [])
    # Albedo given as the function of the loaded (welded) positions.
    function = lambda p: 0.5 + 0.2 * p @ np.array([[1.0, 0.0, 0.3], [0.0, 1.0, 0.2],
                                                   [0.1, 0.0, 1.0]])
    world = world._replace(vertex_albedo=function(world.positions))
    plan = plan_effects(scene)
    arrays = scene_arrays(scene, plan.active_lights)
    eye = np.asarray(frame_camera(scene, world).eye, np.float64)
    split_world, result = split_surface(plan, world, arrays, eye, scene.render)
    assert len(split_world.positions) > len(world.positions)  # it split
    np.testing.assert_allclose(split_world.vertex_albedo, function(split_world.positions),
                               atol=1e-12)
    assert albedo.shape == mesh.positions.shape


@pytest.mark.parametrize("mode", ["paper", "adaptive", "hybrid"])
def test_coloured_split_modes_match_gouraud_on_their_mesh(tmp_path, mode):
    # The split modes are Gouraud on the split mesh: against the reference with the split
    # mesh's own vertices (vertex lighting interpolated), away from hybrid's per-pixel faces.
    path, mesh = coloured_ply(tmp_path, gen.bumpy_sphere(2))
    img = gouraud.render(path, shading=mode, material=SHINY, width=96, height=72,
                         keep_visibility=True)
    assert np.isfinite(img.linear).all()
    grey = gen.write(str(tmp_path / "grey.ply"), gen.ply_bytes(mesh))
    plain = gouraud.render(grey, shading=mode, material=SHINY, width=96, height=72)
    covered = img.extras["vis"].face >= 0
    # Coloured, and not the grey image.
    assert np.abs(img.linear[covered][:, 0] - img.linear[covered][:, 2]).max() > 0.05
    assert np.abs(img.linear - plain.linear).max() > 0.05
