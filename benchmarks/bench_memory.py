#!/usr/bin/env python
"""Peak memory of `gouraud render` on big meshes. Issue 7 targets: a 1,000,000-triangle mesh at
1920x1080 under 2 GB max RSS; a 10,000,000-triangle mesh renders without running out of 24 GB.

    python benchmarks/bench_memory.py [--sizes 1000000,10000000] [--width 1920 --height 1080]

Method: tori of the given triangle counts (no degenerate or duplicate faces, closed, every vertex
shared by 6 faces) written as binary PLY into a temporary folder, with and without vertex
normals. The kernels are warmed first on a small mesh (compiling is not what is measured). Each
render is one `gouraud render` subprocess: max RSS from os.wait4 (the child's own rusage), wall
time, and the renderer's stage timings (--stats-json). Then, per mesh and shading, one run of
this script's worker, which does what the command does in-process and records the resident set
per stage (start, peak, end): sampled every millisecond from /proc/self/statm, and the kernel's
high-water mark (getrusage) read at every stage boundary, which catches peaks between samples.
"""
import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from contextlib import contextmanager

import click
import numpy as np

PROJECT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MB = 2**20
# Issue 7's targets: (triangles, max RSS limit in MB) at 1920x1080.
TARGETS = ((1_000_000, 2048), (10_000_000, 24 * 1024))


def targets(rows):
    """[(description, met or None, detail)] for readme_block: every shading of the target's
    mesh size at 1920x1080 (rows of one width and height) renders within its limit."""
    out = []
    for n, limit in TARGETS:
        mine = [r for r in rows if r["requested"] == n]
        out.append((f"a {n:,}-triangle mesh at 1920x1080 renders within {limit / 1024:g} GB max "
                    "RSS, every shading", all(r["code"] == 0 and r["max_rss_mb"] <= limit
                                              for r in mine) if mine else None,
                    ", ".join(f"{r['shading']}{' (normals)' if r['normals'] else ''} "
                              + (f"{r['max_rss_mb']} MB" if r["code"] == 0 else "failed")
                              for r in mine) or None))
    return out


def torus(triangles, normals=True):
    """(positions (V, 3) float32, normals (V, 3) float32 or None, faces (F, 3) int32): a torus
    grid of nu x nv quads, 2 nu nv >= triangles, nv = nu / 2."""
    nu = int(np.ceil(np.sqrt(triangles)))
    nv = max(3, int(np.ceil(triangles / (2 * nu))))
    u = np.linspace(0, 2 * np.pi, nu, endpoint=False)[:, None]
    v = np.linspace(0, 2 * np.pi, nv, endpoint=False)[None, :]
    major, minor = 1.0, 0.35
    ring = major + minor * np.cos(v)
    pos = np.stack(np.broadcast_arrays(ring * np.cos(u), ring * np.sin(u),
                                       minor * np.sin(v) + 0 * u), axis=-1).reshape(-1, 3)
    nrm = None
    if normals:
        nrm = np.stack(np.broadcast_arrays(np.cos(v) * np.cos(u), np.cos(v) * np.sin(u),
                                           np.sin(v) + 0 * u), axis=-1).reshape(-1, 3)
    i = np.arange(nu)[:, None]
    j = np.arange(nv)[None, :]
    a = (i * nv + j).ravel()
    b = (((i + 1) % nu) * nv + j).ravel()
    c = (((i + 1) % nu) * nv + (j + 1) % nv).ravel()
    d = (i * nv + (j + 1) % nv).ravel()
    faces = np.empty((2 * len(a), 3), np.int32)
    faces[0::2] = np.stack([a, b, c], axis=1)
    faces[1::2] = np.stack([a, c, d], axis=1)
    return (pos.astype(np.float32), None if nrm is None else nrm.astype(np.float32), faces)


