"""The kernel presets (gouraud.jit): what they promise about compiling."""
import numba
import numpy as np
import pytest

from gouraud import jit


# Not cached: each test run compiles them afresh, so their signatures show what compiled.
_uncached = jit._preset(cache=False)


@_uncached
def _callee(a, i):
    return a[i] + 1.0


@_uncached
def _caller(a):
    # i is Literal[int](0) at the first call (SSA types each assignment alone), int64 at the
    # second: one specialisation must serve both.
    i = 0
    total = _callee(a, i)
    for k in range(1, a.shape[0]):
        i = k
    return total + _callee(a, i)


def test_a_constant_argument_compiles_no_specialisation_of_its_own():
    a = np.arange(4.0)
    assert _caller(a) == 1.0 + 4.0
    assert [str(t) for sig in _callee.signatures for t in sig] == ["array(float64, 1d, C)",
                                                                   "int64"]


def test_every_preset_gives_the_same_dispatcher_class():
    # (Under NUMBA_DISABLE_JIT the presets give plain functions: nothing to check.)
    kernels = [jit.njit(lambda x: x), jit.njit_parallel(lambda x: x),
               jit.njit_no_nrt(lambda x: x), jit.njit_inline(lambda x: x)]
    if not hasattr(kernels[0], "signatures"):
        pytest.skip("NUMBA_DISABLE_JIT")
    assert {type(k) for k in kernels} == {jit._Kernel}


def test_package_source_stamp_changes_with_any_source_file(tmp_path):
    import os

    (tmp_path / "sub").mkdir()
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "sub" / "b.py").write_text("y = 2\n")
    (tmp_path / "notes.txt").write_text("not source\n")
    before = jit.package_source_stamp(str(tmp_path))
    assert [entry[0] for entry in before] == ["a.py", os.path.join("sub", "b.py")]
    assert jit.package_source_stamp(str(tmp_path)) == before
    (tmp_path / "notes.txt").write_text("still not source\n")
    assert jit.package_source_stamp(str(tmp_path)) == before
    (tmp_path / "sub" / "b.py").write_text("y = 22\n")  # a callee's file only
    assert jit.package_source_stamp(str(tmp_path)) != before


def test_every_kernel_cache_is_keyed_to_the_whole_package():
    # A kernel's machine code holds the kernels it calls, from other files: its cache entry
    # must go stale when any of them changes, not only its own file.
    from gouraud.kernels import pixels, raster, tiles
    from gouraud.highlight import refine

    for kernel in (tiles._tiles, tiles._tiles_colour_planes, raster._fill, refine._refine,
                   pixels.add_light):
        assert kernel._cache._cache_file._source_stamp == jit.SOURCE_STAMP
    names = {entry[0] for entry in jit.SOURCE_STAMP}
    assert {"jit.py", "kernels/pixels.py", "kernels/tiles.py"} <= {
        n.replace("\\", "/") for n in names}


@jit.njit
def _fetch_twice(counters, index):
    return jit.fetch_add(counters, index, 5), jit.fetch_add(counters, index, 1)


@jit.njit_parallel
def _hand_out(workers, n, handed, taken):
    for _ in numba.prange(workers):
        while True:
            item = jit.fetch_add(handed, 0, 1)
            if item >= n:
                break
            taken[item] += 1


def test_fetch_add_returns_the_value_before_and_adds():
    counters = np.array([7, -3, 0], np.int64)
    assert _fetch_twice(counters, 1) == (-3, 2)
    np.testing.assert_array_equal(counters, [7, 3, 0])


@pytest.mark.parametrize("threads", [1, 2])
def test_fetch_add_hands_every_item_out_exactly_once(threads):
    # The tile pass hands its work items out this way (tiles._next_item): none lost, none
    # done twice, whatever the threads' interleaving.
    numba_threads = numba.get_num_threads()
    try:
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        n = 200_000
        handed = np.zeros(1, np.int64)
        taken = np.zeros(n, np.int64)
        _hand_out(numba.get_num_threads(), n, handed, taken)
    finally:
        numba.set_num_threads(numba_threads)
    np.testing.assert_array_equal(taken, np.ones(n, np.int64))
    assert n <= handed[0] <= n + threads  # (each thread's last take overshoots once)


NO_JIT_RENDER = """
import sys
import numpy as np
from gouraud import pipeline
from gouraud.io.scene import load_scene, with_overrides
scene = with_overrides(load_scene(sys.argv[1]), width=24, height=18, shading=sys.argv[2])
np.save(sys.argv[3], pipeline.render(scene).image)
"""


@pytest.mark.parametrize("shading", ["gouraud", "phong"])
def test_a_render_without_the_jit_gives_the_compiled_image(tmp_path, shading):
    # Under NUMBA_DISABLE_JIT the kernels run as Python: the intrinsics they call (the atomic
    # hand-out of the tile pass, the power's bit casts) have Python equivalents there.
    import os
    import subprocess
    import sys

    from tests.conftest import SCENES

    images = {}
    for jit_off in ("1", "0"):
        out = tmp_path / f"image_{jit_off}.npy"
        run = subprocess.run([sys.executable, "-c", NO_JIT_RENDER,
                              os.path.join(SCENES, "lowpoly_sphere.toml"), shading, str(out)],
                             env=dict(os.environ, NUMBA_DISABLE_JIT=jit_off),
                             capture_output=True, text=True, timeout=900)
        assert run.returncode == 0, run.stderr
        images[jit_off] = np.load(out)
    assert images["1"].max() > 0.5  # the sphere and its highlight are in the frame
    np.testing.assert_allclose(images["1"], images["0"], rtol=0, atol=1e-6)


