"""Split kernels compiled aside: on a cold cache a child process compiles a split mode's split
kernels into Numba's disk cache while the parent compiles the render kernels (warmup.py)."""
import os
import subprocess
import sys

import numpy as np
import pytest

from gouraud import warmup
from gouraud.modes import MODES, SPLIT_ADAPTIVE, SPLIT_PAPER, split_free


def test_each_split_mode_has_its_split_free_twin():
    assert split_free(MODES["adaptive"]) == "gouraud"
    assert split_free(MODES["paper"]) == "gouraud"
    assert split_free(MODES["phong"]) == "phong"
    assert split_free(MODES["gouraud"]) == "gouraud"
    # hybrid flags its faces with the split's classifier: nothing renders as it does without.
    assert split_free(MODES["hybrid"]) is None


_POPEN = subprocess.Popen


class _Recorder:
    """Records the children's command lines; starts a child that does nothing instead."""

    def __init__(self):
        self.argv = []

    def __call__(self, argv, **kwargs):
        self.argv.append(argv)
        return _POPEN([sys.executable, "-c", "pass"])


@pytest.fixture
def recorder(monkeypatch):
    recorder = _Recorder()
    monkeypatch.setattr(warmup.subprocess, "Popen", recorder)
    return recorder


def test_a_child_per_core_but_one_takes_the_uncached_split_methods(monkeypatch, recorder):
    monkeypatch.setattr(warmup, "_split_kernels_cached", lambda method: False)
    monkeypatch.setattr(warmup, "_cores", lambda: 2)
    modes = [MODES[m] for m in ("gouraud", "paper", "adaptive", "hybrid", "phong")]
    warmup._wait(warmup.split_compiles_aside(modes))
    # One child on two cores, for both methods (hybrid's classifier is adaptive's kernels).
    assert [argv[1:] for argv in recorder.argv] == [
        ["-m", "gouraud.warmup", "--splits", f"{SPLIT_PAPER},{SPLIT_ADAPTIVE}"]]
    recorder.argv.clear()
    monkeypatch.setattr(warmup, "_cores", lambda: 8)
    warmup._wait(warmup.split_compiles_aside(modes))
    assert sorted(argv[-1] for argv in recorder.argv) == [SPLIT_ADAPTIVE, SPLIT_PAPER]


def test_no_child_on_one_core_for_cached_kernels_or_modes_without_a_split(monkeypatch,
                                                                           recorder):
    monkeypatch.setattr(warmup, "_cores", lambda: 1)
    monkeypatch.setattr(warmup, "_split_kernels_cached", lambda method: False)
    assert warmup.split_compiles_aside([MODES["adaptive"]]) == []
    monkeypatch.setattr(warmup, "_cores", lambda: 2)
    assert warmup.split_compiles_aside([MODES["gouraud"], MODES["phong"]]) == []
    monkeypatch.setattr(warmup, "_split_kernels_cached", lambda method: True)
    assert warmup.split_compiles_aside([MODES["adaptive"]]) == []
    assert recorder.argv == []


def test_an_interrupt_meanwhile_ends_the_children_at_once(monkeypatch):
    import time

    from gouraud.io.scene import load_scene

    child = _POPEN([sys.executable, "-c", "import time; time.sleep(120)"])
    monkeypatch.setattr(warmup, "split_compiles_aside", lambda modes: [child])

    def interrupted(scene, cases=None):
        raise KeyboardInterrupt

    monkeypatch.setattr(warmup, "_warm_up_mode", interrupted)
    scene = load_scene(os.path.join(os.path.dirname(__file__), "..", "scenes",
                                    "lowpoly_sphere.toml"))
    start = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        warmup.warm_up(scene, shadings=["adaptive"])
    assert time.monotonic() - start < 30
    assert child.poll() is not None  # ended, not left compiling


def test_the_cache_probe_sees_a_warmed_split():
    from gouraud.highlight import warm_up_splits

    # As the child warms up (compiled or loaded: either way in the disk cache now).
    warm_up_splits(SPLIT_ADAPTIVE, grid=warmup.grid_world(warmup.WARM_UP_GRID))
    assert warmup._split_kernels_cached(SPLIT_ADAPTIVE)


