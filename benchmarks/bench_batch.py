#!/usr/bin/env python
"""`gouraud batch` at scale, and what an orbit shows about each mode's temporal stability.

    python benchmarks/bench_batch.py [--frames 48] [--repeats 2] [--stability-size 480x270]

1. Scale (issue 16 target: >= 1.8x): a --frames orbit of the teapot at --size 1920x1080
   (gouraud) by the `gouraud batch` command with `--workers 2 --threads 1` against `--workers 1
   --threads 1`, runs interleaved, wall-clock from spawn to exit (the command's and its
   workers' start-up included), median of --repeats. Each run re-renders (--force). Beside the
   wall clock, from each run's batch.json: the batch's own time (elapsed_s: from run_batch's
   start, without the command's interpreter and imports), each worker's busy time (the sum of
   its jobs' totals) and the rest (wall - the busiest worker: start-up and shutdown, which a
   second worker cannot shorten; Amdahl's serial part).
2. No per-frame start-up (target: within 15%): in this process, run_batch (local, warm) per
   frame against render + write_image alone for the same cameras, interleaved, median of
   --repeats runs of all frames.
3. Temporal stability: per mode (gouraud, paper, adaptive, phong) over a 48-frame orbit of the
   teapot and of the low-poly sphere: each frame's RMSE against phong (linear), the flicker (mean
   |frame-to-frame change| of that error), and the highlight peak (brightest luminance; position
   = centroid of the pixels within 5% of it) against phong's: position error in pixels and value
   ratio, with their flicker; a plot over the orbit. The summary of what it shows per mode is
   written from these figures.

The teapot is GOURAUD_TEST_MESHES' teapot.obj, else its generated stand-in (tests/).
Writes benchmarks/results/batch.json, batch.md and plots/temporal_stability.png; a default run
also writes its figures block into benchmarks/README.md (readme_block.py).
"""
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import click
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
PROJECT = os.path.dirname(HERE)
for _path in (PROJECT, HERE):
    if _path not in sys.path:
        sys.path.insert(0, _path)
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from bench_split import command_line, load_average, run_context  # noqa: E402
from tests.mesh_generators import mesh_or_stand_in  # noqa: E402

OUT = os.path.join(HERE, "results")
MODES = ("gouraud", "paper", "adaptive", "phong")
SPHERE = os.path.join(PROJECT, "scenes", "meshes", "sphere_lowpoly.obj")
SCALE_SIZE = (1920, 1080)
SPEEDUP_TARGET = 1.8      # --workers 2 against --workers 1
OVERHEAD_TARGET = 1.15    # in one process: batch per frame / render + write alone


def gouraud_command():
    return [sys.executable, "-m", "gouraud_cli.main"]


def scale(teapot, frames, repeats, folder, size=SCALE_SIZE):
    """{workers: [run]}: each run's wall s (spawn to exit), the batch's own elapsed_s and each
    worker's busy s (batch.json), runs interleaved."""
    runs = {1: [], 2: []}
    for _ in range(repeats):
        for workers in (1, 2):
            out = os.path.join(folder, f"w{workers}")
            cmd = gouraud_command() + [
                "batch", teapot, "-o", os.path.join(out, "{frame:03d}.png"), "--orbit",
                str(frames), "--width", str(size[0]), "--height", str(size[1]), "--workers",
                str(workers), "--threads", "1", "--force"]
            t = time.perf_counter()
            proc = subprocess.run(cmd, capture_output=True, text=True)
            wall = time.perf_counter() - t
            if proc.returncode != 0:
                raise SystemExit(f"batch failed: {proc.stderr}")
            with open(os.path.join(out, "batch.json")) as fh:
                summary = json.load(fh)
            busy = {}
            for job in summary["jobs"]:
                busy[job["worker"]] = busy.get(job["worker"], 0.0) + job["timings"]["total"] / 1e3
            runs[workers].append(dict(wall_s=wall, elapsed_s=summary["elapsed_s"],
                                      busy_s=sorted(busy.values(), reverse=True)))
    return runs


def scale_figures(runs):
    """Medians per worker count and the speed-ups the targets read (runs: scale()'s, or its JSON
    with the counts as strings)."""
    out = {}
    for workers, rs in runs.items():
        out[int(workers)] = dict(
            wall_s=statistics.median(r["wall_s"] for r in rs),
            elapsed_s=statistics.median(r["elapsed_s"] for r in rs),
            busiest_s=statistics.median(r["busy_s"][0] for r in rs),
            work_s=statistics.median(sum(r["busy_s"]) for r in rs),
            rest_s=statistics.median(r["wall_s"] - r["busy_s"][0] for r in rs))
    one, two = out[1], out[2]
    out["speedup_wall"] = one["wall_s"] / two["wall_s"]
    out["speedup_batch"] = one["elapsed_s"] / two["elapsed_s"]
    out["speedup_busiest"] = one["busiest_s"] / two["busiest_s"]
    return out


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


