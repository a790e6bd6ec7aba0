#!/usr/bin/env python
"""Wall-clock of the whole `gouraud render` command, as a user sees it: Python start, imports,
kernel cache, load, render, write. Issue 7 targets: warm (kernels cached) under 1.5 s, cold
(empty Numba cache) under 30 s, for the full-resolution bunny at 1920x1080.

    python benchmarks/bench_startup.py [--repeats 9] [--cold-repeats 1] [--mesh PATH]

Method: each run is a fresh subprocess timed from spawn to exit. Cold runs use a new, empty
NUMBA_CACHE_DIR each; warm runs share one cache directory that a cold run filled first (so the
figures do not depend on, or disturb, the kernels cached next to the sources). Then a breakdown:
the renderer's stage timings (--stats-json, medians over the warm runs), what remains for Python
start-up and imports, and the largest imports from `python -X importtime`.
"""
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import click

PROJECT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if PROJECT not in sys.path:
    sys.path.insert(0, PROJECT)

from tests.real_meshes import meshes_dir  # noqa: E402

DEFAULT_MESH = os.path.join(meshes_dir(), "stanford-bunny.obj")  # GOURAUD_TEST_MESHES


def gouraud_command():
    """The installed `gouraud` script, else the module through this interpreter."""
    exe = shutil.which("gouraud")
    return [exe] if exe else [sys.executable, "-m", "gouraud_cli.main"]


def run(cmd, env, cwd):
    """(seconds from spawn to exit, CompletedProcess); raises on a failed render."""
    t = time.perf_counter()
    proc = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True)
    seconds = time.perf_counter() - t
    if proc.returncode != 0:
        raise SystemExit(f"command failed ({proc.returncode}): {' '.join(cmd)}\n{proc.stderr}")
    return seconds, proc


def import_times(stderr):
    """[(self_us, cumulative_us, depth, module)] from -X importtime output (depth 0: imported
    by the program itself)."""
    rows = []
    for line in stderr.splitlines():
        if not line.startswith("import time:") or "self [us]" in line:
            continue
        self_us, cum_us, name = line[len("import time:"):].split("|")
        depth = (len(name) - len(name.lstrip()) - 1) // 2
        rows.append((int(self_us), int(cum_us), depth, name.strip()))
    return rows


def spread(values):
    return f"median {statistics.median(values):.3f} s (min {min(values):.3f}, max {max(values):.3f}, n={len(values)})"


@click.command()
@click.option("--mesh", default=DEFAULT_MESH, show_default=True)
@click.option("--width", type=int, default=1920, show_default=True)
@click.option("--height", type=int, default=1080, show_default=True)
@click.option("--shading", default="gouraud", show_default=True)
@click.option("--repeats", type=click.IntRange(min=1), default=9, show_default=True,
              help="Warm runs.")
@click.option("--cold-repeats", type=click.IntRange(min=0), default=1, show_default=True,
              help="Cold runs (each compiles every kernel: 15-40 s on 2 cores).")
@click.option("--top", type=int, default=12, show_default=True, help="Imports listed.")
def main(mesh, width, height, shading, repeats, cold_repeats, top):
    if mesh == DEFAULT_MESH and not os.path.isfile(mesh):
        from tests.mesh_generators import stand_in_path

        mesh = stand_in_path("stanford-bunny.obj")  # its generated stand-in
        print(f"note: {DEFAULT_MESH} not found (GOURAUD_TEST_MESHES); timing {mesh} instead")
    if not os.path.isfile(mesh):
        raise SystemExit(f"{mesh}: not found")
    work = tempfile.mkdtemp(prefix="bench-startup-")
    cache = os.path.join(work, "numba-cache")
    base = gouraud_command()
    args = ["render", os.path.abspath(mesh), "--width", str(width), "--height", str(height),
            "--shading", shading, "-o", os.path.join(work, "out.png"),
            "--stats-json", os.path.join(work, "stats.json")]
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    print(f"machine: {platform.node()}, {os.cpu_count()} cores, {platform.platform()}, "
          f"Python {platform.python_version()}; load average "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"command: NUMBA_CACHE_DIR=<dir> {' '.join(base + args)}")

    # Cold: an empty cache each time; the last one leaves the cache the warm runs use.
    cold = []
    for i in range(max(cold_repeats, 1)):
        shutil.rmtree(cache, ignore_errors=True)
        seconds, _ = run(base + args, env, work)
        if i < cold_repeats:
            cold.append(seconds)
    if cold:
        print(f"cold (empty NUMBA_CACHE_DIR): {spread(cold)}  [target < 30 s]")

    warm, stats = [], []
    for _ in range(repeats):
        seconds, _ = run(base + args, env, work)
        warm.append(seconds)
        with open(os.path.join(work, "stats.json")) as fh:
            stats.append(json.load(fh))
    print(f"warm (kernels cached): {spread(warm)}  [target < 1.5 s]")

    # Where the time goes: the renderer's own stage timings, and the rest.
    stages = {k: statistics.median(s["timings_ms"][k] for s in stats)
              for k in stats[0]["timings_ms"]}
    compile_ms = statistics.median(s["compile_ms"] for s in stats)
    print("\nbreakdown of a warm run (medians, ms):")
    for k in ("load", "prepare", "split", "raster", "shade", "write"):
        if k in stages:
            print(f"  {k:10s} {stages[k]:8.1f}")
    print(f"  {'kernels':10s} {compile_ms:8.1f}   (compile/cache: loading the cached kernels)")
    accounted = stages["total"] + compile_ms
    print(f"  {'rest':10s} {statistics.median(warm) * 1e3 - accounted:8.1f}   (Python start-up, "
          "imports, scene set-up, CLI; wall median minus the above)")

    # Imports, from one more warm run under -X importtime.
    script = base[1:] if base[0] == sys.executable else base  # the gouraud script is Python
    _, proc = run([sys.executable, "-X", "importtime", *script] + args, env, work)
    rows = import_times(proc.stderr)
    top_level = [r for r in rows if r[2] == 0]
    print(f"\nimports (python -X importtime, one warm run): {sum(r[1] for r in top_level) / 1e3:.0f} ms "
          f"in {len(rows)} modules; largest top-level imports (cumulative ms):")
    for self_us, cum_us, _, name in sorted(top_level, key=lambda r: -r[1])[:top]:
        print(f"  {cum_us / 1e3:8.1f}  {name}")
    print("largest single modules (self ms):")
    for self_us, cum_us, _, name in sorted(rows, key=lambda r: -r[0])[:top]:
        print(f"  {self_us / 1e3:8.1f}  {name}")
    heavy = [m for m in ("trimesh", "scipy", "OpenImageIO", "numba") if any(r[3] == m for r in rows)]
    print(f"heavy packages imported: {', '.join(heavy) or 'none'}")
    shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