RUNTIME_CHECK = """
import sys
import numpy as np
from numba.core.registry import cpu_target
from numba.core.runtime import nrtdynmod
from numba.core.runtime.nrt import rtsys
from gouraud import jit

folder, compile_allowed = sys.argv[1], sys.argv[2] == "1"
built = []
make = nrtdynmod.create_nrt_module


def create_nrt_module(ctx):
    built.append(1)
    if not compile_allowed:
        raise AssertionError("the runtime was compiled, not loaded from its cache file")
    return make(ctx)


nrtdynmod.create_nrt_module = create_nrt_module
jit.start_runtime(cpu_target.target_context, folder)
assert rtsys._init


@jit._preset(cache=False)
def allocates(n):
    parts = [np.ones(n), np.arange(n) * 2.0]  # allocates, counts references, frees
    return parts[0].sum() + parts[1].sum()


assert allocates(10) == 10.0 + 90.0
print(len(built), jit.runtime_cache_file(cpu_target.target_context, folder))
"""


def _start_runtime(folder, compile_allowed):
    import subprocess
    import sys

    run = subprocess.run([sys.executable, "-c", RUNTIME_CHECK, str(folder),
                          "1" if compile_allowed else "0"],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    built, path = run.stdout.split()
    return int(built), path


@pytest.mark.skipif(not jit._RUNTIME_CACHE, reason="this Numba's runtime is built otherwise")
def test_the_runtime_loads_from_its_cache_file_and_a_bad_file_is_rebuilt(tmp_path):
    import os

    built, path = _start_runtime(tmp_path, compile_allowed=True)
    assert built == 1 and os.path.isfile(path)
    # A second process loads it: compiling is refused there, and kernels still allocate.
    assert _start_runtime(tmp_path, compile_allowed=False)[0] == 0
    good = open(path, "rb").read()
    for bad in (good[: len(good) // 2], b"", good[:-40] + bytes(40)):
        with open(path, "wb") as f:
            f.write(bad)
        assert _start_runtime(tmp_path, compile_allowed=True)[0] == 1  # compiled again
        assert open(path, "rb").read() != bad  # and the file written whole again
        assert _start_runtime(tmp_path, compile_allowed=False)[0] == 0


ENV_CHECK = """
import sys
import numpy as np
from gouraud import pipeline
from gouraud.io.scene import load_scene, with_overrides

scene = with_overrides(load_scene(sys.argv[1]), shading=sys.argv[2], width=64, height=48)
np.save(sys.argv[3], pipeline.render(scene).image)
print("numba.np.arrayobj" in sys.modules)
"""


@pytest.mark.parametrize("shading", ["gouraud", "adaptive"])
def test_cached_kernels_run_without_importing_numbas_array_module(tmp_path, shading):
    # Loading a cached kernel rebuilds the environment of every function in it; that of
    # numpy.empty's implementation named numba.np.arrayobj, imported for nothing (jit's
    # _rebuild_env). The images must not change.
    import os
    import subprocess
    import sys

    from tests.conftest import SCENES

    imported, images = [], []
    for run_index in range(2):  # the first fills the cache if need be, the second loads
        out = tmp_path / f"image_{run_index}.npy"
        run = subprocess.run([sys.executable, "-c", ENV_CHECK,
                              os.path.join(SCENES, "lowpoly_sphere.toml"), shading, str(out)],
                             capture_output=True, text=True, timeout=900)
        assert run.returncode == 0, run.stderr
        imported.append(run.stdout.split()[-1])
        images.append(np.load(out))
    assert imported[1] == "False"
    assert images[1].max() > 0.5
    np.testing.assert_array_equal(images[0], images[1])


@pytest.mark.parametrize("workers", [1, 2, 3, 5])
def test_on_threads_runs_the_kernel_once_per_thread_index(workers):
    seen = np.zeros(8, np.int64)

    @jit._preset(cache=False)
    def mark(thread, seen):
        jit.fetch_add(seen, thread, 1)

    jit.on_threads(mark, workers, seen)
    assert seen.tolist() == [1] * workers + [0] * (8 - workers)


def test_on_threads_workers_share_the_handed_out_items_and_give_the_serial_result():
    # The tile pass's pattern: items taken from an atomic counter until none is left.
    n = 20_000
    out = np.zeros(n)
    taken_by = np.full(n, -1, np.int64)
    handed = np.zeros(1, np.int64)

    @jit._preset(cache=False)
    def work(thread, out, taken_by, handed):
        i = jit.fetch_add(handed, 0, 1)
        while i < out.shape[0]:
            s = 0.0
            for k in range(200):  # enough per item that every thread gets some
                s += np.sqrt(i + k)
            out[i] = s
            taken_by[i] = thread
            i = jit.fetch_add(handed, 0, 1)

    jit.on_threads(work, 2, out, taken_by, handed)
    expected = np.array([sum(np.sqrt(i + k) for k in range(200)) for i in range(0, n, 997)])
    np.testing.assert_allclose(out[::997], expected, rtol=1e-12)
    assert (taken_by >= 0).all()


def test_on_threads_raises_what_a_worker_raises_after_all_have_finished():
    finished = []

    def kernel(thread):
        if thread == 1:
            raise RuntimeError("worker 1")
        finished.append(thread)

    with pytest.raises(RuntimeError, match="worker 1"):
        jit.on_threads(kernel, 3)
    assert sorted(finished) == [0, 2]
