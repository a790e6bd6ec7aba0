"""Rasterizer: coverage against the integer twin, the fill rule, clipping, determinism."""
import os

import numba
import numpy as np
from hypothesis import given, settings, strategies as st

from gouraud.kernels import raster
from gouraud.kernels.clip import MAX_POLY, clip_polygon
from tests import naive
from tests.render_helpers import soup_setup
from tests.tolerances import FLOAT64_ATOL, SNAPPED_BARYCENTRIC_ATOL, VIS_FLOAT32_ATOL


def clip_from_px(tri_px, width, height, z=0.0):
    """(T, 3, 4) clip coordinates (w = 1) of triangles given in pixel coordinates."""
    tri_px = np.asarray(tri_px, np.float64)
    out = np.ones(tri_px.shape[:2] + (4,))
    out[..., 0] = tri_px[..., 0] / width * 2.0 - 1.0
    out[..., 1] = 1.0 - tri_px[..., 1] / height * 2.0
    out[..., 2] = z
    return out


def raster_px(tri_px, width, height, z=0.0):
    s = soup_setup(clip_from_px(tri_px, width, height, z), width, height)
    return raster.rasterize(s, width, height), s


def pieces(tris):
    """Each raster triangle of `tris` on its own (same clip_bary table)."""
    for k in range(len(tris.face)):
        yield tris._replace(**{f: getattr(tris, f)[k:k + 1] for f in tris._fields
                               if f != "clip_bary"})


def hit_count(tri_px, width, height):
    """How many of the triangles cover each pixel, each rasterized on its own."""
    hits = np.zeros((height, width), np.int32)
    for tri in tri_px:
        vis, _ = raster_px([tri], width, height)
        hits += vis.face >= 0
    return hits


def test_subpixel_matches_twin():
    assert raster.SUBPIXEL == naive.SUB


coord = st.floats(-4.0, 36.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(st.lists(coord, min_size=8, max_size=8))
def test_shared_edge_covers_each_pixel_once(c):
    # Quad a b c d split along a-c: every pixel centre inside the quad is hit exactly once.
    a, b, cc, d = (c[0], c[1]), (c[2], c[3]), (c[4], c[5]), (c[6], c[7])
    tris = [[a, b, cc], [a, cc, d]]
    w, h = 32, 32
    hits = hit_count(tris, w, h)
    ref_ids, ref_hits = naive.coverage(tris, w, h)
    np.testing.assert_array_equal(hits, ref_hits)
    # Shared edge: no pixel is hit twice when the two triangles lie on opposite sides of it.
    def side(p):
        return (cc[0] - a[0]) * (p[1] - a[1]) - (cc[1] - a[1]) * (p[0] - a[0])
    if side(b) * side(d) < 0:
        assert hits.max() <= 1


@settings(max_examples=40, deadline=None)
@given(st.floats(3.0, 29.0), st.floats(3.0, 29.0), st.integers(3, 17),
       st.floats(0.0, 6.283))
def test_fan_covers_disc_once(cx, cy, n, phase):
    # A fan around a centre point: each covered pixel is hit exactly once, and the union equals
    # the twin's coverage of the polygon.
    angles = phase + np.arange(n) * 2 * np.pi / n
    ring = [(cx + 12 * np.cos(t), cy + 12 * np.sin(t)) for t in angles]
    tris = [[(cx, cy), ring[i], ring[(i + 1) % n]] for i in range(n)]
    hits = hit_count(tris, 32, 32)
    assert hits.max() == 1
    _, ref_hits = naive.coverage(tris, 32, 32)
    np.testing.assert_array_equal(hits, ref_hits)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-8.0, 40.0, allow_nan=False), min_size=6, max_size=6))
def test_single_triangle_matches_twin(c):
    tri = [[(c[0], c[1]), (c[2], c[3]), (c[4], c[5])]]
    vis, _ = raster_px(tri, 32, 24)
    ref, _ = naive.coverage(tri, 32, 24)
    np.testing.assert_array_equal(vis.face, ref)