def test_the_cache_probe_wants_every_first_pass_a_mesh_size_may_reach(monkeypatch):
    # A cache filled by small meshes alone holds the one-thread first pass and the loop, not
    # the parallel first pass: a first large mesh would compile it inside its timed split.
    from gouraud.highlight import refine

    cached = {refine._first_serial, refine._refine}
    monkeypatch.setattr(warmup, "_cached_keys",
                        lambda kernel: ["key"] if kernel in cached else [])
    assert not warmup._split_kernels_cached(SPLIT_ADAPTIVE)
    cached.add(refine._first_requests)
    assert warmup._split_kernels_cached(SPLIT_ADAPTIVE)
    monkeypatch.setattr(warmup, "_cached_keys",
                        lambda kernel: None if kernel is refine._first_requests else [])
    assert warmup._split_kernels_cached(SPLIT_ADAPTIVE)  # cannot tell: compile nothing aside


CHECK_LOADED = """
import sys
from numba.core import event
from gouraud.highlight import warm_up_splits
compiled = []
class Listener(event.Listener):
    def on_start(self, e):
        compiled.append(e.data["dispatcher"].py_func.__qualname__)
    def on_end(self, e):
        pass
event.register("numba:compile", Listener())
warm_up_splits(sys.argv[1])
print(sorted(set(compiled)))
"""


def test_the_child_fills_the_cache_a_new_process_loads(tmp_path):
    # The paper's split: the smaller of the two to compile from an empty cache.
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    child = subprocess.run([sys.executable, "-m", "gouraud.warmup", "--splits", SPLIT_PAPER],
                           env=env, capture_output=True, text=True, timeout=900)
    assert child.returncode == 0, child.stderr
    check = subprocess.run([sys.executable, "-c", CHECK_LOADED, SPLIT_PAPER], env=env,
                           capture_output=True, text=True, timeout=900)
    assert check.returncode == 0, check.stderr
    assert check.stdout.strip() == "[]"


def test_the_child_refuses_an_unknown_method():
    child = subprocess.run([sys.executable, "-m", "gouraud.warmup", "--splits", "phong"],
                           capture_output=True, text=True, timeout=300)
    assert child.returncode != 0
    assert "unknown split method 'phong'" in child.stderr


def test_the_cache_probe_sees_an_empty_cache(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "empty"))
    probe = subprocess.run([sys.executable, "-c", "from gouraud import warmup; "
                            "print(warmup._split_kernels_cached('adaptive'), "
                            "warmup._split_kernels_cached('paper'))"],
                           env=env, capture_output=True, text=True, timeout=300)
    assert probe.returncode == 0, probe.stderr
    assert probe.stdout.split() == ["False", "False"]


# ---------------------------------------------------------------------------------------------
# The tile pass compiled aside (a single render of a mode without a split)
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("shading, vertices", [
    ("gouraud", False), ("gouraud", True), ("phong", False), ("phong", True), ("flat", False)])
def test_the_tile_pass_compiled_aside_is_the_one_a_render_calls(shading, vertices):
    # The child's synthetic tile pass must reach the very specialisation a render calls (the
    # same argument types), or the parent finds nothing in the cache and compiles it anyway.
    from dataclasses import replace

    from gouraud import pipeline
    from gouraud.io.scene import load_scene
    from gouraud.kernels import tiles
    from tests.conftest import SCENES

    scene = load_scene(os.path.join(SCENES, "lowpoly_sphere.toml"))
    scene = replace(scene, render=replace(scene.render, shading=shading))
    mesh, (width, height) = warmup.warm_up_cases()[1 if vertices else 2]
    assert warmup.vertex_path(len(mesh.faces), width, height) == vertices
    pipeline.render(replace(scene, width=width, height=height, camera=warmup.FACING),
                    world=mesh)
    kernel = tiles.tile_kernel(MODES[shading].pixel_kernel, vertices)
    before = list(kernel.signatures)
    warmup._compile_tile_pass(shading, vertices)
    assert kernel.signatures == before


