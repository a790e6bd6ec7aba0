"""benchmarks/bench_shading.py --tiny, in-process: records complete and sane, outputs written."""
import importlib.util
import json
import os

import numba
import pytest
from click.testing import CliRunner

from tests.conftest import PROJECT

RUN_KEYS = {"record", "case", "sweep", "method", "shading", "params", "mesh", "mesh_origin",
            "triangles_in", "triangles_rendered", "triangles_rasterized", "width", "height",
            "pixels", "threads", "shininess", "repeats", "timings_ms", "preprocess_ms",
            "speedup_vs_phong", "errors", "split_stats"}
ERROR_KEYS = {"rmse", "psnr", "psnr_srgb", "max_abs", "highlight_rmse", "peak_recovery", "flip",
              "highlight_pixels", "highlight_level"}
SPREAD_KEYS = {"median", "q1", "q3", "min", "max"}
HEADER_KEYS = {"record", "date", "command", "config", "repeats", "flip_max_pixels",
               "threading_layer", "omp_wait_policy",
               "highlight_level", "hybrid_available", "compile_ms", "machine",
               "load_average_before", "load_average_after", "notes"}
MACHINE_KEYS = {"platform", "cpu_count", "python", "numba", "numpy"}


def load_bench():
    path = os.path.join(PROJECT, "benchmarks", "bench_shading.py")
    spec = importlib.util.spec_from_file_location("bench_shading", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def bench():
    return load_bench()


@pytest.fixture(scope="module")
def tiny_run(bench, tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    threads_before = numba.get_num_threads()
    readme = out / "README.md"
    readme.write_text("# Benchmarks\n\nHand-written text stays.\n")
    bench.run_benchmark(bench.config_tiny(), str(out), argv=["bench_shading.py", "--tiny"],
                        progress=False, readme=str(readme))
    with open(out / "results.jsonl") as fh:
        lines = [json.loads(line) for line in fh]
    return out, lines[0], lines[1:], threads_before


def test_outputs_written(tiny_run):
    out, _, _, _ = tiny_run
    assert (out / "results.md").read_text().count("\n| ") > 10
    for name in ("error_vs_time_rmse.png", "error_vs_time_highlight_rmse.png",
                 "time_vs_triangles.png", "time_vs_pixels.png", "speedup_vs_phong.png"):
        assert (out / "plots" / name).stat().st_size > 1000, name


def test_header(tiny_run):
    _, head, _, _ = tiny_run
    assert set(head) == HEADER_KEYS and head["record"] == "header"
    assert MACHINE_KEYS <= set(head["machine"])
    assert head["config"] == "tiny" and "--tiny" in head["command"]
    assert all(ms > 0 for ms in head["compile_ms"].values())


def test_records_complete(bench, tiny_run):
    _, _, records, _ = tiny_run
    config = bench.config_tiny()
    assert len(records) == sum(len(c.methods) for c in config["cases"])
    for r in records:
        assert set(r) == RUN_KEYS, r["method"]
        assert set(r["errors"]) == ERROR_KEYS
        assert set(r["timings_ms"]) == set(bench.STAGES)
        for stage, spread in r["timings_ms"].items():
            assert set(spread) == SPREAD_KEYS
            assert (spread["min"] <= spread["q1"] <= spread["median"] <= spread["q3"]
                    <= spread["max"]), stage
        assert r["timings_ms"]["total"]["min"] > 0 and r["timings_ms"]["raster"]["min"] > 0
        assert r["repeats"] == 2 and r["pixels"] == r["width"] * r["height"]
    assert {r["threads"] for r in records if r["sweep"] == "threads"} == {1}
    assert {r["sweep"] for r in records} == {"meshes", "threads", "resolution", "triangles"}


def test_phong_exactly_zero_others_finite(tiny_run):
    _, _, records, _ = tiny_run
    for r in records:
        e = r["errors"]
        if r["method"] == "phong":
            assert (e["rmse"], e["max_abs"], e["flip"]) == (0.0, 0.0, 0.0)
            assert e["psnr"] is None            # infinite PSNR is written as null
            assert e["highlight_rmse"] == 0.0 and e["peak_recovery"] == 1.0
            assert r["speedup_vs_phong"] == 1.0
        else:
            for key in ("rmse", "psnr", "max_abs", "flip", "highlight_rmse", "peak_recovery"):
                assert e[key] is not None, (r["case"], r["method"], key)
            assert e["rmse"] > 0 and r["speedup_vs_phong"] > 0
        # The shipped sphere scene always shows its highlight, so the mask is never empty.
        assert e["highlight_pixels"] > 0


def test_uniform_matches_adaptive_budget(tiny_run):
    _, _, records, _ = tiny_run
    by_case = {}
    for r in records:
        by_case.setdefault(r["case"], {})[r["method"]] = r
    checked = 0
    for case in by_case.values():
        if "uniform" in case:
            u, a = case["uniform"], case["adaptive"]
            assert u["params"]["target_triangles"] == a["triangles_rendered"]
            k = u["params"]["subdivision_levels"]
            assert u["triangles_rendered"] == u["triangles_in"] * 4 ** k
            assert u["preprocess_ms"] >= 0 and u["shading"] == "gouraud"
            checked += 1
    assert checked >= 3


def test_threads_restored(tiny_run):
    *_, threads_before = tiny_run
    assert numba.get_num_threads() == threads_before


def test_pareto_front(bench):
    # (time, error): 1 is dominated by 0 (slower and worse), 3's error is unknown.
    points = [(1.0, 0.5), (2.0, 0.6), (3.0, 0.1), (0.5, None), (4.0, 0.1)]
    assert bench.pareto_front(points) == [0, 2]
    # Phong at time 2.5 with error 0 beats every point as slow or slower: 2 leaves the front.
    assert bench.pareto_front(points, reference=(2.5, 0.0)) == [0]
    assert bench.pareto_front(points, reference=(0.1, 0.0)) == []


def test_readme_block_written_by_the_run(tiny_run):
    out, head, _, _ = tiny_run
    text = (out / "README.md").read_text()
    assert text.startswith("# Benchmarks\n\nHand-written text stays.\n")
    assert text.count("<!-- figures:bench_shading-tiny begin") == 1
    assert text.count("<!-- figures:bench_shading-tiny end -->") == 1
    block = text.split("<!-- figures:bench_shading-tiny begin", 1)[1]
    assert "commit " in block and "cores" in block and "took " in block
    verdict_lines = [line for line in block.splitlines() if line.startswith("- **")]
    assert len(verdict_lines) == 3
    assert all(line.split("**")[1] in ("met", "missed", "not measured") for line in verdict_lines)


def test_readme_block_replaced_not_repeated(tmp_path):
    import sys

    sys.path.insert(0, os.path.join(PROJECT, "benchmarks"))
    from readme_block import write_figures_block

    readme = tmp_path / "README.md"
    readme.write_text("intro\n")
    ctx = dict(date="D", command="c", commit="0123456789abcdef", dirty=False, threads=2,
               machine=dict(cpu="cpu", cores=2, platform="p", python="3", numba="n"),
               load_average_before=[0.1, 0.2, 0.3])
    write_figures_block("x", ctx, [("target one", True, "2/2"), ("target two", False, None),
                                   ("target three", None, "nothing measured")], "old body",
                        readme=str(readme))
    readme.write_text(readme.read_text() + "after\n")
    write_figures_block("x", dict(ctx, date="E"), [("target one", False, "1/2")], "new body",
                        readme=str(readme))
    text = readme.read_text()
    assert text.startswith("intro\n") and text.endswith("after\n")
    assert "old body" not in text and "new body" in text and "Run E" in text and "Run D" not in text
    assert "- **missed**: target one (1/2)" in text
    assert text.count("figures:x begin") == 1


def _records_with_many_cases(records, n):
    """The tiny run's meshes-sweep records copied under n case names (a full run's width)."""
    base = [r for r in records if r["sweep"] == "meshes"]
    first_case = base[0]["case"]
    template = [r for r in base if r["case"] == first_case]
    return [dict(r, case=f"{first_case}-copy{i:02d}-with-a-long-name") for i in range(n)
            for r in template]


@pytest.mark.parametrize("n_cases", [None, 30])
def test_plots_readable(bench, tiny_run, n_cases):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    _, _, records, _ = tiny_run
    if n_cases:
        records = _records_with_many_cases(records, n_cases)
    figures = [bench.plot_error_vs_time(records, "rmse", "RMSE"), bench.plot_speedup(records)]
    if not n_cases:
        figures += [bench.plot_scaling(records, "triangles", "triangles_in", "triangles"),
                    bench.plot_scaling(records, "resolution", "pixels", "pixels")]
    for fig in figures:
        assert fig is not None
        w, h = fig.get_size_inches() * 110   # _save's dpi
        assert w <= 2200 and w / h <= 3.0, (w, h)
        titles = [t.get_text() for t in fig.findobj(matplotlib.text.Text)
                  if t.get_text() and t.get_fontsize() >= 10]
        assert titles, "no title"
        assert min(t.get_fontsize() for t in fig.findobj(matplotlib.text.Text)
                   if t.get_text().strip()) >= 7.5
        assert bench.text_overlaps(fig) == []
        assert bench.texts_outside(fig) == []
        plt.close(fig)


def test_slope_fit(bench):
    assert bench.fit_slope([10, 100, 1000], [3, 30, 300]) == pytest.approx(1.0)
    assert bench.fit_slope([10, 10], [1, 2]) is None


def test_cli_rejects_full_with_tiny(bench):
    result = CliRunner().invoke(bench.main, ["--full", "--tiny"])
    assert result.exit_code == 2 and "exclude" in result.output


@pytest.mark.parametrize("folder", ["absent", "empty"])
def test_without_shared_meshes_every_mesh_case_has_a_stand_in(monkeypatch, tmp_path, folder):
    # A lone clone (or an empty folder): the quick and full configurations still hold a case for
    # every shared mesh's role, on a generated stand-in that loads, and target 1 counts those.
    from gouraud.io.mesh_file import load_mesh
    from tests.mesh_generators import STAND_IN_FOR

    if folder == "empty":
        (tmp_path / "meshes").mkdir()
    monkeypatch.setenv("GOURAUD_TEST_MESHES", str(tmp_path / "meshes"))
    bench = load_bench()
    for config in (bench.config_quick(), bench.config_full()):
        meshes = {c.mesh: c.source for c in config["cases"] if c.sweep == "meshes"}
        assert set(STAND_IN_FOR.values()) <= set(meshes)
    for name in STAND_IN_FOR.values():
        case = [c for c in bench.config_quick()["cases"] if c.mesh == name][0]
        assert bench._mesh_origin(case) == "stand-in"
        mesh, _ = load_mesh(case.source)
        assert len(mesh.faces) >= 12


def test_batch_benchmark_targets():
    # bench_batch's README lines: the scale target from the two worker counts' median walls
    # (judged only at the 48 frames of 1920x1080), the per-frame target from the
    # in-process medians.
    spec = importlib.util.spec_from_file_location(
        "bench_batch", os.path.join(PROJECT, "benchmarks", "bench_batch.py"))
    bench_batch = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench_batch)

    def runs(walls_1, walls_2):
        return {w: [dict(wall_s=x, elapsed_s=x - 0.5, busy_s=[x - 1.0] * w) for x in walls]
                for w, walls in ((1, walls_1), (2, walls_2))}

    fig = bench_batch.scale_figures(runs([10.0, 12.0], [5.0, 6.0]))
    (_, scale_met, scale), (_, frame_met, frame) = bench_batch.targets(
        48, (1920, 1080), fig, [1.1, 1.3], [1.0, 1.0])
    assert (scale_met, frame_met, frame) == (True, False, "1.200x")
    assert scale.startswith("2.00x; the batch alone (without the command's start-up) 2.10x")
    fig = bench_batch.scale_figures(runs([10.0], [6.0]))
    (_, scale_met, _), (_, frame_met, _) = bench_batch.targets(48, (1920, 1080), fig, [1.1],
                                                               [1.0])
    assert scale_met is False and frame_met is True
    (_, scale_met, _), _ = bench_batch.targets(8, (1920, 1080), fig, [1.1], [1.0])
    assert scale_met is None  # another workload: not the target


def test_memory_benchmark_targets():
    # bench_memory's README lines: every shading of a target size within its limit; a failed
    # render misses it; a size not run is not measured.
    spec = importlib.util.spec_from_file_location(
        "bench_memory", os.path.join(PROJECT, "benchmarks", "bench_memory.py"))
    bench_memory = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench_memory)

    def row(n, shading, mb, code=0):
        return dict(requested=n, normals=False, shading=shading, max_rss_mb=mb, code=code)

    (_, one_met, one), (_, ten_met, ten) = bench_memory.targets(
        [row(1_000_000, "gouraud", 450), row(1_000_000, "phong", 2100),
         row(10_000_000, "gouraud", 1500)])
    assert (one_met, one) == (False, "gouraud 450 MB, phong 2100 MB")
    assert (ten_met, ten) == (True, "gouraud 1500 MB")
    (_, one_met, _), (_, ten_met, ten) = bench_memory.targets(
        [row(1_000_000, "gouraud", 450), row(10_000_000, "gouraud", 0, code=1)])
    assert one_met is True and ten_met is False and ten == "gouraud failed"
    assert [t[1] for t in bench_memory.targets([])] == [None, None]


def test_log_axis_labels_are_written_one_way():
    # Over three decades the major labels are plain numbers, and 1e6 must not appear as
    # "1e+06" beside a plain "100000" (the first-hour issue's plot review).
    pytest.importorskip("matplotlib")
    import matplotlib
    matplotlib.use("Agg")
    import sys

    import matplotlib.pyplot as plt

    sys.path.insert(0, os.path.join(PROJECT, "benchmarks"))
    from plot_common import tidy_log_axes

    fig, ax = plt.subplots()
    ax.plot([2e4, 3e6], [1.0, 2.0])
    ax.set_xscale("log")
    tidy_log_axes(ax)
    fig.canvas.draw()
    lo, hi = ax.get_xlim()
    labels = [t.get_text() for t in ax.get_xticklabels() if lo <= t.get_position()[0] <= hi]
    plt.close(fig)
    assert "100,000" in labels and "1,000,000" in labels
    assert not any("e+" in text for text in labels), labels
