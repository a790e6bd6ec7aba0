"""benchmarks/bench_frame.py on tiny frames: the structure of what it writes (no timing is
asserted) and its figures block."""
import json

import numba
from click.testing import CliRunner

from tests.test_bench_split import _load


def test_bench_frame_records_every_configuration(tmp_path):
    bench = _load("bench_frame")
    before = numba.get_num_threads()
    result = CliRunner().invoke(bench.main, ["--size", "70x40", "--size", "33x65", "--threads",
                                             "1", "--threads", "2", "--repeats", "2",
                                             "--fresh-repeats", "1", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert numba.get_num_threads() == before
    data = json.loads((tmp_path / "frame.json").read_text())
    threads = sorted({min(t, numba.config.NUMBA_NUM_THREADS) for t in (1, 2)})
    keys = {(r["width"], r["height"], r["threads"], r["frame"]) for r in data["renders"]}
    assert keys == {(w, h, t, f[0]) for w, h in ((70, 40), (33, 65)) for t in threads
                    for f in bench.FRAMES}
    for r in data["renders"]:
        assert set(r["stage_ms"]) == set(bench.WORK)
        assert r["work_ms"]["median"] > 0 and r["covered"] >= 0
    assert [(f["width"], f["height"]) for f in data["floors"]] == [(70, 40), (33, 65)]
    assert data["context"]["commit"] is None or len(data["context"]["commit"]) == 40
    # Sizes other than the targets' are reported as not measured, never as met or missed.
    assert all(met is None for _, met, _ in bench.targets(data))
    # The first frame of a fresh process: each size into a new frame with huge-page advice on
    # and off, and into the command's touched frame.
    assert sorted((r["width"], r["height"], r["kind"], r["runs"]) for r in data["fresh"]) == [
        (w, h, kind, 1) for w, h in ((33, 65), (70, 40)) for kind in ("4k", "huge", "touched")]
    assert all(r["work_ms"]["median"] > 0 for r in data["fresh"])
    assert all(r["waited_ms"]["median"] >= 0 for r in data["fresh"])
    md = (tmp_path / "frame.md").read_text()
    assert "| 70x40 | 1 | reused |" in md and "np.empty + fill" in md
    assert "| 70x40 | 2 | new, 4 KiB pages |" in md
    assert "| 70x40 | 2 | touched while the kernels load (as `gouraud render`) |" in md


def test_bench_frame_rejects_a_bad_size(tmp_path):
    bench = _load("bench_frame")
    result = CliRunner().invoke(bench.main, ["--size", "70by40", "--out", str(tmp_path)])
    assert result.exit_code == 2 and "'70by40' is not WIDTHxHEIGHT" in result.output