def test_one_child_compiles_an_uncached_tile_pass_of_a_single_render(monkeypatch, recorder):
    monkeypatch.setattr(warmup, "_tile_kernel_cached", lambda mode, vertices: False)
    monkeypatch.setattr(warmup, "_cores", lambda: 2)
    from gouraud.io.scene import load_scene
    from tests.conftest import SCENES

    scene = load_scene(os.path.join(SCENES, "lowpoly_sphere.toml"))
    planes = [warmup.warm_up_cases()[2]]
    vertices = [warmup.warm_up_cases()[1]]
    warmup._wait(warmup.tile_pass_aside(scene, planes))
    warmup._wait(warmup.tile_pass_aside(scene, vertices))
    # Gouraud from planes: the lighter tile kernel, so that child also takes the common kernels.
    assert scene.render.shading == "gouraud"
    assert [argv[1:] for argv in recorder.argv] == [
        ["-m", "gouraud.warmup", "--tile-pass", "gouraud", "planes", "common"],
        ["-m", "gouraud.warmup", "--tile-pass", "gouraud", "vertices"]]
    recorder.argv.clear()
    from gouraud.io.scene import with_overrides

    warmup._wait(warmup.tile_pass_aside(with_overrides(scene, shading="phong"), planes))
    assert [argv[1:] for argv in recorder.argv] == [
        ["-m", "gouraud.warmup", "--tile-pass", "phong", "planes"]]
    recorder.argv.clear()
    # None for every case at once (warm_up without a world), a mode with a split, one core,
    # or a cached kernel.

    assert warmup.tile_pass_aside(scene, warmup.warm_up_cases()) == []
    assert warmup.tile_pass_aside(with_overrides(scene, shading="adaptive"), planes) == []
    monkeypatch.setattr(warmup, "_cores", lambda: 1)
    assert warmup.tile_pass_aside(scene, planes) == []
    monkeypatch.setattr(warmup, "_cores", lambda: 2)
    monkeypatch.setattr(warmup, "_tile_kernel_cached", lambda mode, vertices: True)
    assert warmup.tile_pass_aside(scene, planes) == []
    assert recorder.argv == []


CHECK_SHARED_LOADED = """
import sys
from gouraud import api
from gouraud.io.scene import load_scene, with_overrides
scene = with_overrides(load_scene(sys.argv[1]), shading="gouraud", width=64, height=48)
api.warm_up(scene)
"""


def test_a_tile_child_with_common_caches_the_binning_and_encoder_a_render_loads(tmp_path):
    # The child's binning and encode must be the very specialisations a render calls: a
    # process warming up afterwards on the same cache loads them and compiles neither.
    from tests.conftest import SCENES

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    child = subprocess.run([sys.executable, "-m", "gouraud.warmup", "--tile-pass", "gouraud",
                            "planes", "common"], env=env, capture_output=True, text=True,
                           timeout=900)
    assert child.returncode == 0, child.stderr
    run = subprocess.run([sys.executable, "-c", CHECK_SHARED_LOADED,
                          os.path.join(SCENES, "lowpoly_sphere.toml")],
                         env=dict(env, NUMBA_DEBUG_CACHE="1"), capture_output=True, text=True,
                         timeout=900)
    assert run.returncode == 0, run.stderr
    for kernel in ("_bin_walk", "_bin_offsets", "_encode_8bit"):
        lines = [line for line in run.stdout.splitlines() if f"{kernel}-" in line]
        assert any("data loaded" in line for line in lines), (kernel, lines)
        assert not any("data saved" in line for line in lines), (kernel, lines)


def test_the_child_refuses_an_unknown_tile_pass_option():
    child = subprocess.run([sys.executable, "-m", "gouraud.warmup", "--tile-pass", "gouraud",
                            "planes", "everything"], capture_output=True, text=True, timeout=300)
    assert child.returncode != 0 and "unknown mode, path or option" in child.stderr


