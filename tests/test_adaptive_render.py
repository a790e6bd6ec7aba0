"""The adaptive method through the whole renderer: watertight on real meshes, and accurate
against the Phong reference (same scene, same coverage)."""
import os

import numpy as np
import pytest

from gouraud.types import WorldMesh
from tests.render_helpers import render
from gouraud.io.scene import Camera, Light, Material, Scene, SceneObject, load_scene, scene_for_mesh, with_overrides
from tests.conftest import GENERATED_NAMES, SCENES, any_mesh
from tests.tolerances import (ACCURACY_RMSE_RATIO, NEVER_WORSE_RTOL, PEAK_MISSED, PEAK_RECOVERY,
                              VISIBLE_SPECULAR_RMSE, WATERTIGHT_COVERAGE_DIFF)

SHARED_NAMES = ["bunny.ply", "teapot.obj", "suzanne.obj", "spot.obj", "cylinder.obj",
                "cube_compressed.obj", "stanford-bunny.obj"]
# Flat normals: nothing to split, rightly.
FLAT_NORMALS = ("cube_compressed.obj", "flat_cube")


def holes(covered):
    """Background pixels whose four neighbours are all covered (cracks show up as these)."""
    c = covered
    inner = ~c[1:-1, 1:-1] & c[:-2, 1:-1] & c[2:, 1:-1] & c[1:-1, :-2] & c[1:-1, 2:]
    return int(inner.sum())


def render_modes(scene, modes):
    return {m: render(with_overrides(scene, shading=m)) for m in modes}


def shiny(scene, shininess=120.0, ks=0.6):
    from dataclasses import replace
    return replace(scene, objects=tuple(
        replace(o, material=replace(o.material, ks=ks, shininess=shininess)) for o in scene.objects))


@pytest.mark.parametrize("name", SHARED_NAMES + list(GENERATED_NAMES))
def test_adaptive_is_watertight_on_meshes(name):
    scene = shiny(with_overrides(scene_for_mesh(any_mesh(name)), width=320, height=240, q=0.005))
    r = render_modes(scene, ["gouraud", "adaptive"])
    g = r["gouraud"].extras["vis"].face >= 0
    a = r["adaptive"].extras["vis"].face >= 0
    if name not in FLAT_NORMALS:
        assert r["adaptive"].stats["triangles_out"] > r["adaptive"].stats["triangles_in"]
    assert holes(a) <= holes(g)  # no new holes; any left are the mesh's own
    # Coverage may move only where a new vertex on a silhouette edge snaps to the sub-pixel grid.
    assert (a != g).sum() <= WATERTIGHT_COVERAGE_DIFF * g.sum()


def random_normal_grid(n, seed):
    """An n x n grid in the z = 0 plane with random unit normals (within 70 degrees of +z)."""
    rng = np.random.default_rng(seed)
    ys, xs = np.mgrid[0:n + 1, 0:n + 1]
    pos = np.stack([xs.ravel() / n * 2 - 1, ys.ravel() / n * 2 - 1, np.zeros(xs.size)], axis=1)
    nrm = rng.normal(size=pos.shape) * 0.6 + np.array([0, 0, 1.0])
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    faces = []
    for j in range(n):
        for i in range(n):
            a = j * (n + 1) + i
            faces += [(a, a + 1, a + n + 2), (a, a + n + 2, a + n + 1)]
    faces = np.array(faces, np.int32)
    return WorldMesh(pos, nrm, faces, np.zeros(len(pos), np.int32), np.zeros(len(faces), np.int32))


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_adaptive_is_watertight_with_random_normals(seed):
    world = random_normal_grid(12, seed)
    scene = Scene(source="<grid>", width=256, height=256,
                  camera=Camera((0.0, 0.0, 2.6), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 40.0, 0.5, 10.0),
                  lights=(Light("directional", (-0.3, -0.2, -1.0)),),
                  objects=(SceneObject("<grid>", material=Material(ks=0.8, shininess=300.0)),))
    scene = with_overrides(scene, q=0.002)
    g = render(with_overrides(scene, shading="gouraud"), world=world)
    a = render(with_overrides(scene, shading="adaptive"), world=world)
    assert a.stats["triangles_out"] > 2 * len(world.faces)  # it really split
    cg = g.extras["vis"].face >= 0
    ca = a.extras["vis"].face >= 0
    assert holes(cg) == 0 and holes(ca) == 0
    # The grid fills a square well inside the image: coverage must be identical off its border.
    inner = np.zeros_like(cg)
    ys, xs = np.nonzero(cg)
    inner[ys.min() + 2:ys.max() - 1, xs.min() + 2:xs.max() - 1] = True
    assert (ca[inner]).all()