def test_top_left_rule_cases():
    # Pixel centres exactly on edges: a 4x4 square of pixel centres split along its diagonal.
    # Square corners sit on pixel centres (x.5), so the edges pass through centres.
    sq = [(0.5, 0.5), (4.5, 0.5), (4.5, 4.5), (0.5, 4.5)]
    tris = [[sq[0], sq[1], sq[2]], [sq[0], sq[2], sq[3]]]
    hits = hit_count(tris, 6, 6)
    # Top edge (y = 0.5) and left edge (x = 0.5) are in; bottom (4.5) and right (4.5) are out.
    expected = np.zeros((6, 6), np.int32)
    expected[0:4, 0:4] = 1
    np.testing.assert_array_equal(hits, expected)
    # Both windings give the same coverage.
    flipped = [[t[0], t[2], t[1]] for t in tris]
    np.testing.assert_array_equal(hit_count(flipped, 6, 6), expected)


def test_tiny_and_sliver_triangles():
    # A triangle smaller than a pixel that contains no centre covers nothing; one around a
    # centre covers exactly that pixel; a long sliver covers only pixels the twin says.
    vis, _ = raster_px([[(3.1, 3.1), (3.4, 3.1), (3.1, 3.4)]], 8, 8)
    assert (vis.face >= 0).sum() == 0
    vis, _ = raster_px([[(3.3, 3.3), (3.9, 3.4), (3.4, 3.9)]], 8, 8)
    assert (vis.face >= 0).sum() == 1 and vis.face[3, 3] == 0
    sliver = [[(0.2, 0.4), (31.7, 5.6), (31.7, 5.61)]]
    vis, _ = raster_px(sliver, 32, 8)
    ref, _ = naive.coverage(sliver, 32, 8)
    np.testing.assert_array_equal(vis.face, ref)


def test_zero_area_in_screen_space_draws_nothing():
    vis, _ = raster_px([[(1.0, 1.0), (5.0, 5.0), (9.0, 9.0)]], 12, 12)
    assert (vis.face < 0).all()


def test_depth_test_nearer_wins_regardless_of_order():
    big = [(0.0, 0.0), (16.0, 0.0), (0.0, 16.0)]
    for order in ((0.5, -0.5), (-0.5, 0.5)):
        clip = np.concatenate([clip_from_px([big], 16, 16, order[0]),
                               clip_from_px([big], 16, 16, order[1])])
        s = soup_setup(clip, 16, 16)
        vis = raster.rasterize(s, 16, 16)
        nearer = int(np.argmin(order))
        covered = vis.face >= 0
        assert covered.any() and (vis.face[covered] == nearer).all()
        assert np.allclose(vis.depth[covered], min(order))


def test_perspective_correct_barycentrics():
    # One triangle with different w per corner: the barycentrics at a pixel must equal the
    # perspective-correct values (l_i/w_i) / sum(l/w) from its screen-space barycentrics l.
    clip = np.array([[[-1.0, -1.0, 0.0, 1.0], [4.0, -4.0, 0.0, 4.0], [-2.0, 2.0, 0.0, 2.0]]])
    s = soup_setup(clip, 20, 20)
    vis = raster.rasterize(s, 20, 20)
    ndc = clip[0, :, :2] / clip[0, :, 3:]
    px = np.stack([(ndc[:, 0] + 1) / 2 * 20, (1 - ndc[:, 1]) / 2 * 20], axis=1)
    w = clip[0, :, 3]
    ys, xs = np.nonzero(vis.face >= 0)
    assert len(ys) > 20
    for y, x in zip(ys, xs):
        b = naive.perspective_barycentrics(px, w, x, y)
        assert abs(vis.b1[y, x] - b[1]) < SNAPPED_BARYCENTRIC_ATOL
        assert abs(vis.b2[y, x] - b[2]) < SNAPPED_BARYCENTRIC_ATOL