def _waits_recorded(monkeypatch):
    """(a small scene, a warm-up world, events): warmup._wait appends ("wait", children) to
    events before waiting."""
    from gouraud.io.scene import load_scene, with_overrides
    from tests.conftest import SCENES

    scene = with_overrides(load_scene(os.path.join(SCENES, "lowpoly_sphere.toml")), width=64,
                           height=48)
    events = []
    wait = warmup._wait
    monkeypatch.setattr(warmup, "_wait", lambda children: (
        events.append(("wait", len(children))), wait(children)))
    return scene, warmup.warm_up_cases()[2][0], events


def test_meanwhile_runs_once_before_the_first_wait_for_a_child(monkeypatch, recorder):
    from gouraud.io.scene import with_overrides

    scene, world, events = _waits_recorded(monkeypatch)
    # A tile child (recorded): meanwhile where the tile pass waits for it.
    monkeypatch.setattr(warmup, "_tile_kernel_cached", lambda mode, vertices: False)
    monkeypatch.setattr(warmup, "_cores", lambda: 2)
    warmup.warm_up(scene, world=world, meanwhile=lambda: events.append(("meanwhile",)))
    assert len(recorder.argv) == 1
    assert events.count(("meanwhile",)) == 1
    assert events.index(("meanwhile",)) == events.index(("wait", 1)) - 1
    # No child at all: at the end.
    events.clear()
    monkeypatch.setattr(warmup, "_tile_kernel_cached", lambda mode, vertices: True)
    warmup.warm_up(scene, world=world, meanwhile=lambda: events.append(("meanwhile",)))
    assert events[-1] == ("meanwhile",) and events.count(("meanwhile",)) == 1
    # A split child: before waiting for it.
    events.clear()
    monkeypatch.setattr(warmup, "_split_kernels_cached", lambda method: False)
    adaptive = with_overrides(scene, shading="adaptive")
    warmup.warm_up(adaptive, world=world, meanwhile=lambda: events.append(("meanwhile",)))
    assert events.count(("meanwhile",)) == 1
    assert events.index(("meanwhile",)) < events.index(("wait", 1))


def test_the_parent_compiles_the_first_pass_while_an_adaptive_split_child_runs(monkeypatch,
                                                                              recorder):
    # The child compiles the refinement loop first (compile_refine_kernels); the parent takes
    # the first pass where it would wait, once, and only for an adaptive split child.
    from gouraud.highlight import warmup as split_warmup
    from gouraud.io.scene import with_overrides

    scene, world, events = _waits_recorded(monkeypatch)
    monkeypatch.setattr(split_warmup, "compile_first_pass_kernels",
                        lambda: events.append(("first pass",)))
    monkeypatch.setattr(warmup, "_split_kernels_cached", lambda method: False)
    monkeypatch.setattr(warmup, "_cores", lambda: 2)
    warmup.warm_up(with_overrides(scene, shading="adaptive"), world=world)
    assert recorder.argv[0][-1] == SPLIT_ADAPTIVE
    assert events.count(("first pass",)) == 1
    assert events.index(("first pass",)) < events.index(("wait", 1))
    events.clear()
    warmup.warm_up(with_overrides(scene, shading="paper"), world=world)
    assert recorder.argv[-1][-1] == SPLIT_PAPER
    assert ("first pass",) not in events


def test_the_child_compiles_the_loop_before_the_first_pass(monkeypatch):
    from gouraud.highlight import refine
    from gouraud.highlight import warmup as split_warmup

    order = []
    for name in ("_refine", "_first_serial", "_first_requests"):
        monkeypatch.setattr(refine, name, lambda *args, name=name: order.append(name))
    split_warmup.compile_refine_kernels()
    assert order == ["_refine", "_first_serial", "_first_requests"]


def test_the_next_tile_pass_waits_once_before_its_kernel():
    from gouraud import pipeline
    from gouraud.io.scene import load_scene, with_overrides
    from gouraud.kernels import tiles
    from tests.conftest import SCENES

    scene = with_overrides(load_scene(os.path.join(SCENES, "lowpoly_sphere.toml")), width=32,
                           height=24)
    waits = []
    with tiles.tile_kernels_after(lambda: waits.append(1)):
        pipeline.render(scene)
        pipeline.render(scene)
    pipeline.render(scene)
    assert waits == [1]


