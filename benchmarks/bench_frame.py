#!/usr/bin/env python
"""The fixed per-frame cost: an empty frame (one tiny triangle far away, so nearly every tile is
background) against issue 13's targets and the memory floor.

    python benchmarks/bench_frame.py                 # 1920x1080 and 3840x2160, 1 and 2 threads
    python benchmarks/bench_frame.py --repeats 31 --size 3840x2160

Targets (issue 13, "Speed II"): prepare + raster + shade of an empty 3840x2160 frame at most
6 ms, of 1920x1080 at most 1.5 ms (2 threads, a frame buffer reused across frames); and a single
render into a new frame (what one `gouraud render` does) pays no first-touch faults for the whole
frame.

Method of measurement
---------------------
- The scene: a triangle 0.02 units wide at the origin seen from 30 units (about 2 pixels at
  1920x1080), gouraud shading, one directional light, black background (the default).
  gouraud.pipeline.render(scene, world=preloaded world); times are the renderer's own stage
  timings (stats["timings_ms"]) and the wall time around render().
- Frames: "reused" (out=a frame buffer rendered into before, as a GL framebuffer is); "new"
  (out=None: the renderer allocates, as a library call of render() does, so the render faults
  the frame's pages in; `gouraud render` instead has a thread touch its frame while it loads
  the mesh and the kernels, api.touched_frame); "new, 4 KiB pages" (the same with numpy's transparent-huge-page advice
  off, for the cost of the faults themselves). Minor page faults during each render come from
  getrusage. The 4 KiB-page renders run in rounds of their own after the others: interleaved,
  they fragmented memory and slowed the huge-page faults of the other new frames. A new frame
  below glibc's mmap threshold (up to 32 MiB: 1920x1080) reuses heap memory the previous
  round freed and faults nothing here; the first frame of a process (one `gouraud render`)
  faults like a 3840x2160 one, per byte.
- The memory floor, in the same rounds: numpy fill of a reused float32 array of the frame's
  bytes (one thread), and np.empty + fill (the fill plus the first-touch faults); and to_8bit
  (io/image.py, the command line's next step) on the rendered frame.
- The first frame of a fresh process (--fresh-repeats). Each run is a new Python process that
  warms the kernels up (on small frames), then renders one empty frame on 2 threads: into a
  new buffer the render allocates, with numpy's huge-page advice on (its default) or off; or,
  as one `gouraud render` does, into api.touched_frame's buffer, made before the warm-up so a
  thread of its own touches the pages meanwhile ("waited": how long the render then waited for
  that thread). The three alternate, run by run. In a loop (above) a new frame reuses memory
  the process touched before; a fresh process's frame is memory it never touched.
- Every kernel compiled first (gouraud.warmup); one untimed render per configuration; then
  `repeats` rounds, every configuration once per round in the same order (threads set per
  call), garbage collector off. Medians and quartiles reported. Numba's threads wait passively
  (OMP_WAIT_POLICY=PASSIVE unless set), as the command line sets.

Writes benchmarks/results/frame.json and frame.md; default runs also write the figures block
into benchmarks/README.md (readme_block.py).
"""
import gc
import json
import os
import resource
import sys
import time

import click
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
PROJECT = os.path.dirname(HERE)
for _path in (PROJECT, HERE):
    if _path not in sys.path:
        sys.path.insert(0, _path)

from bench_split import (command_line, jsonable, load_average, run_context,  # noqa: E402
                         write_atomic)

DEFAULT_OUT = os.path.join(HERE, "results")
SIZES = ((1920, 1080), (3840, 2160))
THREADS = (1, 2)
TARGET_MS = {(3840, 2160): 6.0, (1920, 1080): 1.5}   # prepare + raster + shade, 2 threads
WORK = ("prepare", "raster", "shade")
# (name, frame reused, numpy's huge-page advice on)
FRAMES = (("reused", True, True), ("new", False, True), ("new, 4 KiB pages", False, False))
PAGE = 4096


