"""The tile renderer against plain-numpy references built from its visibility buffer:
Gouraud colours equal interpolating the vertex colours, Phong colours equal float64 numpy
Blinn-Phong at the interpolated point and normal (random meshes, near-plane clipping, point and
directional lights, two-sided materials); binning against brute force; guarded divisions."""
from dataclasses import replace

import numba
import numpy as np
import pytest

from gouraud.geometry import camera as cam
from gouraud.kernels import pixels
from gouraud.kernels import raster
from gouraud.pipeline import WorldMesh, scene_arrays
from gouraud.plan import plan_effects
from gouraud.io.scene import Camera, Light, Material, Scene, SceneObject
from gouraud.kernels.lighting import SPECULAR_FLOOR, shade_vertices
from tests import naive
from tests.render_helpers import render, soup_setup
from tests.tolerances import TILE_COLOUR_ATOL


def _blob(rng, n_faces=600):
    """A closed, lumpy sphere with perturbed (not geometric) vertex normals, two objects."""
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=3)
    v = sphere.vertices * (1.0 + 0.15 * rng.standard_normal((len(sphere.vertices), 1)))
    n = sphere.vertex_normals + 0.3 * rng.standard_normal(sphere.vertices.shape)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    faces = sphere.faces.astype(np.int32)
    half = len(faces) // 2
    vm = np.zeros(len(v), np.int32)
    vm[faces[half:].ravel()] = 1
    fm = np.zeros(len(faces), np.int32)
    fm[half:] = 1
    return WorldMesh(v.astype(np.float64), n, faces, vm, fm)


def _scene(eye, two_sided, shading):
    lights = (Light(type="directional", vector=(-0.4, -0.6, -0.7), color=(1.0, 0.9, 0.8),
                    intensity=0.8),
              Light(type="point", vector=(2.0, 1.5, 2.5), color=(0.6, 0.7, 1.0), intensity=0.9))
    materials = (Material(color=(0.8, 0.3, 0.2), ks=0.5, shininess=40.0),
                 Material(color=(0.2, 0.6, 0.9), ks=0.7, shininess=300.0, two_sided=two_sided,
                          specular_color=(1.0, 0.8, 0.6)))
    scene = Scene(source="<test>", lights=lights,
                  objects=tuple(SceneObject("<blob>", material=m) for m in materials),
                  width=160, height=120,
                  camera=Camera(tuple(eye), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 60.0, 0.05, 20.0))
    return replace(scene, render=replace(scene.render, shading=shading))