def test_a_cold_render_loads_the_tile_pass_the_child_compiled(tmp_path):
    # End to end on an empty cache: the child compiles the tile kernel into the cache and the
    # command loads it from there (Numba's cache log: "data saved" by the child only).
    from tests.conftest import SCENES

    if warmup._cores() < 2:
        pytest.skip("one core: nothing is compiled aside")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"), NUMBA_DEBUG_CACHE="1")
    run = subprocess.run([sys.executable, "-m", "gouraud_cli.main", "render",
                          os.path.join(SCENES, "lowpoly_sphere.toml"), "--shading", "gouraud",
                          "--width", "64", "--height", "48", "-o", str(tmp_path / "a.png")],
                         env=env, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr
    lines = [line for line in run.stdout.splitlines() if "_tiles_colour_planes" in line]
    assert any("data loaded" in line for line in lines), lines
    assert not any("data saved" in line for line in lines), lines


def test_warm_up_cases_for_a_world_match_its_counts_and_both_culled_paths():
    # The warm-up mesh has the world's counts on the same sides of each per-item kernel's
    # chunk (faces, vertices); each pixel path the world may take (its faces', or half of
    # them after culling) is warmed at its size; for the planes of many faces, also with few
    # raster triangles (a mesh mostly out of view).
    from gouraud.kernels.lighting import VERTEX_CHUNK
    from gouraud.kernels.raster import SETUP_CHUNK

    small = warmup.warm_up_cases()[0][0]

    def world(n_faces, n_vertices):
        return small._replace(faces=np.zeros((n_faces, 3), np.int32),
                              positions=np.zeros((n_vertices, 3)))

    def picked(w, width, height):  # [(many faces, many vertices, vertex path, out of view)]
        return [(len(mesh.faces) > SETUP_CHUNK, len(mesh.positions) > VERTEX_CHUNK,
                 warmup.vertex_path(len(mesh.faces), *size),
                 bool(np.abs(mesh.positions).max() > 2.0))
                for mesh, size in warmup.warm_up_cases(w, width, height)]

    assert picked(world(100, 60), 1920, 1080) == [(False, False, False, False)]
    assert picked(world(100, 60), 8, 8) == [(False, False, True, False)]
    assert picked(world(5000, 2600), 1920, 1080) == [(True, False, False, True),
                                                     (True, False, False, False)]
    assert picked(world(3000, 4100), 1920, 1080) == [(False, True, False, False)]
    assert picked(world(10_000, 5_000), 1920, 1080) == [(True, True, False, True),
                                                        (True, True, False, False)]
    # 600,000 faces x 5 pixels exceed 1920 x 1080; half of them do not.
    assert picked(world(600_000, 300_000), 1920, 1080) == [
        (True, True, False, True), (True, True, False, False), (True, True, True, False)]


def test_a_render_starts_the_split_compiles_before_loading_and_ends_them_on_an_error(
        monkeypatch, tmp_path):
    """api.render_warm starts the children before the mesh loads (they compile meanwhile), and
    a load that fails leaves none running."""
    from gouraud import api
    from gouraud.errors import UserError
    from gouraud.io.scene import load_scene

    child = _POPEN([sys.executable, "-c", "import time; time.sleep(120)"])
    started = []
    monkeypatch.setattr(warmup, "split_compiles_aside",
                        lambda modes: started.append([m.name for m in modes]) or [child])

    def failing_load(scene, warnings, meshes=None):
        assert started == [["adaptive"]]  # (already started when the load begins)
        raise UserError("the mesh file is broken")

    monkeypatch.setattr(api, "render", lambda scene, out=None, loaded=None, split_done=None:
                        failing_load(scene, []))
    scene = load_scene(os.path.join(os.path.dirname(__file__), "..", "scenes",
                                    "lowpoly_sphere.toml"))
    with pytest.raises(UserError):
        api.render_warm(api.with_overrides(scene, shading="adaptive"))
    assert child.poll() is not None  # ended, not left compiling


def _grid_like(n_faces, n_vertices):
    """A WorldMesh-shaped stand-in with these counts (only the counts matter to the cases)."""
    from gouraud.types import WorldMesh

    return WorldMesh(np.zeros((n_vertices, 3)), np.zeros((n_vertices, 3)),
                     np.zeros((n_faces, 3), np.int32), np.zeros(n_vertices, np.int32),
                     np.zeros(n_faces, np.int32))


def test_after_a_split_the_twin_warms_up_only_the_paths_the_loaded_mesh_did_not_take(
        monkeypatch):
    """A split mode warms up for the world as loaded; a split that takes its face count past a
    chunk threshold (968 faces split to 6,393: the parallel setup) or onto the other pixel path
    adds those cases, in the twin; a split within the same cases adds none."""
    from gouraud.io.scene import load_scene, with_overrides

    rendered = []
    monkeypatch.setattr(warmup, "_warm_up_mode", lambda scene, cases=None: rendered.append(
        (scene.render.shading, [(len(mesh.faces), size) for mesh, size in cases])))
    scene = with_overrides(load_scene(os.path.join(os.path.dirname(__file__), "..", "scenes",
                                                   "lowpoly_sphere.toml")),
                           shading="adaptive", width=1920, height=1080)
    small = _grid_like(968, 500)
    warmup.warm_up_split_world(scene, small, _grid_like(1_200, 640))
    assert rendered == []
    warmup.warm_up_split_world(scene, small, _grid_like(6_393, 3_300))
    assert len(rendered) == 1 and rendered[0][0] == "gouraud"
    assert all(n_faces > 4096 for n_faces, _ in rendered[0][1])
    rendered.clear()
    big = _grid_like(300_000, 150_000)  # planes at 1920 x 1080; the vertex path at 600,000
    warmup.warm_up_split_world(scene, big, _grid_like(600_000, 300_000))
    assert len(rendered) == 1 and all(size == (8, 8) for _, size in rendered[0][1])


def test_render_warm_warms_up_for_the_split_mesh_after_the_split(monkeypatch):
    """api.render_warm hands the split world to warm_up_split_world (outside the stage
    timings), for a split mode only."""
    from gouraud import api
    from gouraud.io.scene import load_scene

    seen = []
    monkeypatch.setattr(api, "warm_up_split_world", lambda scene, source, split: seen.append(
        (scene.render.shading, len(source.faces), len(split.faces))) or 0.0)
    scene = load_scene(os.path.join(os.path.dirname(__file__), "..", "scenes",
                                    "lowpoly_sphere.toml"))
    result, _ = api.render_warm(api.with_overrides(scene, shading="adaptive", width=64,
                                                   height=48))
    assert len(seen) == 1 and seen[0][0] == "adaptive"
    assert seen[0][2] == result.stats["triangles_out"] > seen[0][1]
    seen.clear()
    api.render_warm(api.with_overrides(scene, shading="gouraud", width=64, height=48))
    assert seen == []


def test_world_paths_tell_worlds_whose_warm_up_differs():
    """Equal for worlds on the same sides of every threshold at the scene's size (one warm-up
    serves both), different past one, None for hybrid (it warms up every path)."""
    from gouraud.io.scene import load_scene, with_overrides

    scene = with_overrides(load_scene(os.path.join(os.path.dirname(__file__), "..", "scenes",
                                                   "lowpoly_sphere.toml")),
                           shading="gouraud", width=1920, height=1080)
    assert warmup.world_paths(scene, _grid_like(900, 500)) == warmup.world_paths(
        scene, _grid_like(1_200, 700))
    assert warmup.world_paths(scene, _grid_like(900, 500)) != warmup.world_paths(
        scene, _grid_like(9_000, 5_000))
    assert warmup.world_paths(with_overrides(scene, shading="hybrid"),
                              _grid_like(900, 500)) is None
