#!/usr/bin/env python
"""`gouraud batch` at scale, and what an orbit shows about each mode's temporal stability.

    python benchmarks/bench_batch.py [--frames 48] [--repeats 2] [--stability-size 480x270]

1. Scale (issue 16 target: >= 1.8x): a --frames orbit of the teapot at 1920x1080 (gouraud) by
   the `gouraud batch` command with `--workers 2 --threads 1` against `--workers 1 --threads
   1`, runs interleaved, wall-clock from spawn to exit (worker start-up included), median of
   --repeats. Each run re-renders (--force).
2. No per-frame start-up (target: within 15%): in this process, run_batch (local, warm) per
   frame against render + write_image alone for the same cameras, interleaved, median of
   --repeats runs of all frames.
3. Temporal stability: per mode (gouraud, paper, adaptive, phong) over a 48-frame orbit of the
   teapot and of the low-poly sphere: each frame's RMSE against phong (linear), the flicker (mean
   |frame-to-frame change| of that error), and the highlight peak (brightest luminance; position
   = centroid of the pixels within 5% of it) against phong's: position error in pixels and value
   ratio, with their flicker; a plot over the orbit.

The teapot is GOURAUD_TEST_MESHES' teapot.obj, else its generated stand-in (tests/).
Writes benchmarks/results/batch.json, batch.md and plots/temporal_stability.png.
"""
import datetime
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time

import click
import numpy as np

PROJECT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if PROJECT not in sys.path:
    sys.path.insert(0, PROJECT)
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from tests.mesh_generators import mesh_or_stand_in  # noqa: E402

OUT = os.path.join(PROJECT, "benchmarks", "results")
TARGET_SCALE = 1.8            # --workers 2 over --workers 1 (issue 16)
TARGET_BATCH_OVER_ALONE = 1.15  # run_batch per frame / render + write_image alone
MODES = ("gouraud", "paper", "adaptive", "phong")
SPHERE = os.path.join(PROJECT, "scenes", "meshes", "sphere_lowpoly.obj")


def context():
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=PROJECT,
                            capture_output=True, text=True).stdout.strip()
    cpu = "unknown CPU"
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next(l.split(":", 1)[1].strip() for l in fh if l.startswith("model name"))
    except (OSError, StopIteration):
        pass
    import numba

    return dict(date=datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
                commit=commit, cpu=cpu, cpu_count=os.cpu_count(), platform=platform.platform(),
                python=platform.python_version(), numba=numba.__version__,
                load_average_before=list(os.getloadavg()))


def gouraud_command():
    return [sys.executable, "-m", "gouraud_cli.main"]


def scale(teapot, frames, repeats, folder):
    """{workers: [wall s]} of the batch command, runs interleaved."""
    walls = {1: [], 2: []}
    for _ in range(repeats):
        for workers in (1, 2):
            cmd = gouraud_command() + [
                "batch", teapot, "-o", os.path.join(folder, f"w{workers}", "{frame:03d}.png"),
                "--orbit", str(frames), "--width", "1920", "--height", "1080", "--workers",
                str(workers), "--threads", "1", "--force"]
            t = time.perf_counter()
            proc = subprocess.run(cmd, capture_output=True, text=True)
            walls[workers].append(time.perf_counter() - t)
            if proc.returncode != 0:
                raise SystemExit(f"batch failed: {proc.stderr}")
    with open(os.path.join(folder, "w2", "batch.json")) as fh:
        last = json.load(fh)
    busy = {}
    for job in last["jobs"]:
        busy[job["worker"]] = busy.get(job["worker"], 0.0) + job["timings_ms"]["total"] / 1e3
    return walls, busy


def in_process(teapot, frames, repeats, folder):
    """(batch s per frame [runs], render + write s per frame [runs]) in this process."""
    import dataclasses

    from gouraud.api import load_input, warm_up, with_overrides
    from gouraud.batch import orbit_camera, run_batch
    from gouraud.io.image import write_image
    from gouraud.pipeline import render
    from gouraud.world import frame_camera, load_world

    template = os.path.join(folder, "inproc", "{frame:03d}.png")
    scene = with_overrides(load_input(teapot), width=1920, height=1080)
    world = load_world(scene, [])
    base = frame_camera(scene, world)
    warm_up(scene)
    run_batch([teapot], template, (), frames, dict(width=1920, height=1080), force=True)
    batch_runs, direct_runs = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        for frame in range(frames):
            view = dataclasses.replace(scene, camera=orbit_camera(base, frame, frames))
            write_image(os.path.join(folder, "direct.png"), render(view, world=world).image)
        direct_runs.append((time.perf_counter() - t) / frames)
        t = time.perf_counter()
        run_batch([teapot], template, (), frames, dict(width=1920, height=1080), force=True)
        batch_runs.append((time.perf_counter() - t) / frames)
    return batch_runs, direct_runs