def targets(frames, size, fig, batch_runs, direct_runs):
    """[(description, met, detail)] for readme_block: the issue's two targets."""
    ratio = statistics.median(batch_runs) / statistics.median(direct_runs)
    default = (frames, size) == (48, SCALE_SIZE)
    return [
        (f"{frames}-frame {size[0]}x{size[1]} orbit of the teapot: `--workers 2 --threads 1` at "
         f"least {SPEEDUP_TARGET}x faster than `--workers 1 --threads 1` (whole command)",
         (fig["speedup_wall"] >= SPEEDUP_TARGET) if default else None,
         f"{fig['speedup_wall']:.2f}x; the batch alone (without the command's start-up) "
         f"{fig['speedup_batch']:.2f}x; the busiest worker {fig['speedup_busiest']:.2f}x"),
        ("in one process, the batch's time per frame within 15% of render + write alone",
         ratio <= OVERHEAD_TARGET, f"{ratio:.3f}x"),
    ]


def scale_table(frames, size, runs, fig):
    lines = [
        f"Scale: {frames}-frame {size[0]}x{size[1]} gouraud orbit of the teapot, `gouraud batch` "
        f"wall clock from spawn to exit, medians of {len(runs[1])} interleaved runs (s):", "",
        "| run | wall | runs | batch alone | busiest worker | all workers' work | rest "
        "(wall - busiest) | speed-up (wall) |", "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for workers in (1, 2):
        f = fig[workers]
        walls = ", ".join(f"{r['wall_s']:.2f}" for r in runs[workers])
        speedup = "1" if workers == 1 else f"{fig['speedup_wall']:.2f}x"
        lines.append(f"| --workers {workers} --threads 1 | {f['wall_s']:.2f} | {walls} | "
                     f"{f['elapsed_s']:.2f} | {f['busiest_s']:.2f} | {f['work_s']:.2f} | "
                     f"{f['rest_s']:.2f} | {speedup} |")
    one, two = fig[1], fig[2]
    # Amdahl: with a serial part F and work W, two workers give (F + W) / (F + W / 2).
    work = one["busiest_s"]
    lines += ["", f"The rest is paid once whatever the worker count: {one['rest_s']:.2f} s with "
              f"one worker, {two['rest_s']:.2f} s with two, against {work:.2f} s of work. With "
              f"a serial part F, two workers can give at most (F + W) / (F + W / 2) = "
              f"{(one['rest_s'] + work) / (one['rest_s'] + work / 2):.2f}x here; "
              f"{SPEEDUP_TARGET}x needs F <= W / 8 = {work / 8:.2f} s."]
    return "\n".join(lines)


def in_process_line(frames, batch_runs, direct_runs):
    b, d = statistics.median(batch_runs), statistics.median(direct_runs)
    return (f"In one process (all cores), per frame, median of {len(batch_runs)} interleaved "
            f"runs of {frames} frames: run_batch {b * 1e3:.1f} ms, render + write_image alone "
            f"{d * 1e3:.1f} ms: batch / alone = {b / d:.3f}.")


def stability_table(frames, rows, stability_size):
    lines = [f"Temporal stability, {frames}-frame orbits at {stability_size}, against phong:", "",
             "| mesh | mode | RMSE mean | RMSE flicker | peak pos err px | pos flicker px "
             "| peak value / phong | value flicker |", "|---|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['mesh']} | {r['mode']} | {r['rmse_mean']:.5f} | "
                     f"{r['rmse_flicker']:.5f} | {r['peak_position_error_px']:.2f} | "
                     f"{r['peak_position_flicker_px']:.2f} | {r['peak_value_ratio']:.3f} | "
                     f"{r['peak_value_flicker']:.3f} |")
    return "\n".join(lines)


def _times(a, b):
    """'3.1x lower' / '1.4x higher' / 'the same': a against b."""
    if b <= 0 or a <= 0:
        return "the same" if a == b else ("lower" if a < b else "higher")
    r = a / b
    if 0.95 <= r <= 1.05:
        return "about the same as"
    return f"{1 / r:.1f}x lower than" if r < 1 else f"{r:.1f}x higher than"


def stability_findings(rows):
    """What the orbit shows per mode, in words written from the rows (no figure typed by hand)."""
    lines = []
    for mesh in dict.fromkeys(r["mesh"] for r in rows):
        by = {r["mode"]: r for r in rows if r["mesh"] == mesh}
        g = by["gouraud"]
        parts = []
        for mode in ("gouraud", "paper", "adaptive"):
            r = by[mode]
            text = (f"`{mode}` peaks at {r['peak_value_ratio']:.2f} of Phong's value, "
                    f"{r['peak_position_error_px']:.1f} px from Phong's peak, its peak value "
                    f"flickering by {r['peak_value_flicker']:.3f} a frame and its RMSE by "
                    f"{r['rmse_flicker']:.5f}")
            if mode != "gouraud":
                text += (f" (value flicker {_times(r['peak_value_flicker'], g['peak_value_flicker'])}"
                         f" gouraud's, RMSE flicker {_times(r['rmse_flicker'], g['rmse_flicker'])}"
                         " gouraud's)")
            parts.append(text)
        steadiest = min(("gouraud", "paper", "adaptive"),
                        key=lambda m: (by[m]["peak_value_flicker"], by[m]["rmse_flicker"]))
        lines.append(f"- {mesh}: " + "; ".join(parts) + f". Steadiest highlight: `{steadiest}`.")
    return "\n".join(lines)


def markdown(ctx, frames, size, runs, fig, batch_runs, direct_runs, rows, stability_size,
             origin):
    head = (f"Run {ctx['date']}, commit {(ctx['commit'] or 'unknown')[:10]}, "
            f"{ctx['machine']['cpu']} ({ctx['machine']['cores']} cores), load average before "
            f"{ctx['load_average_before']} / after {ctx['load_average_after']}; teapot: {origin}.")
    return "\n\n".join([head, scale_table(frames, size, runs, fig),
                        in_process_line(frames, batch_runs, direct_runs),
                        stability_table(frames, rows, stability_size),
                        "What the orbit shows, per mode (written from the table above):",
                        stability_findings(rows)]) + "\n"


def parse_size(text):
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise click.BadParameter(f"'{text}' is not WIDTHxHEIGHT") from None
    return w, h


@click.command()
@click.option("--frames", type=click.IntRange(2, 1000), default=48, show_default=True)
@click.option("--repeats", type=click.IntRange(1, 20), default=2, show_default=True)
@click.option("--size", "size_text", default="1920x1080", show_default=True,
              help="Frame size of the scale runs.")
@click.option("--stability-size", default="480x270", show_default=True)
@click.option("--out", "out_dir", default=OUT, show_default=True)
@click.option("--readme/--no-readme", default=None,
              help="Write the figures block into benchmarks/README.md (default: yes for the "
                   "default frames, sizes and --out).")
def main(frames, repeats, size_text, stability_size, out_dir, readme):
    from gouraud.io.atomic import write_json, write_text

    size = parse_size(size_text)
    width, height = parse_size(stability_size)
    ctx = run_context(command_line(__file__), [1, os.cpu_count()])  # scale; in one process
    t0 = time.perf_counter()
    teapot, origin = mesh_or_stand_in("teapot.obj")
    with tempfile.TemporaryDirectory(prefix="bench-batch-") as folder:
        runs = scale(teapot, frames, repeats, folder, size)
        print(f"scale: {runs}", file=sys.stderr)
        batch_runs, direct_runs = in_process(teapot, frames, repeats, folder)
        print(f"in-process: batch {batch_runs} direct {direct_runs}", file=sys.stderr)
    series, rows = stability([("teapot", teapot), ("sphere_lowpoly", SPHERE)], frames, width,
                             height)
    ctx["duration_s"] = time.perf_counter() - t0
    ctx["load_average_after"] = load_average()
    fig = scale_figures(runs)
    os.makedirs(out_dir, exist_ok=True)
    plot(series, os.path.join(out_dir, "plots", "temporal_stability.png"))
    md = markdown(ctx, frames, size, runs, fig, batch_runs, direct_runs, rows, stability_size,
                  origin)
    write_text(os.path.join(out_dir, "batch.md"), md)
    write_json(os.path.join(out_dir, "batch.json"), dict(
        context=ctx, frames=frames, size=size, teapot=teapot, teapot_origin=origin,
        scale_runs={str(k): v for k, v in runs.items()},
        scale={str(k): v for k, v in fig.items()},
        in_process_batch_s_per_frame=batch_runs, in_process_direct_s_per_frame=direct_runs,
        stability=rows, stability_series=series))
    if readme is None:
        readme = ((frames, size, stability_size) == (48, SCALE_SIZE, "480x270")
                  and os.path.abspath(out_dir) == os.path.abspath(OUT))
    if readme:
        from readme_block import write_figures_block

        write_figures_block(
            "bench_batch", ctx, targets(frames, size, fig, batch_runs, direct_runs),
            f"Teapot: {origin}; load average after {ctx['load_average_after']}.\n\n"
            + "\n\n".join([scale_table(frames, size, runs, fig),
                            in_process_line(frames, batch_runs, direct_runs),
                            stability_table(frames, rows, stability_size),
                            "What the orbit shows, per mode (written from the table above):",
                            stability_findings(rows)]))
    print(md)


if __name__ == "__main__":
    main()