def test_near_plane_clipping_never_divides_by_nonpositive_w():
    # A triangle with one corner behind the eye (w < 0) and one on the eye plane (w = 0).
    clip_pos = np.array([[0.0, 0.0, 0.5, 1.0], [0.5, 0.2, -3.0, -2.0], [-0.4, 0.3, 0.0, 0.0]])
    poly = np.empty((MAX_POLY, 4))
    bary = np.empty((MAX_POLY, 3))
    n = clip_polygon(clip_pos.copy(), poly, bary, np.empty((MAX_POLY, 4)),
                     np.empty((MAX_POLY, 3)))
    assert n >= 3
    w, z = poly[:n, 3], poly[:n, 2]
    assert (w > 0).all() and (z >= -w - FLOAT64_ATOL).all()
    # The clipped corners' barycentrics reproduce their clip positions.
    np.testing.assert_allclose(bary[:n] @ clip_pos, poly[:n], atol=FLOAT64_ATOL)
    tris = raster.setup_triangles(clip_pos, np.array([[0, 1, 2]], np.int32), 32, 32)
    assert len(tris.face) == n - 2 and (tris.clip_ref >= 0).all()
    np.testing.assert_allclose(tris.clip_bary.sum(axis=2), 1.0, atol=FLOAT64_ATOL)
    vis = raster.rasterize(tris, 32, 32)
    covered = vis.face >= 0
    assert covered.any()
    assert np.isfinite(vis.depth[covered]).all()
    assert (np.abs(vis.depth[covered]) <= 1 + VIS_FLOAT32_ATOL).all()
    assert (vis.b1[covered] >= -VIS_FLOAT32_ATOL).all()
    assert (vis.b2[covered] >= -VIS_FLOAT32_ATOL).all()


def test_triangle_behind_the_eye_is_culled():
    clip_pos = np.array([[0.0, 0.0, -2.0, -1.0], [0.5, 0.0, -2.0, -1.0], [0.0, 0.5, -2.0, -1.0]])
    tris = raster.setup_triangles(clip_pos, np.array([[0, 1, 2]], np.int32), 16, 16)
    assert len(tris.face) == 0


def test_guard_band_clipping_keeps_coverage():
    # A huge triangle reaching far outside the guard band covers the whole screen exactly once.
    clip_pos = np.array([[-1e4, -1e4, 0.0, 1.0], [1e4, -1e4, 0.0, 1.0], [0.0, 1e4, 0.0, 1.0]])
    tris = raster.setup_triangles(clip_pos, np.array([[0, 1, 2]], np.int32), 16, 16)
    assert len(tris.face) > 1
    hits = np.zeros((16, 16), np.int32)
    for piece in pieces(tris):
        hits += raster.rasterize(piece, 16, 16).face >= 0
    assert (hits == 1).all()


def test_setup_drops_only_triangles_that_cover_no_pixel(rng):
    # Culling in setup (no pixel centre in the box, zero area) never drops a triangle that
    # covers a pixel (it may keep some that cover none: the box test is conservative).
    tris_px = rng.uniform(-5, 37, size=(300, 3, 2))
    tris_px[::3] = tris_px[::3, :1] + rng.uniform(-0.6, 0.6, size=(100, 3, 2))  # tiny ones
    s = soup_setup(clip_from_px(tris_px, 32, 32), 32, 32)
    assert len(s.face) < 300
    kept = set(s.face.tolist())
    for t in range(300):
        vis, _ = raster_px(tris_px[t:t + 1], 32, 32)
        if t not in kept:
            assert not (vis.face >= 0).any()


def test_same_image_for_one_and_two_threads(rng):
    tris = rng.uniform(-10, 138, size=(400, 3, 2))
    z = rng.uniform(-0.9, 0.9, size=(400, 3))
    clip = clip_from_px(tris, 128, 96)
    clip[..., 2] = z
    results = []
    for threads in (1, 2):
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        s = soup_setup(clip, 128, 96)
        results.append(raster.rasterize(s, 128, 96))
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    a, b = results
    np.testing.assert_array_equal(a.face, b.face)
    np.testing.assert_array_equal(a.depth, b.depth)
    covered = a.face >= 0  # barycentrics are defined only there
    assert covered.mean() > 0.5
    np.testing.assert_array_equal(a.b1[covered], b.b1[covered])
    np.testing.assert_array_equal(a.b2[covered], b.b2[covered])