def peak(image):
    """(value, (x, y)): the brightest luminance and the centroid of pixels within 5% of it."""
    lum = image @ np.array([0.2126, 0.7152, 0.0722], np.float32)
    top = float(lum.max())
    if top <= 0.0:
        return 0.0, (np.nan, np.nan)
    ys, xs = np.nonzero(lum >= 0.95 * top)
    return top, (float(xs.mean()), float(ys.mean()))


def stability(meshes, frames, width, height):
    """{mesh: {mode: per-frame series}} and a summary row per (mesh, mode)."""
    from gouraud.batch.jobs import build_jobs, expand_inputs
    from gouraud.batch.worker import render_frame

    series, rows = {}, []
    for name, path in meshes:
        specs = expand_inputs([path], MODES, frames, (("width", width), ("height", height)))
        jobs, failed = build_jobs(specs, os.path.join(tempfile.gettempdir(),
                                                      "{stem}_{shading}_{frame}.png"))
        assert not failed, failed
        images = {m: [None] * frames for m in MODES}
        for job in jobs:
            images[job.scene.render.shading][job.frame] = render_frame(job)[0].image.copy()
        series[name] = {}
        for mode in MODES:
            rmse, pos_err, ratio = [], [], []
            for frame in range(frames):
                ref, img = images["phong"][frame], images[mode][frame]
                rmse.append(float(np.sqrt(np.mean((img.astype(np.float64) - ref) ** 2))))
                (v, p), (v_ref, p_ref) = peak(img), peak(ref)
                pos_err.append(float(np.hypot(p[0] - p_ref[0], p[1] - p_ref[1])))
                ratio.append(v / v_ref if v_ref > 0 else float("nan"))
            s = dict(rmse=rmse, peak_position_error_px=pos_err, peak_value_ratio=ratio)
            series[name][mode] = s

            def flicker(values):
                return float(np.nanmean(np.abs(np.diff(values))))

            rows.append(dict(mesh=name, mode=mode, rmse_mean=float(np.mean(rmse)),
                             rmse_flicker=flicker(rmse),
                             peak_position_error_px=float(np.nanmean(pos_err)),
                             peak_position_flicker_px=flicker(pos_err),
                             peak_value_ratio=float(np.nanmean(ratio)),
                             peak_value_flicker=flicker(ratio)))
    return series, rows