def write_ply(path, positions, normals, faces):
    """Binary little-endian PLY: float x y z [nx ny nz], uchar-counted int vertex_indices."""
    names = ["x", "y", "z"] + (["nx", "ny", "nz"] if normals is not None else [])
    vert = np.empty(len(positions), [(n, "<f4") for n in names])
    for k, n in enumerate("xyz"):
        vert[n] = positions[:, k]
    if normals is not None:
        for k, n in enumerate(("nx", "ny", "nz")):
            vert[n] = normals[:, k]
    face = np.empty(len(faces), [("n", "u1"), ("i", "<i4", (3,))])
    face["n"], face["i"] = 3, faces
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(vert)}"]
    header += [f"property float {n}" for n in names]
    header += [f"element face {len(face)}", "property list uchar int vertex_indices", "end_header"]
    with open(path, "wb") as fh:
        fh.write(("\n".join(header) + "\n").encode())
        fh.write(vert.tobytes())
        fh.write(face.tobytes())


def gouraud_command():
    exe = shutil.which("gouraud")
    return [exe] if exe else [sys.executable, "-m", "gouraud_cli.main"]


def measure(cmd, cwd):
    """(max RSS bytes, wall seconds, returncode, stderr) of one subprocess."""
    t = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    err = proc.stderr.read()
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    return usage.ru_maxrss * 1024, time.perf_counter() - t, proc.returncode, err


# ---- Worker: the command's steps in-process, resident set per stage --------------------------

def _rss():
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def _high_water():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


class Sampler:
    """The resident set sampled every millisecond by a daemon thread: (time, bytes) pairs."""

    def __init__(self):
        self.samples = [(time.perf_counter(), _rss())]
        self.stop = False
        threading.Thread(target=self._run, daemon=True).start()

    def _run(self):
        while not self.stop:
            self.samples.append((time.perf_counter(), _rss()))
            time.sleep(0.001)

    def peak(self, t0, t1):
        return max((r for t, r in self.samples if t0 <= t <= t1), default=0)


# Steps of renderer/pipeline.py recorded inside its stages, when present.
STEPS = ("load_world", "_split", "_light_surface", "check_fits", "to_clip", "clip_triangles",
         "setup_triangles", "bin_triangles", "rasterize", "resolve_pixels", "render_image",
         "_extra_outputs")


def _array_bytes(value):
    """Bytes of the numpy arrays in value (arrays, tuples, NamedTuples, lists, dicts)."""
    if isinstance(value, np.ndarray):
        return value.nbytes
    if isinstance(value, dict):
        return sum(_array_bytes(v) for v in value.values())
    if isinstance(value, (tuple, list)):
        return sum(_array_bytes(v) for v in value)
    return 0


