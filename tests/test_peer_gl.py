"""The OpenGL peer (benchmarks/peer_gl.py) draws what we draw: our Phong and Gouraud images
against GLSL on llvmpipe, same scene; skipped where moderngl or a headless EGL context is
missing."""
import dataclasses
import os
import subprocess
import sys

import numpy as np
import pytest

from tests import tolerances as tol
from tests.conftest import PROJECT

BENCHMARKS = os.path.join(PROJECT, "benchmarks")
if BENCHMARKS not in sys.path:
    sys.path.insert(0, BENCHMARKS)

import peer_gl  # noqa: E402  (imports no GL module: that happens in create_context)


def test_peer_module_needs_no_moderngl():
    # Everything else must work without the peer: importing it pulls in no GL module, and
    # asking for a context without moderngl is a one-line PeerUnavailable, not a traceback.
    code = ("import sys; sys.modules['moderngl'] = None; import peer_gl\n"
            "try:\n    peer_gl.create_context()\nexcept peer_gl.PeerUnavailable as e:\n"
            "    print('unavailable:', e)\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=BENCHMARKS, capture_output=True,
                         text=True, check=True).stdout
    assert out.startswith("unavailable: moderngl is not installed")


@pytest.fixture(scope="module")
def peer():
    pytest.importorskip("moderngl")
    try:
        gl = peer_gl.GLPeer()
    except peer_gl.PeerUnavailable as e:
        pytest.skip(str(e))
    yield gl
    gl.release()


@pytest.fixture(scope="module")
def bench_peer():
    import bench_peer

    return bench_peer


def _bowl(bench_peer):
    """An open bowl: the icosphere (1,280 faces) below y = 0.3, so its inside (back faces) shows."""
    sphere = bench_peer.icosphere(3)
    keep = sphere.positions[sphere.faces].mean(axis=1)[:, 1] < 0.3
    return sphere._replace(faces=sphere.faces[keep], face_material=sphere.face_material[keep])


def _scenes(bench_peer):
    from gouraud.io.scene import Light, Material

    sphere = (bench_peer.icosphere(4),
              bench_peer.make_scene("sphere", 320, 240,
                                    bench_peer.sphere_distance(0.4, 320, 240)))
    # Point light, two-sided material, a coloured albedo, self-occlusion (the near rim).
    bowl = (_bowl(bench_peer),
            bench_peer.make_scene("bowl", 320, 240, 3.2,
                                  material=Material(color=(0.9, 0.6, 0.3), ks=0.5,
                                                    shininess=32.0, two_sided=True),
                                  lights=(Light("point", (1.5, 2.5, 1.0), (1.0, 0.95, 0.9),
                                                1.0),),
                                  eye_dir=(0.0, 1.2, 1.0)))
    return dict(sphere=sphere, bowl=bowl)


@pytest.fixture(scope="module")
def scenes(bench_peer):
    return _scenes(bench_peer)


def _with_material(scene, **changes):
    obj = scene.objects[0]
    return dataclasses.replace(scene, objects=(
        dataclasses.replace(obj, material=dataclasses.replace(obj.material, **changes)),))


def _ours_and_gl(peer, world, scene, shading, gl_scene=None):
    """(our image, our coverage, GLFrame); the GL side may draw a different scene."""
    from gouraud.io.scene import with_overrides

    image, covered, _ = peer_gl.render_ours_with_coverage(with_overrides(scene, shading=shading),
                                                          world)
    peer.upload_world(world)
    frame = peer.render_inputs(shading, peer_gl.peer_inputs(gl_scene or scene, world), read=True)
    return image, covered, frame