def tiny_world():
    from gouraud.types import WorldMesh

    p = np.array([[-0.01, -0.01, 0.0], [0.01, -0.01, 0.0], [0.0, 0.01, 0.0]])
    return WorldMesh(p, np.array([[0.0, 0.0, 1.0]] * 3), np.array([[0, 1, 2]], np.int32),
                     np.zeros(3, np.int32), np.zeros(1, np.int32))


def empty_scene(width, height, background):
    from gouraud.io.scene import KEY_LIGHT, Camera, RenderSettings, Scene, SceneObject

    return Scene(source="<one tiny triangle>", width=width, height=height, background=background,
                 camera=Camera((0.0, 0.0, 30.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 40.0, 28.0,
                               32.0),
                 lights=(KEY_LIGHT,), objects=(SceneObject(mesh="<one tiny triangle>"),),
                 render=RenderSettings(shading="gouraud"))


def set_hugepage_advice(on):
    """numpy's madvise(MADV_HUGEPAGE) on large allocations (on by default where the kernel
    supports it); returns the previous setting."""
    from numpy._core import multiarray

    return multiarray._set_madvise_hugepage(bool(on))


def minor_faults():
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def spread(values):
    v = np.asarray(values, np.float64)
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return dict(median=float(med), q1=float(q1), q3=float(q3))


def measure(sizes, threads, repeats, progress):
    """{"renders": [row per (size, threads, frame)], "floors": [row per size]}."""
    import numba

    from gouraud.io.image import to_8bit, warm_up_encoder
    from gouraud.pipeline import render
    from gouraud.warmup import warm_up

    world = tiny_world()
    warm_up(empty_scene(64, 64, (0.0, 0.0, 0.0)))
    warm_up_encoder()
    configs, floors = [], []
    for width, height in sizes:
        buffer = np.empty((height, width, 3), np.float32)
        floors.append(dict(width=width, height=height, frame_mb=buffer.nbytes / 1e6,
                           fill=[], new_fill=[], buffer=buffer))
        for t in threads:
            for name, reused, huge in FRAMES:
                configs.append(dict(width=width, height=height, threads=t, frame=name,
                                    scene=empty_scene(width, height, (0.0, 0.0, 0.0)),
                                    out=buffer if reused else None, huge=huge, stages=[],
                                    wall=[], faults=[], encode=[], covered=None))
    for c in configs:
        numba.set_num_threads(c["threads"])
        render(c["scene"], world=world, out=c["out"])  # untimed, warm
    huge_before = set_hugepage_advice(True)
    gc.collect()
    gc.disable()
    try:
        for r in range(repeats):
            for f in floors:
                t = time.perf_counter()
                f["buffer"].fill(0.25)
                f["fill"].append((time.perf_counter() - t) * 1e3)
                t = time.perf_counter()
                fresh = np.empty_like(f["buffer"])
                fresh.fill(0.25)
                f["new_fill"].append((time.perf_counter() - t) * 1e3)
                del fresh
            for c in configs:
                if c["huge"]:
                    _timed_render(c, render, world, to_8bit)
            if progress:
                click.echo(f"round {r + 1}/{repeats}", err=True)
        for r in range(repeats):
            for c in configs:
                if not c["huge"]:
                    _timed_render(c, render, world, to_8bit)
    finally:
        gc.enable()
        set_hugepage_advice(huge_before)
    rows = []
    for c in configs:
        row = {k: c[k] for k in ("width", "height", "threads", "frame", "covered")}
        row["stage_ms"] = {s: spread([st[s] for st in c["stages"]]) for s in WORK}
        row["work_ms"] = spread([sum(st[s] for s in WORK) for st in c["stages"]])
        row["wall_ms"] = spread(c["wall"])
        row["to_8bit_ms"] = spread(c["encode"])
        row["minor_faults"] = float(np.median(c["faults"]))
        rows.append(row)
    floor_rows = [dict(width=f["width"], height=f["height"], frame_mb=f["frame_mb"],
                       fill_ms=spread(f["fill"]), new_fill_ms=spread(f["new_fill"]))
                  for f in floors]
    return dict(renders=rows, floors=floor_rows)


def _timed_render(c, render, world, to_8bit):
    """One render of configuration c (and the 8-bit encode of its image), recorded in c."""
    import numba

    numba.set_num_threads(c["threads"])
    set_hugepage_advice(c["huge"])
    faults = minor_faults()
    t = time.perf_counter()
    result = render(c["scene"], world=world, out=c["out"])
    c["wall"].append((time.perf_counter() - t) * 1e3)
    c["faults"].append(minor_faults() - faults)
    set_hugepage_advice(True)
    c["stages"].append(result.stats["timings_ms"])
    c["covered"] = result.stats["pixels_covered"]
    t = time.perf_counter()
    to_8bit(result.image)
    c["encode"].append((time.perf_counter() - t) * 1e3)


def _find(rows, width, height, threads, frame):
    for r in rows:
        if (r["width"], r["height"], r["threads"], r["frame"]) == (width, height, threads, frame):
            return r
    return None


FRESH_FRAME = """
import json, os, resource, sys, time
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
sys.path[:0] = [sys.argv[5], sys.argv[6]]
import numba
from bench_frame import empty_scene, set_hugepage_advice, tiny_world
from gouraud.api import touched_frame
from gouraud.pipeline import render
from gouraud.warmup import warm_up
width, height, frame_kind, threads = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], int(sys.argv[4])
set_hugepage_advice(frame_kind != "4k")
# As the command: the frame's pages touched on a thread of their own while the kernels load.
frame = touched_frame(width, height) if frame_kind == "touched" else (lambda: None)
warm_up(empty_scene(64, 64, (0.0, 0.0, 0.0)))
numba.set_num_threads(threads)
render(empty_scene(64, 64, (0.0, 0.0, 0.0)), world=tiny_world())
t = time.perf_counter()
out = frame()
waited = (time.perf_counter() - t) * 1e3
faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
result = render(empty_scene(width, height, (0.0, 0.0, 0.0)), world=tiny_world(), out=out)
faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - faults
print(json.dumps(dict(stage_ms={k: result.stats["timings_ms"][k]
                                for k in ("prepare", "raster", "shade")}, faults=faults,
                      waited_ms=waited)))
"""

# The first frame of a fresh process: (argument, label): a new frame the render allocates,
# with numpy's huge-page advice (its default) or without; the command's touched frame.
FRESH_KINDS = (("huge", "new, huge pages (numpy's default)"), ("4k", "new, 4 KiB pages"),
               ("touched", "touched while the kernels load (as `gouraud render`)"))


def fresh_first_frames(sizes, repeats, threads=2):
    """[row per (size, frame kind)]: the first frame of a fresh process (FRESH_FRAME), the
    FRESH_KINDS alternating, `repeats` processes each."""
    import subprocess

    runs = {}
    for _ in range(repeats):
        for width, height in sizes:
            for kind, _label in FRESH_KINDS:
                proc = subprocess.run(
                    [sys.executable, "-c", FRESH_FRAME, str(width), str(height), kind,
                     str(threads), PROJECT, HERE], capture_output=True, text=True, timeout=600)
                if proc.returncode != 0:
                    raise SystemExit(f"fresh-process frame failed: {proc.stderr.strip()[-500:]}")
                runs.setdefault((width, height, kind), []).append(json.loads(
                    proc.stdout.strip().splitlines()[-1]))
    rows = []
    labels = dict(FRESH_KINDS)
    for (width, height, kind), done in runs.items():
        rows.append(dict(width=width, height=height, threads=threads, kind=kind,
                         frame=labels[kind],
                         work_ms=spread([sum(r["stage_ms"].values()) for r in done]),
                         shade_ms=spread([r["stage_ms"]["shade"] for r in done]),
                         waited_ms=spread([r["waited_ms"] for r in done]),
                         minor_faults=float(np.median([r["faults"] for r in done])),
                         runs=len(done)))
    return rows


def fresh_table(rows):
    lines = ["| size | threads | frame | p + r + s (q1-q3) | shade | minor faults | waited for "
             "the frame | runs |", "|---|---:|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        w = r["work_ms"]
        lines.append(f"| {r['width']}x{r['height']} | {r['threads']} | {r['frame']} | "
                     f"**{w['median']:.2f}** ({w['q1']:.2f}-{w['q3']:.2f}) | "
                     f"{r['shade_ms']['median']:.2f} | {r['minor_faults']:.0f} | "
                     f"{r['waited_ms']['median']:.2f} ms | {r['runs']} |")
    return "\n".join(lines)


def targets(result):
    """[(description, met or None, detail)] for readme_block."""
    rows, out = result["renders"], []
    fresh = {(r["width"], r["height"]): r for r in result.get("fresh") or []
             if r["kind"] == "touched"}
    for (w, h), limit in TARGET_MS.items():
        for frame in ("reused", "new", "touched"):
            r = fresh.get((w, h)) if frame == "touched" else _find(rows, w, h, 2, frame)
            met = None if r is None else r["work_ms"]["median"] <= limit
            detail = None if r is None else f"median {r['work_ms']['median']:.2f} ms"
            what = {"reused": "a reused frame buffer",
                    "new": "a new frame the render allocates (a library call without out)",
                    "touched": "the first frame of a fresh process, into the frame "
                               "`gouraud render` has touched while its kernels load"}[frame]
            out.append((f"empty {w}x{h} frame, prepare + raster + shade <= {limit:g} ms on 2 "
                        f"threads, {what}", met, detail))
    for (w, h) in TARGET_MS:
        new, small = _find(rows, w, h, 2, "new"), _find(rows, w, h, 2, "new, 4 KiB pages")
        reused = _find(rows, w, h, 2, "reused")
        if new is None or small is None or reused is None:
            out.append((f"{w}x{h}: a new frame faults in huge pages, not the whole frame's "
                        "4 KiB pages", None, None))
            continue
        pages = w * h * 12 // PAGE
        if small["minor_faults"] == 0:
            out.append((f"{w}x{h}: a new frame faults in huge pages, not the whole frame's 4 KiB "
                        "pages", None, "its memory was heap freed earlier in this process: "
                        "no faults to measure"))
            continue
        out.append((f"{w}x{h}: a new frame faults in huge pages, not the whole frame's 4 KiB "
                    f"pages (at most 1/10 of its {pages:,} pages)",
                    new["minor_faults"] <= pages / 10,
                    f"{new['minor_faults']:.0f} faults, +{new['work_ms']['median'] - reused['work_ms']['median']:.2f} ms "
                    f"over a reused frame (the kernel's zeroing of the pages); with 4 KiB pages "
                    f"{small['minor_faults']:.0f} faults, +{small['work_ms']['median'] - reused['work_ms']['median']:.2f} ms"))
    return out


def table(result):
    floors = {(f["width"], f["height"]): f for f in result["floors"]}
    fresh = result.get("fresh") or []
    lines = ["| size | threads | frame | prepare | raster | shade | p + r + s (q1-q3) | wall | "
             "minor faults | to_8bit |",
             "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in result["renders"]:
        s, w = r["stage_ms"], r["work_ms"]
        lines.append(f"| {r['width']}x{r['height']} | {r['threads']} | {r['frame']} | "
                     f"{s['prepare']['median']:.2f} | {s['raster']['median']:.2f} | "
                     f"{s['shade']['median']:.2f} | **{w['median']:.2f}** ({w['q1']:.2f}-"
                     f"{w['q3']:.2f}) | {r['wall_ms']['median']:.2f} | {r['minor_faults']:.0f} | "
                     f"{r['to_8bit_ms']['median']:.2f} |")
    lines += ["", "Memory floor, same rounds (numpy, one thread, the frame's bytes):", "",
              "| size | frame MB | fill of a reused array | np.empty + fill |", "|---|---:|---:|---:|"]
    for (w, h), f in floors.items():
        lines.append(f"| {w}x{h} | {f['frame_mb']:.1f} | {f['fill_ms']['median']:.2f} ms | "
                     f"{f['new_fill_ms']['median']:.2f} ms |")
    if fresh:
        lines += ["", "The first frame of a fresh process (medians of "
                  f"{fresh[0]['runs']} processes per row, alternating):", "", fresh_table(fresh)]
    return "\n".join(lines)


def markdown(result):
    ctx = result["context"]
    from readme_block import context_line

    lines = ["# Empty-frame cost (bench_frame.py)", "", context_line(ctx), ""]
    for description, met, detail in targets(result):
        verdict = {True: "met", False: "missed", None: "not measured"}[met]
        lines.append(f"- **{verdict}**: {description}" + (f" ({detail})" if detail else ""))
    s = result["settings"]
    lines += ["", f"Times in ms, medians of {s['repeats']} interleaved rounds.", "",
              table(result), ""]
    return "\n".join(lines)


def parse_size(text):
    try:
        w, h = (int(v) for v in text.lower().split("x"))
        if w < 1 or h < 1:
            raise ValueError
    except ValueError:
        raise click.BadParameter(f"{text!r} is not WIDTHxHEIGHT (e.g. 1920x1080)",
                                 param_hint="--size") from None
    return w, h


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--size", "sizes", multiple=True, metavar="WxH",
              help="Frame size (repeatable; default 1920x1080 and 3840x2160).")
@click.option("--threads", "threads", multiple=True, type=click.IntRange(min=1),
              help="Thread count (repeatable; default 1 and 2).")
@click.option("--repeats", type=click.IntRange(min=1), default=15, show_default=True)
@click.option("--fresh-repeats", type=click.IntRange(min=0), default=5, show_default=True,
              help="Fresh processes per size and page kind for the first-frame rows (0: none).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default=DEFAULT_OUT,
              show_default=True, help="Folder for frame.json and frame.md.")
@click.option("--readme/--no-readme", default=None,
              help="Write the figures block into benchmarks/README.md (default: yes for the "
                   "default sizes, threads and --out).")
def main(sizes, threads, repeats, fresh_repeats, out_dir, readme):
    """Time an empty frame against issue 13's fixed-cost targets."""
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    import numba

    chosen = tuple(parse_size(s) for s in sizes) or SIZES
    counts = tuple(sorted({min(t, numba.config.NUMBA_NUM_THREADS) for t in threads or THREADS}))
    before = numba.get_num_threads()
    ctx = run_context(command_line(__file__), list(counts))
    t0 = time.perf_counter()
    try:
        result = measure(chosen, counts, repeats, progress=True)
    finally:
        numba.set_num_threads(before)
    result["fresh"] = fresh_first_frames(chosen, fresh_repeats) if fresh_repeats else []
    ctx["duration_s"] = time.perf_counter() - t0
    ctx["load_average_after"] = load_average()
    result.update(context=ctx, settings=dict(repeats=repeats, sizes=chosen, threads=counts))
    os.makedirs(out_dir, exist_ok=True)
    write_atomic(os.path.join(out_dir, "frame.json"), json.dumps(jsonable(result), indent=1))
    md = markdown(result)
    write_atomic(os.path.join(out_dir, "frame.md"), md)
    if readme is None:
        readme = (not sizes and not threads
                  and os.path.abspath(out_dir) == os.path.abspath(DEFAULT_OUT))
    if readme:
        from readme_block import write_figures_block

        write_figures_block("bench_frame", ctx, targets(result),
                            f"Times in ms, medians of {repeats} interleaved rounds; the method is "
                            "in the script's docstring.\n\n" + table(result))
    click.echo(md)


if __name__ == "__main__":
    main()