def run_worker(mesh, shading, width, height, out_json):
    t_start, rss_start = time.perf_counter(), _rss()
    sys.path.insert(0, PROJECT)
    from gouraud import api
    from gouraud import pipeline
    from gouraud.io.atomic import write_text

    sampler = Sampler()
    records = [dict(stage="python+imports", ms=round((time.perf_counter() - t_start) * 1e3, 1),
                    start_mb=round(rss_start / MB), peak_mb=round(_rss() / MB),
                    end_mb=round(_rss() / MB))]
    in_render = [False]  # record the pipeline's stages of the real render, not the warm-up's

    @contextmanager
    def stage(name):
        start, water = _rss(), _high_water()
        t = time.perf_counter()
        extra = {}
        yield extra
        t_end = time.perf_counter()
        ms = (t_end - t) * 1e3
        end, water_after = _rss(), _high_water()
        # A new high-water mark set during the stage is a peak the samples may have missed.
        peak = max(sampler.peak(t, t_end), start, end, water_after if water_after > water else 0)
        records.append(dict(stage=name, ms=round(ms, 1), start_mb=round(start / MB),
                            peak_mb=round(peak / MB), end_mb=round(end / MB), **extra))

    # The pipeline's steps inside its stages, where they exist under these names (so a renamed
    # step is skipped, not an error): each call is recorded like a stage, with the bytes of the
    # arrays it returns.
    def wrap(name, fn):
        def wrapped(*args, **kwargs):
            if not in_render[0]:
                return fn(*args, **kwargs)
            with stage("    " + name) as extra:
                result = fn(*args, **kwargs)
                extra["returned_mb"] = round(_array_bytes(result) / MB)
            return result
        return wrapped

    for name in STEPS:
        fn = getattr(pipeline, name, None)
        if callable(fn):
            setattr(pipeline, name, wrap(name, fn))

    real_stage = getattr(pipeline, "_stage", None)
    if real_stage is not None:
        @contextmanager
        def both(timings, name):  # the pipeline's own timer, wrapped
            if not in_render[0]:
                with real_stage(timings, name):
                    yield
                return
            with stage("  " + name), real_stage(timings, name):
                yield
        pipeline._stage = both
    with stage("scene"):
        scene = api.with_overrides(api.load_input(mesh), width=width, height=height,
                                   shading=shading)
    with stage("warm_up"):
        api.warm_up(scene)
    in_render[0] = True
    with stage("render (all)"):
        result = api.render(scene)
    in_render[0] = False
    with stage("write"):
        api.write_outputs(result, os.path.join(os.path.dirname(out_json), "worker.png"))
    sampler.stop = True
    write_text(out_json, json.dumps(dict(records=records, max_rss_mb=round(_high_water() / MB))))


# ---- Driver ----------------------------------------------------------------------------------

@click.command()
@click.option("--sizes", default="1000000,10000000", show_default=True,
              help="Comma-separated triangle counts.")
@click.option("--width", type=int, default=1920, show_default=True)
@click.option("--height", type=int, default=1080, show_default=True)
@click.option("--shadings", default="gouraud,phong", show_default=True)
@click.option("--adaptive-up-to", type=int, default=1_000_000, show_default=True,
              help="Also run --shading adaptive on meshes up to this many triangles.")
@click.option("--normals", type=click.Choice(["both", "with", "without"]), default="both",
              show_default=True, help="Meshes with vertex normals, without, or both.")
@click.option("--stages/--no-stages", default=True, show_default=True,
              help="Per-stage resident set from an in-process worker run.")
@click.option("--worker", nargs=5, hidden=True, default=None)
@click.option("--readme/--no-readme", default=None,
              help="Write this run's figures block into benchmarks/README.md (default: yes at "
                   "1920x1080 with both target sizes in --sizes).")