@pytest.mark.parametrize("shading", ["phong", "gouraud"])
@pytest.mark.parametrize("name", ["sphere", "bowl"])
def test_gl_peer_matches_ours(peer, scenes, name, shading):
    world, scene = scenes[name]
    image, covered, frame = _ours_and_gl(peer, world, scene, shading)
    assert frame.image.shape == image.shape and frame.image.dtype == np.float32
    # Coverage: the same pixels, up to silhouette pixel centres; none off the silhouettes.
    assert covered.sum() > 0.3 * covered.size
    assert (covered != frame.covered).sum() <= tol.PEER_GL_COVERAGE_DIFF * covered.sum()
    assert peer_gl.coverage_mismatch_off_silhouette(covered, frame.covered) == 0
    # Shading: the covered interior agrees to float32 precision (row order included: the
    # highlight is off-centre, a flipped image would fail).
    interior = peer_gl.interior_mask(covered, frame.covered)
    assert interior.sum() > 0.8 * covered.sum()
    assert peer_gl.masked_psnr(image, frame.image, interior) >= tol.PEER_GL_PSNR_DB
    # Background where nothing was drawn.
    assert np.all(frame.image[~frame.covered] == 0.0)


@pytest.mark.parametrize("shading", ["phong", "gouraud"])
def test_both_cull_the_closed_sphere_and_draw_the_same(peer, bench_peer, shading):
    # bench_peer --cull: ours "auto" (the benchmark world carries its closure) and GL_CULL_FACE
    # both drop the back faces, and neither image changes for it.
    from gouraud.io.scene import with_overrides

    case = bench_peer.Case("scenes", "sphere", 4, 320, 240, 1)
    world = bench_peer.case_world(case)
    scene = bench_peer.case_scene(case, shading)
    culled = with_overrides(scene, cull_backfaces="auto")
    ours, covered, stats = peer_gl.render_ours_with_coverage(culled, world)
    drawn, _, drawn_stats = peer_gl.render_ours_with_coverage(scene, world)
    assert stats["backfaces_culled"] and not drawn_stats["backfaces_culled"]
    assert stats["triangles_rasterized"] < drawn_stats["triangles_rasterized"]
    np.testing.assert_array_equal(ours, drawn)
    peer.upload_world(world)
    inputs = peer_gl.peer_inputs(culled, world)
    gl_culled = peer.render_inputs(shading, inputs, read=True, cull=True)
    gl_drawn = peer.render_inputs(shading, inputs, read=True)
    np.testing.assert_array_equal(gl_culled.image, gl_drawn.image)
    interior = peer_gl.interior_mask(covered, gl_culled.covered)
    assert peer_gl.masked_psnr(ours, gl_culled.image, interior) >= tol.PEER_GL_PSNR_DB
    # GL_CULL_FACE does cull: seen from inside, every face is a back face.
    inside = with_overrides(dataclasses.replace(
        scene, camera=dataclasses.replace(scene.camera, eye=(0.0, 0.0, 0.2), near=0.01)))
    frame = peer.render_inputs(shading, peer_gl.peer_inputs(inside, world), read=True, cull=True)
    assert not frame.covered.any()


@pytest.mark.parametrize("shading", ["phong", "gouraud"])
def test_gl_peer_comparison_can_fail(peer, scenes, shading):
    # A slightly wrong shininess (60 for 64) on the GL side must fall below the bar, and so
    # must ignoring the bowl's two-sided material (its inside lit with N instead of -N).
    world, scene = scenes["sphere"]
    image, covered, frame = _ours_and_gl(peer, world, scene, shading,
                                         gl_scene=_with_material(scene, shininess=60.0))
    assert (peer_gl.masked_psnr(image, frame.image, peer_gl.interior_mask(covered, frame.covered))
            < tol.PEER_GL_PSNR_DB)
    world, scene = scenes["bowl"]
    image, covered, frame = _ours_and_gl(peer, world, scene, shading,
                                         gl_scene=_with_material(scene, two_sided=False))
    assert (peer_gl.masked_psnr(image, frame.image, peer_gl.interior_mask(covered, frame.covered))
            < tol.PEER_GL_PSNR_DB)


def test_silhouette_masks():
    covered = np.zeros((6, 7), bool)
    covered[1:5, 2:6] = True
    sil = peer_gl.silhouette_mask(covered)
    assert sil[1:5, 2:6].sum() == 16 - 4   # the 2x2 core alone has a wholly covered 3x3
    assert not sil[0, 0] and sil[0, 1] and not sil[5, 0]
    shifted = np.roll(covered, 1, axis=1)
    assert peer_gl.coverage_mismatch_off_silhouette(covered, shifted) == 0
    assert peer_gl.coverage_mismatch_off_silhouette(covered, np.zeros_like(covered)) > 0


