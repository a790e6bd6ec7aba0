"""benchmarks/bench_split.py and bench_crossover.py --quick on tiny images: the structure of
what they write (no timing is asserted), and the generated meshes they measure."""
import importlib.util
import json
import math
import os
import sys

import numba
import numpy as np
import pytest
from click.testing import CliRunner

from tests.conftest import PROJECT

BENCHMARKS = os.path.join(PROJECT, "benchmarks")


def _load(name):
    if BENCHMARKS not in sys.path:
        sys.path.insert(0, BENCHMARKS)   # bench_crossover imports bench_split by name
    spec = importlib.util.spec_from_file_location(name, os.path.join(BENCHMARKS, name + ".py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def split_bench():
    return _load("bench_split")


@pytest.fixture(scope="module")
def crossover_bench():
    return _load("bench_crossover")


@pytest.fixture
def keep_threads():
    before = numba.get_num_threads()
    yield
    numba.set_num_threads(before)


@pytest.fixture(scope="module")
def split_run(split_bench, tmp_path_factory):
    out = tmp_path_factory.mktemp("split")
    before = numba.get_num_threads()
    result = CliRunner().invoke(split_bench.main, ["--quick", "--width", "64", "--height", "48",
                                                   "--repeats", "1", "--out", str(out)])
    numba.set_num_threads(before)
    assert result.exit_code == 0, result.output
    with open(out / "split.json") as fh:
        return out, json.load(fh), (out / "split.md").read_text(), result.output


def test_split_json_context(split_run):
    _, data, _, _ = split_run
    ctx = data["context"]
    assert {"date", "command", "commit", "machine", "threads", "load_average_before",
            "load_average_after", "warm_up_ms"} <= set(ctx)
    assert {"cpu", "cores"} <= set(ctx["machine"]) and ctx["machine"]["cores"] >= 1
    assert "--quick" in ctx["command"]
    assert data["settings"] == dict(width=64, height=48, threads=ctx["threads"], repeats=1)


def test_split_rows(split_bench, split_run):
    _, data, _, _ = split_run
    rows = data["rows"]
    assert [r["mesh"] for r in rows] == ["icosphere_80", "icosphere_320", "icosphere_1280"]
    assert [r["triangles"] for r in rows] == [80, 320, 1280]
    for r in rows:
        assert set(r["work_ms"]) == set(split_bench.MODES)
        assert all(len(v) == 1 for v in r["samples_work_ms"].values())
        assert r["triangles_out"] >= r["triangles"]
        assert math.isclose(r["split_ns_per_triangle"], r["split_ms"] * 1e6 / r["triangles"])
        assert math.isclose(r["adaptive_over_gouraud"],
                            r["work_ms"]["adaptive"] / r["work_ms"]["gouraud"])
        # Small meshes: only the absolute split target applies, judged on the row's numbers.
        assert r["targets"] == dict(split_small=r["split_ms"] <= split_bench.SMALL_SPLIT_MS,
                                    split_large=None,
                                    ratio=r["adaptive_over_gouraud"]
                                    <= split_bench.ADAPTIVE_OVER_GOURAUD)
    assert data["overall"]["split_large"] == "NOT MEASURED"


def test_split_markdown(split_run):
    _, data, md, output = split_run
    lines = [line for line in md.splitlines() if line.startswith("| icosphere_")]
    assert len(lines) == 6   # the targets' table, then the split's phases
    for line, row in zip(lines, data["rows"]):
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[0] == row["mesh"] and cells[1] == f"{row['triangles']:,}"
        assert cells[7].split()[0] == ("PASS" if row["targets"]["split_small"] else "FAIL")
        assert cells[8].split()[0] == ("PASS" if row["targets"]["ratio"] else "FAIL")
    for line, row in zip(lines[3:], data["rows"]):
        cells = [c.strip() for c in line.strip("|").split("|")]
        phases = row["split_phases_ms"]
        assert cells[0] == row["mesh"] and len(cells) == 3 + len(phases) + 1
        assert [float(c) for c in cells[3:-1]] == [round(v, 2) for v in phases.values()]
        # Each phase is a part of its run's split stage.
        assert all(0.0 <= v <= max(row["samples_split_ms"]) for v in phases.values())
    assert md in output   # the table is printed too


def test_split_unknown_mesh(split_bench, tmp_path, keep_threads):
    result = CliRunner().invoke(split_bench.main, ["--quick", "--mesh", "no_such_mesh",
                                                   "--out", str(tmp_path)])
    assert result.exit_code == 2 and "no_such_mesh" in result.output
    assert not (tmp_path / "split.json").exists()


CROSS_ARGS = ["--quick", "--resolutions", "64x48", "--lights", "1,2", "--repeats", "1"]


@pytest.fixture(scope="module")
def crossover_run(crossover_bench, tmp_path_factory):
    out = tmp_path_factory.mktemp("crossover")
    before = numba.get_num_threads()
    result = CliRunner().invoke(crossover_bench.main, CROSS_ARGS + ["--out", str(out)])
    numba.set_num_threads(before)
    assert result.exit_code == 0, result.output
    return out, crossover_bench.read_jsonl(str(out / "crossover.jsonl"))


def test_crossover_records(crossover_bench, crossover_run):
    out, (headers, records) = crossover_run
    assert len(headers) == 1 and {"date", "commit", "machine", "command"} <= set(headers[0])
    keys = sorted(r["key"] for r in records)
    assert keys == sorted(crossover_bench.config_key(m, n, 64, 48)
                          for m in crossover_bench.QUICK_MESHES for n in (1, 2))
    for r in records:
        assert set(r["methods"]) == {"gouraud", "adaptive", "phong"}
        phong = r["methods"]["phong"]
        # Phong against itself: every error is exactly 0, over a non-empty mask.
        assert phong["errors"]["rmse"] == 0.0 and phong["errors"]["max_abs"] == 0.0
        assert phong["errors"]["covered_pixels"] > 0
        for m in r["methods"].values():
            e = m["errors"]
            assert e["max_abs_interior"] <= e["max_abs"]
            assert e["rmse"] <= e["max_abs"]
            assert math.isclose(m["phong_over"], phong["work_ms"] / m["work_ms"])


def test_crossover_adaptive_beats_gouraud_on_the_low_poly_sphere(crossover_run):
    _, (_, records) = crossover_run
    r = next(r for r in records if r["mesh"] == "icosphere_320" and r["lights"] == 1)
    g, a = r["methods"]["gouraud"]["errors"], r["methods"]["adaptive"]["errors"]
    assert a["rmse"] < g["rmse"] and a["max_abs_interior"] < g["max_abs_interior"]


def test_crossover_outputs(crossover_run):
    out, (_, records) = crossover_run
    for name in ("crossover_heatmap.png", "crossover_pareto.png"):
        assert (out / name).stat().st_size > 1000, name
    md = (out / "crossover.md").read_text()
    assert sum(line.startswith(("| icosphere_", "| torus_")) for line in md.splitlines()) \
        == len(records)
    with open(out / "crossover.json") as fh:
        assert len(json.load(fh)["records"]) == len(records)


def test_crossover_resume_skips_what_is_done(crossover_bench, crossover_run, keep_threads):
    out, (_, records) = crossover_run
    result = CliRunner().invoke(crossover_bench.main,
                                CROSS_ARGS + ["--out", str(out), "--resume"])
    assert result.exit_code == 0, result.output
    headers, again = crossover_bench.read_jsonl(str(out / "crossover.jsonl"))
    assert len(headers) == 2 and again == records
    # Other settings cannot extend the same file.
    result = CliRunner().invoke(crossover_bench.main,
                                CROSS_ARGS[:-1] + ["2", "--out", str(out), "--resume"])
    assert result.exit_code != 0 and "--resume" in result.output


def test_light_directions(crossover_bench):
    key = crossover_bench.KEY_DIRECTION
    for n in (1, 2, 4, 8):
        d = np.array(crossover_bench.light_directions(n))
        assert d.shape == (n, 3)
        assert np.allclose(np.linalg.norm(d, axis=1), 1.0) and np.allclose(d[0], key)
        assert (d[:, 2] < 0).all()   # all travel away from the camera on +Z: front lit
        angles = np.degrees(np.arccos(np.clip(d[1:] @ key, -1, 1)))
        assert np.allclose(angles, crossover_bench.CONE_DEG)


@pytest.mark.parametrize("levels", [0, 1, 3])
def test_icosphere_closed_and_outward(levels):
    sys.path.insert(0, PROJECT)
    from scenes.generate_meshes import icosphere

    v, n, f = icosphere(levels)
    assert f.shape == (20 * 4 ** levels, 3) and np.allclose(np.linalg.norm(v, axis=1), 1.0)
    assert np.array_equal(v, n)
    edges = np.sort(np.stack([f, np.roll(f, -1, axis=1)], axis=2).reshape(-1, 2), axis=1)
    _, uses = np.unique(edges, axis=0, return_counts=True)
    assert (uses == 2).all()                                  # closed, manifold
    assert len(v) - len(uses) + len(f) == 2                   # a sphere (Euler)
    cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    assert (np.einsum("ij,ij->i", cross, v[f].mean(axis=1)) > 0).all()   # counter-clockwise


def test_crossover_error_masks(crossover_bench):
    image = np.zeros((7, 7, 3), np.float32)
    image[1:6, 1:6] = 0.25                     # a covered 5 x 5 block on black
    reference = image.copy()
    reference[1, 1, 0] = 0.75                  # a silhouette pixel off by 0.5
    reference[3, 3, 2] = 0.5                   # an inner pixel off by 0.25
    covered = crossover_bench.covered(image)
    assert covered.sum() == 25
    inner = crossover_bench.interior(covered)
    assert inner.sum() == 9 and inner[2:5, 2:5].all()
    e = crossover_bench.errors(image, reference)
    assert e["covered_pixels"] == 25
    assert e["max_abs"] == 0.5 and e["max_abs_interior"] == 0.25
    assert math.isclose(e["rmse"], math.sqrt((0.5 ** 2 + 0.25 ** 2) / 75))
    assert math.isnan(crossover_bench.max_abs(image, reference, np.zeros((7, 7), bool)))


def test_crossover_summary_counts_wins_per_mesh(crossover_bench, crossover_run):
    # The README's summary lines: one row per mesh, wins counted from the records themselves.
    _, (_, records) = crossover_run
    text = crossover_bench.summary(records)
    for mesh in crossover_bench.QUICK_MESHES:
        rows = [r for r in records if r["mesh"] == mesh]
        wins = sum(r["methods"]["adaptive"]["phong_over"] > 1 for r in rows)
        assert f"| {mesh} | {rows[0]['triangles']:,} | {wins} of {len(rows)} |" in text
    total = sum(r["methods"]["adaptive"]["phong_over"] > 1 for r in records)
    assert f"faster than phong in {total} of {len(records)} configurations" in text


@pytest.mark.parametrize("folder", ["absent", "empty"])
def test_split_without_shared_meshes_measures_their_stand_ins(split_bench, tmp_path, monkeypatch,
                                                              folder):
    # A lone clone (no folder) or an empty GOURAUD_TEST_MESHES folder: the shared-mesh rows
    # are the generated stand-ins, marked as such, not nothing.
    from tests.mesh_generators import STAND_IN_FOR

    path = tmp_path / "meshes"
    if folder == "empty":
        path.mkdir()
    monkeypatch.setenv("GOURAUD_TEST_MESHES", str(path))
    chosen = split_bench.select_meshes(str(tmp_path), False, ())
    stand_ins = {n for n, _, origin in chosen if origin == "stand-in"}
    assert stand_ins == set(STAND_IN_FOR.values())
    assert all(os.path.isfile(p) for _, p, _ in chosen)


def test_command_line_names_the_options_given(split_bench):
    # The figures blocks quote the command: --no-x of an --x/--no-x pair must show.
    import click

    seen = []

    @click.command()
    @click.option("--stages/--no-stages", default=True)
    @click.option("--quick", is_flag=True)
    @click.option("--size", default=3)
    def probe(stages, quick, size):
        seen.append(split_bench.command_line(os.path.join(BENCHMARKS, "probe.py")))

    assert CliRunner().invoke(probe, ["--no-stages", "--size", "4"]).exit_code == 0
    assert CliRunner().invoke(probe, ["--stages", "--quick"]).exit_code == 0
    assert seen == [["benchmarks/probe.py", "--no-stages", "--size", "4"],
                    ["benchmarks/probe.py", "--stages", "--quick"]]