def test_kernels_compile_once():
    raster_px([[(0, 0), (5, 0), (0, 5)]], 8, 8)
    # A mesh past one setup chunk also reaches the parallel setup kernels (whatever ran before).
    n = raster.SETUP_CHUNK + 1
    rng = np.random.default_rng(0)
    clip = np.column_stack([rng.uniform(-1, 1, (3 * n, 2)), np.zeros(3 * n), np.ones(3 * n)])
    raster.setup_triangles(clip, np.arange(3 * n, dtype=np.int32).reshape(n, 3), 8, 8, False)
    assert len(raster._visibility_tiles.signatures) == 1
    assert len(raster._fill.signatures) == 1


def test_triangle_arrays_share_one_block_without_overlap():
    # setup's arrays are views of one allocation (raster._one_block): each must be
    # C-contiguous, of its shape and dtype, 64-byte aligned, and apart from every other.
    from gouraud.kernels.raster import _one_block

    from gouraud.kernels.raster import ONE_BLOCK_MIN_BYTES

    big = ONE_BLOCK_MIN_BYTES // 72 + 1  # rows of 9 float64: over the one-block size
    specs = [((5, 3), np.int32), ((0, 3, 3), np.float64), ((7,), np.uint8),
             ((big, 3, 3), np.float64), ((1,), np.int32)]
    arrays = _one_block(specs)
    assert arrays[0].base is not None and arrays[0].base is arrays[3].base  # one block
    for a, (shape, dtype) in zip(arrays, specs):
        assert a.shape == shape and a.dtype == dtype and a.flags.c_contiguous
        # (numpy may give an empty view any address)
        assert a.size == 0 or a.__array_interface__["data"][0] % 64 == 0
    for i, a in enumerate(arrays):
        a[...] = i + 1
    for i, a in enumerate(arrays):
        assert (a == i + 1).all()  # no later array wrote over it


def _z_buffer_twin(tris, width, height):
    """(face, depth) of the depth test done by brute force: every raster triangle's coverage
    on its own, its float64 depth from its plane at each pixel, and at each pixel the least
    depth wins, a tie going to a front-facing triangle over a back-facing one, then to the
    earlier triangle (raster.raster_tile)."""
    py, px = np.mgrid[0:height, 0:width].astype(np.float64)
    best = np.full((height, width), np.inf)
    key = np.full((height, width, 2), np.iinfo(np.int64).max)
    face = np.full((height, width), -1, np.int32)
    for t, alone in enumerate(pieces(tris)):
        mine = raster.rasterize(alone, width, height).face >= 0
        zc, zx, zy = tris.z_plane[t]
        depth = (zc + zy * py) + zx * px
        back = int((tris.flags[t] & raster.FLAG_FRONT) == 0)
        wins = mine & ((depth < best) | ((depth == best) & ((back < key[..., 0])
                                                           | ((back == key[..., 0])
                                                              & (t < key[..., 1])))))
        best[wins] = depth[wins]
        key[wins] = (back, t)
        face[wins] = tris.face[t]
    return face, best


def _facing_soup(rng, n, width, height):
    """Clip coordinates of n triangles over the frame, a random half wound back to front, at
    random depths; some cover whole tiles, some are exact copies of others (ties of equal
    depth; a copy with its corners reversed would not tie exactly: its plane rounds apart)."""
    clip = []
    for _ in range(n):
        if rng.random() < 0.3:
            corners = np.array([[-width, -height], [3 * width, -height], [-width, 3 * height]],
                               np.float64)  # covers every tile
        else:
            corners = rng.uniform(-8, max(width, height) + 8, (3, 2))
        if rng.random() < 0.5:
            corners = corners[::-1]
        z = rng.uniform(-0.9, 0.9, 3) if rng.random() < 0.7 else np.full(3, rng.uniform(-0.9, 0.9))
        clip.append(np.column_stack([corners[:, 0] / width * 2 - 1, 1 - corners[:, 1] / height * 2,
                                     z, np.ones(3)]))
        if rng.random() < 0.2:  # the same triangle again
            clip.append(clip[-1])
    return np.array(clip)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.integers(2, 12))