def plot(series, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = (("rmse", "RMSE vs phong (linear)"), ("peak_position_error_px",
            "highlight peak position error (px)"), ("peak_value_ratio", "peak value / phong's"))
    fig, axes = plt.subplots(len(keys), len(series), figsize=(6 * len(series), 9), squeeze=False)
    for col, (mesh, modes) in enumerate(series.items()):
        for row, (key, label) in enumerate(keys):
            ax = axes[row][col]
            for mode, s in modes.items():
                if mode != "phong" or key == "peak_value_ratio":
                    ax.plot(s[key], label=mode, marker=".")
            ax.set_title(f"{mesh}: {label}", fontsize=9)
            ax.set_xlabel("orbit frame")
            ax.legend(fontsize=7)
    fig.tight_layout()
    os.makedirs(os.path.dirname(path), exist_ok=True)
    fig.savefig(path, dpi=90)


def markdown(ctx, frames, walls, busy, batch_runs, direct_runs, rows, stability_size, origin):
    w1, w2 = statistics.median(walls[1]), statistics.median(walls[2])
    b, d = statistics.median(batch_runs), statistics.median(direct_runs)
    lines = [
        f"Run {ctx['date']}, commit {ctx['commit']}, {ctx['cpu']} ({ctx['cpu_count']} cores), "
        f"{ctx['platform']}, Python {ctx['python']}, Numba {ctx['numba']}; load average before "
        f"{ctx['load_average_before'][0]:.2f} / after {ctx['load_average_after'][0]:.2f} "
        f"(1 min); teapot: {origin}.", "",
        f"Scale: {frames}-frame 1920x1080 gouraud orbit of the teapot, `gouraud batch` wall "
        "clock from spawn to exit (worker start-up included), median of "
        f"{len(walls[1])} interleaved runs:", "",
        "| run | wall s | runs s | speed-up |", "|---|---:|---:|---:|",
        f"| --workers 1 --threads 1 | {w1:.2f} | {', '.join(f'{x:.2f}' for x in walls[1])} | 1 |",
        f"| --workers 2 --threads 1 | {w2:.2f} | {', '.join(f'{x:.2f}' for x in walls[2])} "
        f"| {w1 / w2:.2f}x |", "",
        "Busy seconds per worker in the last --workers 2 run (sum of its jobs' times): "
        + ", ".join(f"{v:.2f}" for v in busy.values()) + ".", "",
        f"In one process (all cores), per frame, median of {len(batch_runs)} interleaved runs of "
        f"{frames} frames: run_batch {b * 1e3:.1f} ms, render + write_image alone "
        f"{d * 1e3:.1f} ms: batch / alone = {b / d:.3f}.", "",
        f"Temporal stability, {frames}-frame orbits at {stability_size}, against phong:", "",
        "| mesh | mode | RMSE mean | RMSE flicker | peak pos err px | pos flicker px "
        "| peak value / phong | value flicker |", "|---|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['mesh']} | {r['mode']} | {r['rmse_mean']:.5f} | "
                     f"{r['rmse_flicker']:.5f} | {r['peak_position_error_px']:.2f} | "
                     f"{r['peak_position_flicker_px']:.2f} | {r['peak_value_ratio']:.3f} | "
                     f"{r['peak_value_flicker']:.3f} |")
    return "\n".join(lines) + "\n"


def targets(walls, batch_runs, direct_runs):
    """[(description, met, detail)] for readme_block, from medians of this run."""
    speed = statistics.median(walls[1]) / statistics.median(walls[2])
    ratio = statistics.median(batch_runs) / statistics.median(direct_runs)
    return [(f"`gouraud batch --workers 2 --threads 1` >= {TARGET_SCALE:g}x as fast as "
             "`--workers 1 --threads 1` (the whole command)", speed >= TARGET_SCALE,
             f"{speed:.2f}x"),
            (f"run_batch per frame <= {TARGET_BATCH_OVER_ALONE:g} x render + write_image alone",
             ratio <= TARGET_BATCH_OVER_ALONE, f"{ratio:.3f}x")]


@click.command()
@click.option("--frames", type=click.IntRange(2, 1000), default=48, show_default=True)
@click.option("--repeats", type=click.IntRange(1, 20), default=2, show_default=True)
@click.option("--stability-size", default="480x270", show_default=True)
@click.option("--out", "out_dir", default=OUT, show_default=True)
@click.option("--readme/--no-readme", default=None,
              help="Write this run's figures block into benchmarks/README.md (default: yes "
                   "when writing to the default --out).")
def main(frames, repeats, stability_size, out_dir, readme):
    from gouraud.io.atomic import write_json, write_text

    sys.path.insert(0, os.path.join(PROJECT, "benchmarks"))
    from bench_split import command_line, run_context

    block_ctx = run_context(command_line(__file__), [1, os.cpu_count()])
    t0 = time.perf_counter()
    ctx = context()
    teapot, origin = mesh_or_stand_in("teapot.obj")
    width, height = (int(x) for x in stability_size.split("x"))
    with tempfile.TemporaryDirectory(prefix="bench-batch-") as folder:
        walls, busy = scale(teapot, frames, repeats, folder)
        print(f"scale: {walls}", file=sys.stderr)
        batch_runs, direct_runs = in_process(teapot, frames, repeats, folder)
        print(f"in-process: batch {batch_runs} direct {direct_runs}", file=sys.stderr)
    series, rows = stability([("teapot", teapot), ("sphere_lowpoly", SPHERE)], frames, width,
                             height)
    ctx["load_average_after"] = list(os.getloadavg())
    os.makedirs(out_dir, exist_ok=True)
    plot(series, os.path.join(out_dir, "plots", "temporal_stability.png"))
    md = markdown(ctx, frames, walls, busy, batch_runs, direct_runs, rows, stability_size,
                  origin)
    write_text(os.path.join(out_dir, "batch.md"), md)
    write_json(os.path.join(out_dir, "batch.json"), dict(
        context=ctx, frames=frames, teapot=teapot, teapot_origin=origin,
        scale_wall_s={str(k): v for k, v in walls.items()}, busy_s=busy,
        in_process_batch_s_per_frame=batch_runs, in_process_direct_s_per_frame=direct_runs,
        stability=rows, stability_series=series))
    if readme is None:
        readme = os.path.abspath(out_dir) == os.path.abspath(OUT)
    if readme:
        from readme_block import write_figures_block

        block_ctx["duration_s"] = time.perf_counter() - t0
        write_figures_block("bench_batch", block_ctx, targets(walls, batch_runs, direct_runs),
                            # the block states the run's context itself
                            f"Teapot: {origin} mesh.\n\n" + md.split("\n", 2)[2])
    print(md)


if __name__ == "__main__":
    main()