def peak_scene(normals, light_dir=(0.0, 0.0, -1.0), shininess=400.0):
    """A single big triangle facing the camera, lit head-on, specular only (ka = kd = 0)."""
    pos = np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]])
    nrm = np.asarray(normals, np.float64)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    world = WorldMesh(pos, nrm, np.array([[0, 1, 2]], np.int32), np.zeros(3, np.int32),
                      np.zeros(1, np.int32))
    scene = Scene(source="<peak>", width=200, height=200,
                  camera=Camera((0.0, 0.0, 50.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 3.0, 1.0, 100.0),
                  ambient=(0.0, 0.0, 0.0), lights=(Light("directional", light_dir),),
                  objects=(SceneObject("<peak>", material=Material(ka=0.0, kd=0.0, ks=1.0,
                                                                    shininess=shininess)),))
    return with_overrides(scene, q=0.01), world


def peaks(scene, world):
    return {m: float(render(with_overrides(scene, shading=m), world=world).image.max())
            for m in ("gouraud", "paper", "adaptive", "phong")}


def test_symmetric_edge_peak_is_recovered():
    # N_A.H == N_B.H with the peak midway along AB (test (1) sees equal cosines and says no
    # highlight); C is tilted away. The far camera makes V nearly constant.
    p = peaks(*peak_scene([[-0.3, 0.0, 1.0], [0.3, 0.0, 1.0], [0.0, 0.6, 1.0]]))
    assert p["phong"] > 0.9
    assert p["gouraud"] < PEAK_MISSED * p["phong"] and p["paper"] < PEAK_MISSED * p["phong"]
    assert p["adaptive"] >= PEAK_RECOVERY * p["phong"]


def test_interior_peak_is_recovered():
    # H inside the cone of the three normals, every vertex 17 degrees off: no edge is crossed.
    p = peaks(*peak_scene([[-0.3, -0.2, 1.0], [0.3, -0.2, 1.0], [0.0, 0.35, 1.0]]))
    assert p["phong"] > 0.9
    assert p["gouraud"] < PEAK_MISSED * p["phong"] and p["paper"] < PEAK_MISSED * p["phong"]
    assert p["adaptive"] >= PEAK_RECOVERY * p["phong"]


def rmse(a, b):
    return float(np.sqrt(np.mean((a.astype(np.float64) - b) ** 2)))


def accuracy_cases():
    cases = [pytest.param(os.path.join(SCENES, n), id=n) for n in
             ("lowpoly_sphere.toml", "torus.toml", "shapes.toml")]
    cases += [pytest.param(n, id=n) for n in ("suzanne.obj", "teapot.obj", "bunny.ply", "spot.obj",
                                              "cylinder.obj", "cube_compressed.obj",
                                              "stanford-bunny.obj")]
    cases += [pytest.param(n, id=n) for n in GENERATED_NAMES]
    return cases


def without_specular(scene):
    from dataclasses import replace
    return replace(scene, objects=tuple(replace(o, material=replace(o.material, ks=0.0))
                                        for o in scene.objects))


@pytest.mark.parametrize("case", accuracy_cases())
def test_adaptive_error_is_a_fraction_of_gouraud(case):
    if case.endswith(".toml"):
        scene = with_overrides(load_scene(case), width=320, height=240)
    else:
        scene = shiny(with_overrides(scene_for_mesh(any_mesh(case)), width=320, height=240))
    r = render_modes(scene, ["gouraud", "adaptive", "phong"])
    ref = r["phong"].image
    e_g = rmse(r["gouraud"].image, ref)
    e_a = rmse(r["adaptive"].image, ref)
    assert e_g > 0
    assert e_a <= e_g * (1 + NEVER_WORSE_RTOL)  # never worse, on the whole image
    # The bar applies to what the method refines: the specular term. Lighting is additive, so a
    # mode's specular image is its render minus the same mesh rendered with ks = 0 (for
    # adaptive: its split mesh, rendered by plain Gouraud). The rest is Gouraud's diffuse error,
    # which the highlight method leaves alone by design.
    matte = without_specular(scene)
    base = render_modes(matte, ["gouraud", "phong"])
    split_matte = render(with_overrides(matte, shading="gouraud"),
                         world=r["adaptive"].extras["world"]).image
    spec_ref = ref - base["phong"].image
    spec_g = r["gouraud"].image - base["gouraud"].image
    spec_a = r["adaptive"].image - split_matte
    e_g_spec = rmse(spec_g, spec_ref)
    e_a_spec = rmse(spec_a, spec_ref)
    assert e_a_spec <= e_g_spec * (1 + NEVER_WORSE_RTOL)
    if e_g_spec < VISIBLE_SPECULAR_RMSE:
        return  # Gouraud already shows the highlight (cube: flat normals; cylinder: see below)
    assert e_a_spec <= ACCURACY_RMSE_RATIO * e_g_spec, (e_a_spec, e_g_spec, e_a_spec / e_g_spec)