def test_tile_depth_test_matches_brute_force_z_buffer(seed, n):
    # Back faces are drawn after front faces and skipped whole when their depth bound lies at
    # or beyond a fully covered tile's deepest depth: the result must be that of a plain depth
    # test of every triangle at every pixel.
    rng = np.random.default_rng(seed)
    width, height = 80, 70  # tiles of 32: full, partial and frame-edge tiles
    tris = soup_setup(_facing_soup(rng, n, width, height), width, height)
    vis = raster.rasterize(tris, width, height)
    face, depth = _z_buffer_twin(tris, width, height)
    np.testing.assert_array_equal(vis.face, face)
    # The twin rounds the plane unfused; the kernel may fuse its multiply-adds.
    np.testing.assert_allclose(vis.depth, depth.astype(np.float32), rtol=1e-6, atol=1e-7)


def test_hidden_back_faces_are_skipped_without_changing_the_image():
    # A front face covering the frame, with back faces behind it (skipped: their bound is
    # beyond its depth) and one back face in front of it (drawn: it is nearer).
    width = height = 64
    cover = [(-64.0, -64.0), (192.0, -64.0), (-64.0, 192.0)]
    small = [(10.0, 10.0), (40.0, 12.0), (12.0, 40.0)]
    clip = np.concatenate([
        clip_from_px([small], width, height, 0.8),         # back face, behind
        clip_from_px([cover[::-1]], width, height, 0.2),   # front face
        clip_from_px([small], width, height, -0.5),        # back face, in front
    ])
    tris = soup_setup(clip, width, height)
    assert list((tris.flags & raster.FLAG_FRONT) != 0) == [False, True, False]
    vis = raster.rasterize(tris, width, height)
    face, _ = _z_buffer_twin(tris, width, height)
    np.testing.assert_array_equal(vis.face, face)
    assert (vis.face == 2).any() and (vis.face == 1).any() and not (vis.face == 0).any()


@settings(max_examples=200, deadline=None)
@given(st.floats(-2.0, 2.0), st.floats(-1e-2, 1e-2), st.floats(-1e-2, 1e-2),
       st.integers(0, 4000), st.integers(0, 31), st.integers(0, 4000), st.integers(0, 31))
def test_depth_floor_bounds_every_pixel_depth(zc, zx, zy, px0, w, py0, h):
    # The bound must lie at or below the depth the rasterizer computes at every pixel of the
    # box (z_row = zc + zy * py, z = z_row + zx * px, fused as the kernel may fuse them), and
    # close to the true least value.
    z_plane = np.array([[zc, zx, zy]])
    tris = soup_setup(clip_from_px([[(0.0, 0.0), (4.0, 0.0), (0.0, 4.0)]], 8, 8), 8, 8)
    tris = tris._replace(z_plane=z_plane)
    px1, py1 = px0 + w, py0 + h
    floor = raster._depth_floor(tris, 0, px0, py0, px1, py1)
    px = np.arange(px0, px1 + 1, dtype=np.float64)
    py = np.arange(py0, py1 + 1, dtype=np.float64)
    z_row = zc + zy * py
    z = z_row[:, None] + zx * px[None, :]
    assert floor <= z.min() - abs(z.min()) * 1e-15
    size = abs(zc) + abs(zx) * px1 + abs(zy) * py1
    assert floor >= z.min() - 1e-13 * size - 1e-300


