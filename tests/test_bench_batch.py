"""benchmarks/bench_batch.py on a tiny orbit: the structure of what it writes (no timing is
asserted), and the per-mode findings it writes from its figures."""
import json

from click.testing import CliRunner

from tests.test_bench_split import _load


def test_bench_batch_records_scale_runs_and_every_mode(tmp_path):
    bench = _load("bench_batch")
    r = CliRunner().invoke(bench.main, ["--frames", "2", "--repeats", "1", "--size", "64x36",
                                        "--stability-size", "48x27", "--out", str(tmp_path),
                                        "--no-readme"])
    assert r.exit_code == 0, r.output
    data = json.loads((tmp_path / "batch.json").read_text())
    runs = data["scale_runs"]
    assert sorted(runs) == ["1", "2"] and all(len(v) == 1 for v in runs.values())
    assert len(runs["1"][0]["busy_s"]) == 1 and 1 <= len(runs["2"][0]["busy_s"]) <= 2
    for run in runs["1"] + runs["2"]:
        assert run["wall_s"] >= run["elapsed_s"] > 0 and run["wall_s"] >= run["busy_s"][0]
    assert {(row["mesh"], row["mode"]) for row in data["stability"]} == {
        (m, mode) for m in ("teapot", "sphere_lowpoly") for mode in bench.MODES}
    for series in data["stability_series"].values():
        assert all(len(s["rmse"]) == 2 for s in series.values())
        assert series["phong"]["rmse"] == [0.0, 0.0]
    # A run at other than the frames and size does not judge the scale target.
    targets = bench.targets(2, (64, 36), bench.scale_figures(runs),
                            data["in_process_batch_s_per_frame"],
                            data["in_process_direct_s_per_frame"])
    assert targets[0][1] is None and targets[1][1] in (True, False)
    md = (tmp_path / "batch.md").read_text()
    assert "| --workers 2 --threads 1 |" in md and "- sphere_lowpoly: `gouraud` peaks at" in md
    assert (tmp_path / "plots" / "temporal_stability.png").stat().st_size > 0


def test_bench_batch_findings_follow_the_figures():
    bench = _load("bench_batch")

    def row(mode, flicker, rmse_flicker, value=0.9):
        return dict(mesh="m", mode=mode, rmse_mean=0.01, rmse_flicker=rmse_flicker,
                    peak_position_error_px=2.0, peak_position_flicker_px=1.0,
                    peak_value_ratio=value, peak_value_flicker=flicker)

    text = bench.stability_findings([row("gouraud", 0.04, 0.002), row("paper", 0.08, 0.002),
                                     row("adaptive", 0.01, 0.0005, 0.99), row("phong", 0, 0, 1)])
    assert "`paper` peaks at 0.90" in text
    assert "(value flicker 2.0x higher than gouraud's, RMSE flicker about the same as" in text
    assert "(value flicker 4.0x lower than gouraud's, RMSE flicker 4.0x lower than" in text
    assert text.endswith("Steadiest highlight: `adaptive`.")
    text = bench.stability_findings([row("gouraud", 0.01, 0.002), row("paper", 0.08, 0.002),
                                     row("adaptive", 0.02, 0.0005), row("phong", 0, 0, 1)])
    assert text.endswith("Steadiest highlight: `gouraud`.")