def _front_faces(world, scene):
    """(F,) bool: the face is counter-clockwise on screen (front-facing), for faces with all
    corners in front of the eye (others: None)."""
    c = scene.camera
    m = (cam.clip_from_view(c.fov_y, scene.width / scene.height, c.near, c.far)
         @ cam.view_from_world(c.eye, c.target, c.up))
    clip = world.positions @ m[:, :3].T + m[:, 3]
    w = clip[:, 3]
    ndc = clip[:, :2] / np.where(w > 0, w, 1.0)[:, None]
    a, b, cc = (ndc[world.faces[:, i]] for i in range(3))
    area = (b[:, 0] - a[:, 0]) * (cc[:, 1] - a[:, 1]) - (cc[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    return area > 0, (w[world.faces] > 0).all(axis=1)


def _pixel_inputs(result, world, scene):
    vis = result.extras["vis"]
    ys, xs = np.nonzero(vis.face >= 0)
    f = vis.face[ys, xs]
    b = np.stack([1.0 - vis.b1[ys, xs] - vis.b2[ys, xs], vis.b1[ys, xs], vis.b2[ys, xs]],
                 axis=1).astype(np.float64)
    front, in_front = _front_faces(world, scene)
    keep = in_front[f]  # orientation is known for faces not cut by the near plane
    two_sided = np.array([o.material.two_sided for o in scene.objects])
    back = ~front[f] & two_sided[world.face_material[f]]
    return ys[keep], xs[keep], f[keep], b[keep], back[keep]


@pytest.fixture(params=["planes", "vertices"])
def pixel_path(request, monkeypatch):
    """Both ways pixels get their attributes: per-triangle planes, or (dense meshes) the face's
    vertices through the pixel's barycentrics."""
    from gouraud.kernels import tiles

    if request.param == "vertices":
        monkeypatch.setattr(tiles, "PIXELS_PER_TRIANGLE_FOR_PLANES", 10 ** 9)
    else:
        monkeypatch.setattr(tiles, "PIXELS_PER_TRIANGLE_FOR_PLANES", 0)
    return request.param


@pytest.mark.parametrize("eye,two_sided", [((0.5, 0.8, 3.0), False), ((0.3, 0.2, 1.05), True)])
def test_gouraud_equals_interpolated_vertex_colours(rng, eye, two_sided, pixel_path):
    world = _blob(rng)
    scene = _scene(eye, two_sided, "gouraud")
    result = render(scene, world=world)
    ys, xs, f, b, back = _pixel_inputs(result, world, scene)
    assert len(ys) > 2000
    plan = plan_effects(scene)
    materials, lights, ambient = scene_arrays(scene, plan.active_lights)
    eye_v = np.asarray(scene.camera.eye, np.float64)
    colours = []
    for flip in (False, True):
        out = np.empty((len(world.positions), 3))
        shade_vertices(world.positions, world.normals, world.vertex_material, materials, lights,
                       ambient, eye_v, plan.terms, flip, out)
        colours.append(out)
    corners = world.faces[f]
    ref = np.where(back[:, None], np.einsum("nk,nkc->nc", b, colours[1][corners]),
                   np.einsum("nk,nkc->nc", b, colours[0][corners]))
    np.testing.assert_allclose(result.image[ys, xs], ref, atol=TILE_COLOUR_ATOL, rtol=0)
    if two_sided:
        assert back.any()  # the close camera sees inside faces of the two-sided object


@pytest.mark.parametrize("eye,two_sided", [((0.5, 0.8, 3.0), False), ((0.3, 0.2, 1.05), True)])
def test_phong_equals_numpy_lighting_at_interpolated_points(rng, eye, two_sided, pixel_path):
    world = _blob(rng)
    scene = _scene(eye, two_sided, "phong")
    result = render(scene, world=world)
    ys, xs, f, b, back = _pixel_inputs(result, world, scene)
    assert len(ys) > 2000
    corners = world.faces[f]
    p = np.einsum("nk,nkc->nc", b, world.positions[corners])
    n = np.einsum("nk,nkc->nc", b, world.normals[corners])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    n[back] *= -1.0
    plan = plan_effects(scene)
    materials, lights, ambient = scene_arrays(scene, plan.active_lights)
    ref = naive.blinn_phong(p, n, world.face_material[f], materials, lights, ambient,
                            np.asarray(scene.camera.eye, np.float64))
    # The renderer skips specular powers below SPECULAR_FLOOR per light (lighting.py).
    atol = TILE_COLOUR_ATOL + len(lights) * SPECULAR_FLOOR
    np.testing.assert_allclose(result.image[ys, xs], ref, atol=atol, rtol=0)
    assert ref.max() > 0.5  # highlights are in view, so the specular path was exercised


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong", "hybrid"])
def test_same_image_for_one_and_two_threads(rng, shading):
    # Each thread shades its chunks in buffers of its own (tiles.PixelScratch).
    world = _blob(rng)
    images = []
    for threads in (1, 2):
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        images.append(render(_scene((0.3, 0.2, 1.05), True, shading), world=world).image)
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    np.testing.assert_array_equal(images[0], images[1])


@pytest.mark.parametrize("chunk", [37, 100, None])  # 14 and 5 chunks (6 on 2 threads), one
@pytest.mark.parametrize("threads", [1, 2])
def test_binning_matches_brute_force(rng, monkeypatch, chunk, threads):
    if chunk is not None:
        monkeypatch.setattr(raster, "BIN_CHUNK", chunk)
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        _check_binning(rng)
    finally:
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)


def _check_binning(rng):
    width, height = 200, 150
    tri_px = rng.uniform(-40, 240, size=(500, 3, 2))
    tri_px[::4] = tri_px[::4, :1] + rng.uniform(-3, 3, size=(125, 3, 2))
    clip = np.ones((500, 3, 4))
    clip[..., 0] = tri_px[..., 0] / width * 2 - 1
    clip[..., 1] = 1 - tri_px[..., 1] / height * 2
    clip[..., 2] = 0.0
    tris = soup_setup(clip, width, height)
    offsets, indices = raster.bin_triangles(tris, width, height)
    expected = naive.tile_lists(tris.bbox, width, height, raster.TILE)
    assert len(offsets) == len(expected) + 1
    for tile, expect in enumerate(expected):
        np.testing.assert_array_equal(indices[offsets[tile]:offsets[tile + 1]], expect)


def test_phong_inputs_guard_zero_normals_and_the_eye():
    # A triangle whose normal planes are zero falls back to its face normal; a pixel at the
    # eye gets V = 0, not NaN.
    w_plane = np.zeros((1, 3, 3))
    w_plane[0, 2, 0] = 2.0  # W = 2 everywhere
    planes = np.zeros((1, 7, 3))
    planes[0, 0:3, 0] = 2.0 * np.array([1.0, 2.0, 3.0])  # position (1, 2, 3) after / W
    planes[0, 6, :] = (0.0, 0.0, -1.0)
    xy = np.zeros((2, 1), np.int32)
    tri = np.zeros(1, np.int32)
    view = np.empty((6, 1))
    nrm = np.empty((3, 1))
    pixels.phong_inputs(1, xy, tri, w_plane, planes, np.array([1.0, 2.0, 3.0]), view, nrm)
    np.testing.assert_array_equal(view[:3, 0], (1.0, 2.0, 3.0))
    np.testing.assert_array_equal(view[3:, 0], (0.0, 0.0, 0.0))
    np.testing.assert_array_equal(nrm[:, 0], (0.0, 0.0, -1.0))


def test_point_light_on_the_surface_stays_finite(rng):
    world = _blob(rng)
    scene = _scene((0.5, 0.8, 3.0), False, "phong")
    on_surface = tuple(float(c) for c in world.positions[0])
    scene = replace(scene, lights=(Light(type="point", vector=on_surface, intensity=1.0),))
    image = render(scene, world=world).image
    assert np.isfinite(image).all() and image.max() > 0


@pytest.mark.parametrize("background", [(0.0, 0.0, 0.0), (0.2, 0.5, 0.7), (-0.0, 0.0, 0.0)])
@pytest.mark.parametrize("size", [(200, 75), (32, 32), (7, 300)])
def test_background_exactly_where_nothing_is_drawn(rng, background, size):
    # Sizes whose chunks of tiles wrap around tile rows, a one-tile frame and a one-tile-wide
    # one; the blob off-centre, so empty chunks, empty runs inside chunks and partly covered
    # tiles all occur. A new frame and a reused one full of NaN must give the same image: the
    # background wherever the visibility buffer is empty.
    from gouraud.pipeline import render as pipeline_render

    world = _blob(rng)
    width, height = size
    scene = replace(_scene((1.2, 0.4, 4.0), False, "gouraud"), width=width, height=height,
                    background=background)
    fresh = render(scene, world=world)
    reused = np.full((height, width, 3), np.nan, np.float32)
    pipeline_render(scene, world=world, out=reused)
    empty = fresh.extras["vis"].face < 0
    assert empty.any() and (~empty).any()
    expected = np.broadcast_to(np.float32(background), (int(empty.sum()), 3))
    for image in (fresh.image, reused):
        np.testing.assert_array_equal(image[empty].view(np.uint32), expected.view(np.uint32))
    np.testing.assert_array_equal(fresh.image.view(np.uint32), reused.view(np.uint32))
    black = replace(scene, background=(0.0, 0.0, 0.0))
    np.testing.assert_array_equal(fresh.image[~empty], render(black, world=world).image[~empty])


def test_empty_frame_is_background(rng):
    world = _blob(rng)
    scene = replace(_scene((0.0, 0.0, 4.0), False, "phong"), width=300, height=70,
                    camera=Camera((0.0, 0.0, 4.0), (0.0, 0.0, 8.0), (0.0, 1.0, 0.0), 60.0, 0.05,
                                  20.0), background=(0.1, 0.0, 0.3))
    for background in ((0.1, 0.0, 0.3), (0.0, 0.0, 0.0)):
        image = render(replace(scene, background=background), world=world).image
        assert (image == np.float32(background)).all()


@pytest.mark.parametrize("stream", [False, True])
def test_background_band_matches_numpy(rng, stream):
    # Random empty / non-empty tiles on a frame whose width is no multiple of the tile or of
    # the streaming vector: exactly the empty tiles' pixels set, against numpy.
    from gouraud.kernels.tiles import TILE, background_band

    width, height = 5 * TILE + 7, 3 * TILE + 5
    tiles_x, tiles_y = 6, 4
    bg = np.float32([0.1, 0.2, 0.3])
    row_bg = np.tile(bg, width)
    for _ in range(20):
        counts = rng.integers(0, 2, tiles_x * tiles_y) * rng.integers(1, 4, tiles_x * tiles_y)
        offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        out = np.full((height, width, 3), np.nan, np.float32)
        for ty in range(tiles_y):
            background_band(ty, offsets, tiles_x, width, height, row_bg, stream,
                            out.reshape(-1))
        expected = np.full_like(out, np.nan)
        for tile in np.flatnonzero(counts == 0):
            ty, tx = divmod(tile, tiles_x)
            expected[ty * TILE:(ty + 1) * TILE, tx * TILE:(tx + 1) * TILE] = bg
        np.testing.assert_array_equal(out, expected)


def test_stream_copy_matches_slice_assignment(rng):
    from gouraud.kernels.stream import stream_copy

    src = rng.standard_normal(200).astype(np.float32)
    for start in range(0, 20):
        for count in (0, 1, 7, 8, 9, 31, 64, 77, 200):
            dst = np.full(240, np.nan, np.float32)
            stream_copy(dst, np.uint64(start), src, np.uint64(count))
            expected = np.full(240, np.nan, np.float32)
            expected[start:start + count] = src[:count]
            np.testing.assert_array_equal(dst, expected)
    # A float32 view at an odd byte address: plain stores only, same values.
    raw = np.zeros(4 * 64 + 1, np.uint8)
    dst = raw[1:].view(np.float32)
    stream_copy(dst, np.uint64(3), src, np.uint64(50))
    np.testing.assert_array_equal(dst[3:53], src[:50])


def test_streaming_background_gives_the_same_image(rng, monkeypatch):
    # Large frames write their background with streaming stores (tiles.STREAM_BYTES); forced
    # on for a small one, the image must not change, on one thread and two.
    from gouraud.kernels import tiles
    from gouraud.pipeline import render as pipeline_render

    world = _blob(rng)
    scene = replace(_scene((1.2, 0.4, 4.0), False, "phong"), width=203, height=77,
                    background=(0.3, 0.1, 0.05))
    images = []
    for stream_bytes in (tiles.STREAM_BYTES, 0):
        monkeypatch.setattr(tiles, "STREAM_BYTES", stream_bytes)
        for threads in (1, 2):
            numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
            out = np.full((77, 203, 3), np.nan, np.float32)
            images.append(pipeline_render(scene, world=world, out=out).image)
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    for image in images[1:]:
        np.testing.assert_array_equal(image, images[0])
    assert np.isfinite(images[0]).all()


@pytest.mark.parametrize("mode", ["gouraud", "phong"])
def test_kept_planes_buffer_leaves_no_trace_between_frames(mode):
    # The attribute planes go into a buffer kept from the last frame (tiles._planes_buffer): a
    # frame after a larger and a smaller mesh's must be bit-identical to the first one.
    from gouraud.io.scene import load_scene, with_overrides
    from tests.conftest import SCENES
    from tests.render_helpers import render

    scenes = [with_overrides(load_scene(f"{SCENES}/{name}.toml"), width=160, height=120,
                             shading=mode, cull_backfaces=False)
              for name in ("torus", "shapes", "lowpoly_sphere")]
    first = render(scenes[0]).image
    for other in scenes[1:]:
        render(other)
    np.testing.assert_array_equal(render(scenes[0]).image, first)


def test_planes_buffer_is_per_thread():
    # Renders on two threads must never write one buffer.
    import threading

    from gouraud.kernels import tiles

    mine = tiles._planes_buffer(10, 3)
    theirs = []
    worker = threading.Thread(target=lambda: theirs.append(tiles._planes_buffer(10, 3)))
    worker.start()
    worker.join()
    assert not np.shares_memory(mine, theirs[0])
    assert np.shares_memory(mine, tiles._planes_buffer(5, 7))  # the same thread's is reused


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong", "hybrid"])
@pytest.mark.parametrize("pixel_path", ["planes", "vertices"], indirect=True)
def test_kept_pixel_scratch_leaves_no_trace(rng, shading, pixel_path):
    # The tile pass's buffers are kept across renders (tiles.pixel_scratch): filled with NaN
    # and huge indices first, they must give the image that fresh buffers give, so no pass
    # reads a value it did not write in this chunk.
    from gouraud.kernels import tiles

    world = _blob(rng)
    scene = _scene((0.5, 0.8, 3.0), True, shading)
    fresh = render(scene, world=world).image
    floats, ints = tiles.pixel_scratch()
    for block in floats:
        block.fill(np.nan)
    for block in ints:
        block.fill(2 ** 30)
    np.testing.assert_array_equal(render(scene, world=world).image, fresh)


def test_pixel_scratch_is_per_thread_and_kept():
    import threading

    from gouraud.kernels import tiles

    floats, ints = tiles.pixel_scratch()
    assert len(floats) == len(ints) == numba.config.NUMBA_NUM_THREADS
    assert all(f.size == tiles.SCRATCH_FLOATS and i.size == tiles.SCRATCH_INTS
               for f, i in zip(floats, ints))
    # Each Numba thread's blocks are allocations of their own (not views of one shared block,
    # whose one reference count every thread would update).
    blocks = list(floats) + list(ints)
    assert all(b.base is None for b in blocks)
    assert not any(np.shares_memory(a, b) for k, a in enumerate(blocks) for b in blocks[k + 1:])
    again = tiles.pixel_scratch()
    assert all(a is b for a, b in zip(again[0] + again[1], floats + ints))
    theirs = []
    worker = threading.Thread(target=lambda: theirs.append(tiles.pixel_scratch()))
    worker.start()
    worker.join()
    assert not any(np.shares_memory(a, b) for a in theirs[0][0] + theirs[0][1]
                   for b in blocks)


def test_scratch_views_partition_the_blocks():
    # Every buffer of a thread's PixelScratch is a disjoint, C-contiguous view of its blocks,
    # and together they cover each block exactly.
    from gouraud.kernels import tiles

    floats = np.zeros(tiles.SCRATCH_FLOATS)
    ints = np.zeros(tiles.SCRATCH_INTS, np.int32)
    views = tiles.scratch_views(floats, ints)
    for block in (floats, ints):
        mine = [v for v in views if v.dtype == block.dtype]
        assert all(v.flags.c_contiguous and np.shares_memory(v, block) for v in mine)
        assert sum(v.size for v in mine) == block.size
        for v in mine:
            v += 1
        assert (block == 1).all()  # each element in exactly one view
    n = tiles.SCRATCH_ROW
    assert n >= tiles.CHUNK_PIXELS
    assert views.xy.shape == (2, n) and views.points.shape == (6, n)
    assert views.zbuf.shape == views.tbuf.shape == (raster.TILE ** 2,)


@pytest.mark.parametrize("size", [(160, 120), (97, 61)])
def test_direct_plane_shading_equals_the_pixel_list_path(rng, monkeypatch, size):
    # Gouraud from planes shades each tile straight into the frame (tiles.shade_chunk_planes);
    # it must give the listed pixels' shade_gouraud + write_pixels image bit for bit, covered
    # pixel counts included (partial tiles at the frame's edge, background, two-sided faces).
    from gouraud.kernels import tiles

    monkeypatch.setattr(tiles, "PIXELS_PER_TRIANGLE_FOR_PLANES", 0)
    world = _blob(rng)
    scene = replace(_scene((0.5, 0.8, 3.0), True, "gouraud"), width=size[0], height=size[1],
                    background=(0.1, 0.2, 0.3))
    direct = render(scene, world=world)
    monkeypatch.setattr(tiles, "DIRECT_PLANES", False)
    listed = render(scene, world=world)
    np.testing.assert_array_equal(direct.image, listed.image)
    assert direct.stats["pixels_covered"] == listed.stats["pixels_covered"]
    assert (direct.image == np.float32([0.1, 0.2, 0.3])).all(axis=2).any()


def _runs_twin(materials):
    """numpy: the starts of the runs of equal values, then the length."""
    n = len(materials)
    starts = np.flatnonzero(np.r_[True, materials[1:] != materials[:-1]]) if n else np.zeros(0, int)
    return np.r_[starts, n]


@pytest.mark.parametrize("kind", ["random", "one", "alternating", "empty", "single"])
def test_material_runs_match_numpy(rng, kind):
    n = {"empty": 0, "single": 1}.get(kind, 500)
    materials = {"random": np.repeat(rng.integers(0, 3, 60), rng.integers(1, 20, 60))[:n],
                 "one": np.zeros(n, int), "alternating": np.arange(n) % 2,
                 "empty": np.zeros(0, int), "single": np.array([4])}[kind]
    n = len(materials)
    fms = np.zeros((3, n + 5), np.int32)
    fms[1, :n] = materials
    fms[1, n:] = 99  # past n: never read
    runs = np.full(n + 6, -7, np.int32)
    count = pixels.material_runs(n, fms, runs)
    np.testing.assert_array_equal(runs[:count + 1], _runs_twin(materials))


@pytest.mark.parametrize("layout", ["runs", "alternating", "one"])
def test_lighting_passes_by_material_runs_match_numpy_per_pixel(rng, layout):
    # The lighting passes read each run's material once (pixels.material_runs); against numpy
    # Blinn-Phong pixel by pixel, on runs of every length down to materials alternating per
    # pixel, a directional and a point light, with the cutoffs the renderer applies.
    from gouraud.kernels.lighting import (LIGHT_COLUMNS, MAT_COLUMNS, make_lights,
                                          make_materials, with_specular_cutoffs)
    n = 3000
    keys = ("albedo", "ka", "kd", "ks", "shininess", "specular_color", "two_sided")
    materials = make_materials([dict(zip(keys, row)) for row in (
        ((0.8, 0.3, 0.2), 0.1, 0.7, 0.5, 40.0, (1.0, 1.0, 1.0), False),
        ((0.2, 0.6, 0.9), 0.2, 0.5, 0.9, 300.0, (1.0, 0.8, 0.6), False),
        ((0.5, 0.5, 0.5), 0.3, 0.6, 0.0, 10.0, (1.0, 1.0, 1.0), False))])
    lights = make_lights([dict(kind="directional", vector=(-0.4, -0.6, -0.7),
                               radiance=(1.0, 0.9, 0.8)),
                          dict(kind="point", vector=(2.0, 1.5, 2.5), radiance=(0.6, 0.7, 1.0))])
    assert materials.shape[1] == MAT_COLUMNS and lights.shape[1] == LIGHT_COLUMNS
    mat = with_specular_cutoffs(materials, lights)
    m = {"runs": np.repeat(rng.integers(0, 3, n), rng.integers(1, 40, n))[:n],
         "alternating": np.arange(n) % 3, "one": np.ones(n, int)}[layout]
    eye = np.array([0.3, 0.2, 4.0])
    p = rng.uniform(-1.0, 1.0, (n, 3))
    # Normals facing the lights' half-way vectors now and then, so highlights are in the list.
    v = eye - p
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    l0 = lights[0, 1:4]  # (stored as the unit vector towards the light)
    h = v + l0
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    nrm = np.where(rng.random((n, 1)) < 0.5, h, rng.normal(size=(n, 3)))
    nrm += 0.01 * rng.normal(size=(n, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    fms = np.zeros((3, n), np.int32)
    fms[1] = m
    runs = np.zeros(n + 1, np.int32)
    n_runs = pixels.material_runs(n, fms, runs)
    view = np.zeros((6, n))
    view[:3] = p.T
    pixels.view_vectors(n, eye, view)
    rgb = np.zeros((3, n))
    ndh = np.zeros(n)
    ambient = np.array([0.2, 0.25, 0.3])
    pixels.add_ambient(n_runs, runs, fms, mat, ambient, rgb)
    for j in range(len(lights)):
        pixels.add_light(n_runs, runs, fms, np.ascontiguousarray(nrm.T), view, mat, lights, j,
                         True, True, np.zeros(0, np.bool_), False, rgb, ndh)
        pixels.add_specular(n_runs, runs, fms, ndh, mat, lights, j, rgb)
    ref = naive.blinn_phong(p, nrm, m, materials, lights, ambient, eye)
    atol = TILE_COLOUR_ATOL + len(lights) * SPECULAR_FLOOR
    np.testing.assert_allclose(rgb.T, ref, atol=atol, rtol=0)
    assert ref.max() > 0.8  # the specular term was exercised