def test_front_face_wins_a_tie_with_a_back_face():
    # At depth 0 every plane is exactly 0, so the two overlapping triangles tie at every pixel
    # both cover: the front face wins whichever comes first.
    width = height = 40
    a = [(2.0, 2.0), (36.0, 4.0), (4.0, 36.0)]   # back-facing as given (see flags below)
    b = [(30.0, 30.0), (6.0, 8.0), (34.0, 6.0)]
    for order in ((a, b[::-1]), (b[::-1], a)):
        tris = soup_setup(np.concatenate([clip_from_px([t], width, height, 0.0) for t in order]),
                          width, height)
        front = (tris.flags & raster.FLAG_FRONT) != 0
        assert front.sum() == 1
        vis = raster.rasterize(tris, width, height)
        both = np.ones((height, width), bool)
        for t, alone in enumerate(pieces(tris)):
            both &= raster.rasterize(alone, width, height).face >= 0
        assert both.any()
        assert (vis.face[both] == int(np.flatnonzero(front)[0])).all()


# ---- Setup's block kept across frames ------------------------------------------------------------

def _big_soup(rng, n=12_000, width=200, height=150):
    """A soup whose setup arrays pass raster.ONE_BLOCK_MIN_BYTES (one block)."""
    tri_px = rng.uniform(0, 150, size=(n, 3, 2))
    clip = np.ones((n, 3, 4))
    clip[..., 0] = tri_px[..., 0] / width * 2 - 1
    clip[..., 1] = 1 - tri_px[..., 1] / height * 2
    clip[..., 2] = rng.uniform(-0.5, 0.5, size=(n, 3))
    return clip


def test_setup_reuses_the_kept_block_once_per_frame_and_never_outside_one(rng):
    clip = _big_soup(rng)
    with raster.kept_setup_block():
        first = soup_setup(clip, 200, 150)
        nested = soup_setup(clip, 200, 150)  # a render nested in the frame: its own arrays
        assert not np.shares_memory(first.w_plane, nested.w_plane)
        saved = {k: getattr(first, k).copy() for k in first._fields}
    with raster.kept_setup_block():
        second = soup_setup(clip, 200, 150)
        # The next frame writes the same block, and the same values as a fresh block holds.
        assert np.shares_memory(first.w_plane, second.w_plane)
        for k in first._fields:
            np.testing.assert_array_equal(getattr(second, k), saved[k])
            np.testing.assert_array_equal(getattr(nested, k), saved[k])
    outside = soup_setup(clip, 200, 150)
    assert not np.shares_memory(outside.w_plane, second.w_plane)


def test_kept_block_nested_in_a_block_is_the_outer_one(rng):
    clip = _big_soup(rng)
    with raster.kept_setup_block():
        with raster.kept_setup_block():
            first = soup_setup(clip, 200, 150)
        # Still the outer frame: the block stays with `first`.
        again = soup_setup(clip, 200, 150)
        assert not np.shares_memory(first.w_plane, again.w_plane)


def test_frames_that_reuse_the_kept_block_give_the_first_frames_images():
    # The first frame sets up in a new block, the next ones in that block again; the error map
    # renders the Phong reference inside each (a nested setup, in a block of its own).
    from dataclasses import replace

    from gouraud import pipeline, warmup
    from gouraud.io.scene import load_scene, with_overrides
    from tests.conftest import SCENES

    scene = with_overrides(load_scene(os.path.join(SCENES, "lowpoly_sphere.toml")),
                           shading="gouraud", outputs=("color", "error"))
    world = warmup.grid_world(70)
    scene = replace(scene, width=256, height=192, camera=warmup.FACING)
    raster._kept.block = None  # (whatever an earlier test left on this thread)
    runs = [pipeline.render(scene, world=world) for _ in range(3)]
    assert raster._kept.block is not None
    assert isinstance(runs[0].extras.get("error"), np.ndarray)
    for run in runs[1:]:
        np.testing.assert_array_equal(run.image, runs[0].image)
        for key in runs[0].extras:
            if isinstance(runs[0].extras[key], np.ndarray):
                np.testing.assert_array_equal(run.extras[key], runs[0].extras[key])