def main(sizes, width, height, shadings, adaptive_up_to, normals, stages, worker, readme):
    if worker:
        mesh, shading, w, h, out_json = worker
        return run_worker(mesh, shading, int(w), int(h), out_json)
    sys.path.insert(0, os.path.join(PROJECT, "benchmarks"))
    from bench_split import command_line, run_context

    ctx = run_context(command_line(__file__), os.cpu_count())
    t_run = time.perf_counter()
    work = tempfile.mkdtemp(prefix="bench-memory-")
    base = gouraud_command()
    print(f"machine: {platform.node()}, {os.cpu_count()} cores, "
          f"{os.sysconf('SC_PAGE_SIZE') * os.sysconf('SC_PHYS_PAGES') / 2**30:.1f} GiB, "
          f"{platform.platform()}, Python {platform.python_version()}")
    print(f"command: {' '.join(base)} render MESH.ply --shading S --width {width} "
          f"--height {height} -o OUT.png --stats-json S.json (temporary folder {work})")
    try:
        # Warm the kernel cache for every mode (compile memory is not what is measured).
        small = os.path.join(work, "small.ply")
        write_ply(small, *torus(2000))
        modes = set(shadings.split(",")) | {"adaptive"}
        for shading in sorted(modes):
            measure(base + ["render", small, "--shading", shading, "-o",
                            os.path.join(work, "w.png"), "--width", "64", "--height", "48"], work)
        rows = []
        for n in (int(s) for s in sizes.split(",")):
            for with_normals in {"both": (False, True), "with": (True,),
                                 "without": (False,)}[normals]:
                mesh = os.path.join(work, f"torus_{n}_{'n' if with_normals else 'p'}.ply")
                t = time.perf_counter()
                write_ply(mesh, *torus(n, with_normals))
                size = os.path.getsize(mesh)
                print(f"\nmesh: {os.path.basename(mesh)}, {size / MB:.0f} MB, "
                      f"{'with' if with_normals else 'without'} normals "
                      f"(written in {time.perf_counter() - t:.1f} s)")
                modes = shadings.split(",") + (["adaptive"] if n <= adaptive_up_to else [])
                for shading in modes:
                    stats_path = os.path.join(work, "s.json")
                    rss, wall, code, err = measure(
                        base + ["render", mesh, "--shading", shading, "--width", str(width),
                                "--height", str(height), "-o", os.path.join(work, "o.png"),
                                "--stats-json", stats_path], work)
                    timings = {}
                    if code == 0:
                        with open(stats_path) as fh:
                            st = json.load(fh)
                        timings = {k: round(v) for k, v in st["timings_ms"].items()}
                        timings["compile"] = round(st["compile_ms"])
                        tris = st["triangles_in"]
                    else:
                        tris = "-"
                        print(f"  {shading}: FAILED ({code}): {err.strip().splitlines()[-1:]}")
                    row = dict(mesh=os.path.basename(mesh), requested=n, normals=with_normals,
                               triangles=tris, shading=shading, max_rss_mb=round(rss / MB),
                               wall_s=round(wall, 2), code=code, timings_ms=timings)
                    rows.append(row)
                    print(f"  {shading:9s} max RSS {rss / MB:7.0f} MB  wall {wall:6.2f} s  "
                          f"exit {code}  stages ms {timings}")
                    if stages and code == 0:
                        out_json = os.path.join(work, "worker.json")
                        measure([sys.executable, os.path.abspath(__file__), "--worker", mesh,
                                 shading, str(width), str(height), out_json], work)
                        with open(out_json) as fh:
                            rec = json.load(fh)
                        row["stages"] = rec["records"]
                        print(f"    per stage (resident MB: start -> peak -> end; worker max RSS "
                              f"{rec['max_rss_mb']} MB; indented: the pipeline's stages and "
                              "their steps, in the order they ended):")
                        for r in rec["records"]:
                            returned = (f", returns {r['returned_mb']} MB of arrays"
                                        if "returned_mb" in r else "")
                            print(f"      {r['stage']:18s} {r['start_mb']:6d} -> {r['peak_mb']:6d} "
                                  f"-> {r['end_mb']:6d}   (+{r['peak_mb'] - r['start_mb']} MB "
                                  f"peak, {r['ms']:.0f} ms{returned})")
                os.remove(mesh)
        print("\n" + json.dumps(rows))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    if readme is None:
        readme = (width, height) == (1920, 1080) and all(
            str(n) in sizes.split(",") for n, _ in TARGETS)
    if readme:
        from readme_block import write_figures_block

        ctx["duration_s"] = time.perf_counter() - t_run
        table = ["| mesh | triangles | shading | max RSS MB | wall s | exit |",
                 "|---|---:|---|---:|---:|---:|"]
        table += [f"| {r['mesh']} | {r['triangles']} | {r['shading']} | {r['max_rss_mb']} "
                  f"| {r['wall_s']:.2f} | {r['code']} |" for r in rows]
        write_figures_block("bench_memory", ctx, targets(rows),
                            f"`gouraud render` at {width}x{height}, one subprocess per row (max "
                            "RSS from its rusage, wall from spawn to exit):\n\n"
                            + "\n".join(table))


if __name__ == "__main__":
    main()