def test_peer_targets_for_the_readme_block(bench_peer, tmp_path):
    # The README block's target lines come from the run's records: the ratio row by row, the
    # thread speed-up from the 3840x2160 phong rows at 1 and 2 threads; nothing measured: None.
    from readme_block import write_figures_block

    def rec(threads, ours, gl, shading="phong", width=3840, height=2160):
        return dict(scene="sphere_5120", width=width, height=height, threads=threads,
                    shading=shading, ours_ms={"median": ours}, gl_ms={"median": gl},
                    ratio=gl / ours)

    records = [rec(1, 100.0, 250.0), rec(2, 50.0, 130.0), rec(2, 10.0, 15.0, "gouraud")]
    (ratio, ratio_met, ratio_detail), (_, mine_met, mine_detail), \
        (speed, speed_met, speed_detail) = bench_peer.targets(records)
    assert ratio_met is False and ratio_detail == "2/3 rows meet it"
    # The issue's rows: only sphere_5120 at 3840x2160 (2 threads) is here, of the ten.
    assert mine_met is False
    assert mine_detail == ("1 of 2 rows (2 of 10 measured); >= 3 (the next goal) in 0; "
                           "below: sphere_5120 3840x2160 gouraud 1.50")
    assert speed_met is True and speed_detail == "sphere_5120 x2.00 (workers' rows)"
    records[1] = rec(2, 60.0, 130.0)
    assert bench_peer.targets(records)[2][1:] == (False, "sphere_5120 x1.67 (workers' rows)")
    # The 2-thread worker's interleaved measurement, where there is one, decides ours.
    side_by_side = dict(record="speedup", scene="sphere_5120", width=3840, height=2160,
                        shading="phong", threads=2, ours_1_ms={"median": 90.0},
                        ours_n_ms={"median": 45.0})
    assert bench_peer.targets(records, [side_by_side])[2][1:] == (True, "sphere_5120 x2.00")
    row = bench_peer.thread_speedups(records, [side_by_side])[0]
    assert row[1:4] == (90.0, 45.0, 2.0) and row[6] == 250.0 / 130.0 and row[7] is True
    assert [t[1] for t in bench_peer.targets([rec(2, 10.0, 25.0, width=1920, height=1080)])] \
        == [True, False, None]
    # All ten of the issue's rows at >= 2, two of them (3.0 and 3.5) at >= 3.
    ten = [dict(scene=name, width=w, height=h, threads=2, shading=shading,
                ours_ms={"median": 10.0}, gl_ms={"median": gl}, ratio=gl / 10.0)
           for (name, w, h), gls in zip(bench_peer.ISSUE_ROWS,
                                        [(20, 30), (25, 21), (35, 20), (22, 23), (20, 20)])
           for shading, gl in zip(("gouraud", "phong"), gls)]
    assert bench_peer.targets(ten)[1][1:] == (True, "10 of 10 rows; >= 3 (the next goal) in 2")
    assert [t[1] for t in bench_peer.targets([])] == [None, None, None]
    readme = tmp_path / "README.md"
    readme.write_text("# Benchmarks\n")
    ctx = dict(date="2026-01-01T00:00:00+00:00", command="benchmarks/bench_peer.py --quick",
               commit="0123456789abcdef", dirty=False, threads=[1, 2], load_average_before=[0.1],
               machine=dict(cpu="cpu", cores=2, platform="linux", python="3.11", numba="0.6"))
    block = write_figures_block("bench_peer-quick", ctx, bench_peer.targets(records), "| x |",
                                readme=str(readme))
    assert "- **missed**: ours 2-thread / 1-thread speed-up >= 1.8 at 3840x2160 phong" in block
    assert "commit 0123456789" in block and block in readme.read_text()
