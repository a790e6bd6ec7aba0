#!/usr/bin/env python
"""Benchmark the adaptive split against the targets of issue 12 ("The method pays for itself").

    python benchmarks/bench_split.py             # shared meshes + icospheres of 80..81,920 faces
    python benchmarks/bench_split.py --quick     # icospheres of 80..1,280 faces, 3 repeats
    python benchmarks/bench_split.py --mesh suzanne --mesh icosphere_81920 --repeats 15

Targets, at 1920x1080, 2 threads, one directional light (the bare-mesh scene's key light),
auto-framed:
  - split <= 0.5 ms on meshes under 10,000 triangles;
  - split <= 50 ns per input triangle on meshes over 50,000 triangles;
  - adaptive / gouraud <= 1.15, both times being split + prepare + raster + shade.

Method of measurement
---------------------
- Scenes come from gouraud.io.scene.scene_for_mesh (default material, key light, camera framed
  automatically), with_overrides for the size and shading; gouraud.pipeline.render runs them,
  loading the mesh itself each time (as the command line does). Times are the renderer's own
  stage timings, stats["timings_ms"]; "work" = split + prepare + raster + shade (no load, no
  outputs, no compile).
- Every kernel is compiled first (warm-up renders of small icospheres in every mode, with a tiny
  q so every split kernel runs), and each (mesh, mode) gets one untimed render before timing.
- Modes run interleaved, gouraud adaptive phong gouraud adaptive phong ..., `repeats` rounds,
  so slow drift of a shared machine hits all alike; medians are reported, every ratio is of
  medians from the same mesh in the same run. Numba's threads wait passively
  (OMP_WAIT_POLICY=PASSIVE unless set), as bench_shading.py explains.
- Real meshes: every .obj/.ply in the folder GOURAUD_TEST_MESHES names (tests/real_meshes.py;
  default ../shared/meshes from the project root) when it exists. Generated meshes are always run:
  icospheres from scenes/generate_meshes.py written to a temporary folder.

Writes benchmarks/results/split.json and split.md (date, machine, commit, command, the table).
"""
import datetime
import json
import os
import platform
import shlex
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

from gouraud.io.scene import scene_for_mesh, with_overrides  # noqa: E402
from gouraud.pipeline import render  # noqa: E402
from scenes.generate_meshes import icosphere, write_obj  # noqa: E402
from tests.real_meshes import meshes_dir  # noqa: E402

DEFAULT_OUT = os.path.join(PROJECT, "benchmarks", "results")
WORK_STAGES = ("split", "prepare", "raster", "shade")
MODES = ("gouraud", "adaptive", "phong")

SMALL_MESH = 10_000          # triangles: below, the split's absolute target applies
SMALL_SPLIT_MS = 0.5
LARGE_MESH = 50_000          # triangles: above, the per-triangle target applies
LARGE_SPLIT_NS = 50.0
ADAPTIVE_OVER_GOURAUD = 1.15

FULL_LEVELS = (1, 2, 3, 4, 5, 6)     # 80 .. 81,920 faces
QUICK_LEVELS = (1, 2, 3)             # 80 .. 1,280 faces


# ---- The run's context (shared with bench_crossover.py) -------------------------------------

def shared_files(folder=None):
    """Names of the .obj / .ply files in the shared folder (tests/real_meshes.py:
    GOURAUD_TEST_MESHES); [] where it is absent or holds none."""
    folder = meshes_dir() if folder is None else folder
    return (sorted(n for n in os.listdir(folder) if n.lower().endswith((".obj", ".ply")))
            if os.path.isdir(folder) else [])


def shared_meshes(folder=None, only=None):
    """[(name, path)] of every .obj / .ply in the shared folder; where it is absent or holds
    none, the generated stand-ins for them (tests/mesh_generators.py), named by what they are.
    only: file stems to keep."""
    folder = meshes_dir() if folder is None else folder
    names = shared_files(folder)
    if not names:
        from tests.mesh_generators import STAND_IN_FOR, stand_in_path

        return [(STAND_IN_FOR[n], stand_in_path(n)) for n in sorted(STAND_IN_FOR)
                if only is None or os.path.splitext(n)[0] in only]
    return [(os.path.splitext(n)[0], os.path.join(folder, n)) for n in names
            if only is None or os.path.splitext(n)[0] in only]


def write_icospheres(folder, levels):
    """[(name, path)] of icospheres of 20 * 4**k faces for k in levels, written to folder."""
    out = []
    for k in levels:
        name = f"icosphere_{20 * 4 ** k}"
        path = os.path.join(folder, name + ".obj")
        write_obj(path, *icosphere(k), f"unit icosphere, {k} subdivisions")
        out.append((name, path))
    return out


def cpu_model():
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def load_average():
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):
        return None


def git_commit():
    """(commit hash, dirty) of the project, or (None, None) outside a git checkout."""
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=PROJECT, capture_output=True,
                              text=True, check=True).stdout.strip()
        status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                                cwd=PROJECT, capture_output=True, text=True, check=True).stdout
        return head, bool(status.strip())
    except (OSError, subprocess.CalledProcessError):
        return None, None


def run_context(argv, threads):
    """Date, machine, commit and command: the header of every result file."""
    import numba

    commit, dirty = git_commit()
    return dict(date=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                command=shlex.join(argv), commit=commit, dirty=dirty,
                machine=dict(cpu=cpu_model(), cores=os.cpu_count(),
                             platform=platform.platform(), python=platform.python_version(),
                             numba=numba.__version__, numpy=np.__version__),
                threads=threads, omp_wait_policy=os.environ.get("OMP_WAIT_POLICY"),
                load_average_before=load_average())


def command_line(script):
    """The current click command as a shell line: the script, then the options given on the
    command line (in-process callers such as the tests have no sys.argv of their own)."""
    from click.core import ParameterSource

    ctx = click.get_current_context()
    words = [os.path.relpath(os.path.abspath(script), PROJECT)]
    for param in ctx.command.params:
        if ctx.get_parameter_source(param.name) != ParameterSource.COMMANDLINE:
            continue
        flag = param.opts[0]
        value = ctx.params[param.name]
        if getattr(param, "is_flag", False):
            if value:
                words.append(flag)
            elif param.secondary_opts:   # --no-x of an --x/--no-x pair
                words.append(param.secondary_opts[0])
        elif param.multiple:
            for v in value:
                words += [flag, str(v)]
        else:
            words += [flag, str(value)]
    return words


def context_line(ctx):
    m = ctx["machine"]
    commit = "unknown" if ctx["commit"] is None else ctx["commit"][:10] + (
        " (dirty)" if ctx["dirty"] else "")
    return (f"{ctx['date']}; commit {commit}; `{ctx['command']}`; {m['cpu']}, {m['cores']} "
            f"cores, {m['platform']}, Python {m['python']}, Numba {m['numba']}; "
            f"{ctx['threads']} threads, OMP_WAIT_POLICY={ctx['omp_wait_policy']}; load average "
            f"before {ctx['load_average_before']}, after {ctx.get('load_average_after')}")


def set_threads(threads):
    import numba

    n = min(int(threads), numba.config.NUMBA_NUM_THREADS)
    numba.set_num_threads(n)
    return n


def write_atomic(path, text):
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def jsonable(value):
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


# ---- Measuring -------------------------------------------------------------------------------

def work_ms(stats):
    """split + prepare + raster + shade of one render, ms."""
    t = stats["timings_ms"]
    return float(sum(t.get(k, 0.0) for k in WORK_STAGES))


def warm_up(folder, width, height):
    """Compile (or load from Numba's cache) every kernel the timed renders use: each mode on
    icospheres of 80 and 5,120 faces (past the kernels' one-chunk thresholds), and adaptive with
    a tiny q, so that every split kernel (several passes, interior peaks) runs. Returns ms."""
    t = time.perf_counter()
    for _, path in write_icospheres(folder, (1, 4)):
        base = with_overrides(scene_for_mesh(path), width=width, height=height)
        for mode in MODES:
            render(with_overrides(base, shading=mode))
        render(with_overrides(base, shading="adaptive", q=1e-4))
    return (time.perf_counter() - t) * 1e3


def interleaved(scenes, repeats):
    """{label: [stats, ...]} of `repeats` timed rounds over scenes {label: Scene}, one untimed
    render of each first; the last round's images in a second dict."""
    for scene in scenes.values():
        render(scene)
    runs = {label: [] for label in scenes}
    images = {}
    for _ in range(repeats):
        for label, scene in scenes.items():
            result = render(scene)
            runs[label].append(result.stats)
            images[label] = result.image
    return runs, images


def median_stage(runs, stage):
    return float(statistics.median(r["timings_ms"].get(stage, 0.0) for r in runs))


def summarise(name, origin, runs):
    """One table row from {mode: [stats, ...]}."""
    g, a, p = (runs[m] for m in MODES)
    tris = int(a[0]["triangles_in"])
    split_ms = median_stage(a, "split")
    work = {m: float(statistics.median(work_ms(s) for s in runs[m])) for m in MODES}
    row = dict(mesh=name, origin=origin, triangles=tris,
               vertices_added=a[-1].get("vertices_added"),
               triangles_out=a[-1].get("triangles_out"),
               depth_reached=a[-1].get("depth_reached"),
               split_ms=split_ms, split_ns_per_triangle=split_ms * 1e6 / max(tris, 1),
               work_ms=work,
               stages_ms={m: {k: median_stage(runs[m], k) for k in WORK_STAGES} for m in MODES},
               adaptive_over_gouraud=work["adaptive"] / work["gouraud"],
               phong_over_adaptive=work["phong"] / work["adaptive"],
               samples_work_ms={m: [work_ms(s) for s in runs[m]] for m in MODES},
               samples_split_ms=[s["timings_ms"].get("split", 0.0) for s in a],
               split_phases_ms=median_phases(a))
    row["targets"] = judge(row)
    return row


def median_phases(runs):
    """{phase: median ms} of the split's own profile (stats split_phases_ms), None for a phase
    some run could not time."""
    phases = [r.get("split_phases_ms") or {} for r in runs]
    names = list(phases[0]) if phases else []
    return {n: (None if any(p.get(n) is None for p in phases) else
                float(statistics.median(p[n] for p in phases))) for n in names}


def judge(row):
    """{target: True / False / None (does not apply)} for one row."""
    tris = row["triangles"]
    small = row["split_ms"] <= SMALL_SPLIT_MS if tris < SMALL_MESH else None
    large = row["split_ns_per_triangle"] <= LARGE_SPLIT_NS if tris > LARGE_MESH else None
    return dict(split_small=small, split_large=large,
                ratio=row["adaptive_over_gouraud"] <= ADAPTIVE_OVER_GOURAUD)


def measure_mesh(name, path, origin, width, height, repeats):
    base = with_overrides(scene_for_mesh(path), width=width, height=height)
    scenes = {m: with_overrides(base, shading=m) for m in MODES}
    runs, _ = interleaved(scenes, repeats)
    return summarise(name, origin, runs)


# ---- Reporting -------------------------------------------------------------------------------

def _verdict(value):
    return "-" if value is None else ("PASS" if value else "FAIL")


def table(rows):
    lines = ["| mesh | triangles | split ms | ns / input tri | adaptive / gouraud | "
             "phong / adaptive | triangles_out | split target | ratio target |",
             "|---|---:|---:|---:|---:|---:|---:|---|---|"]
    for r in rows:
        t = r["targets"]
        split_verdict = (f"{_verdict(t['split_small'])} (<= {SMALL_SPLIT_MS} ms)"
                         if t["split_small"] is not None else
                         f"{_verdict(t['split_large'])} (<= {LARGE_SPLIT_NS:g} ns/tri)"
                         if t["split_large"] is not None else "-")
        lines.append(f"| {r['mesh']} | {r['triangles']:,} | {r['split_ms']:.2f} | "
                     f"{r['split_ns_per_triangle']:,.0f} | {r['adaptive_over_gouraud']:.2f} | "
                     f"{r['phong_over_adaptive']:.2f} | {r['triangles_out'] or 0:,} | "
                     f"{split_verdict} | {_verdict(t['ratio'])} (<= {ADAPTIVE_OVER_GOURAUD}) |")
    return "\n".join(lines)


def phase_table(rows):
    """Where the split's time goes: its own per-phase profile (README "Stats JSON"
    split_phases_ms), medians; first_pass, working_set and output grow with the input mesh, the
    decisions and pieces with the refinement's work."""
    names = [n for n in (rows[0].get("split_phases_ms") or {})] if rows else []
    if not names:
        return ""
    lines = ["| mesh | triangles | triangles_out | " + " | ".join(names) + " | sum |",
             "|---|---:|---:|" + "---:|" * (len(names) + 1)]
    for r in rows:
        ph = r.get("split_phases_ms") or {}
        cells = ["-" if ph.get(n) is None else f"{ph[n]:.2f}" for n in names]
        total = sum(v for v in ph.values() if v is not None)
        lines.append(f"| {r['mesh']} | {r['triangles']:,} | {r['triangles_out'] or 0:,} | "
                     + " | ".join(cells) + f" | {total:.2f} |")
    return "\n".join(lines)


PHASES_NOTE = ("Where the split's time goes (ms, medians of the same runs; the split's own "
               "profile, stats `split_phases_ms`; the split stage above also holds the "
               "renderer's wrapping of the result):")


def overall(rows):
    """{target: 'PASS' / 'FAIL' / 'NOT MEASURED'} over the rows it applies to."""
    out = {}
    for key in ("split_small", "split_large", "ratio"):
        verdicts = [r["targets"][key] for r in rows if r["targets"][key] is not None]
        out[key] = ("NOT MEASURED" if not verdicts else "PASS" if all(verdicts) else
                    f"FAIL ({verdicts.count(True)} of {len(verdicts)} rows met)")
    return out


def markdown(ctx, rows, settings):
    o = overall(rows)
    return "\n".join([
        "# Adaptive split benchmark", "", context_line(ctx), "",
        f"{settings['width']}x{settings['height']}, {settings['threads']} threads, one "
        f"directional light, auto-framed; medians of {settings['repeats']} interleaved runs; "
        "times in ms from the renderer's stage timings; ratios of split + prepare + raster + "
        "shade.", "", table(rows), "", PHASES_NOTE, "", phase_table(rows), "",
        f"Targets: split <= {SMALL_SPLIT_MS} ms under {SMALL_MESH:,} triangles: "
        f"{o['split_small']}; split <= {LARGE_SPLIT_NS:g} ns per triangle over {LARGE_MESH:,}: "
        f"{o['split_large']}; adaptive / gouraud <= {ADAPTIVE_OVER_GOURAUD}: {o['ratio']}.", ""])


def readme_block(result, name):
    """Write this run's figures block (targets met or missed, the table) into
    benchmarks/README.md (readme_block.py)."""
    from readme_block import write_figures_block

    rows, o = result["rows"], result["overall"]
    met = {k: None if v == "NOT MEASURED" else v == "PASS" for k, v in o.items()}
    targets = [
        (f"split <= {SMALL_SPLIT_MS} ms on meshes under {SMALL_MESH:,} triangles",
         met["split_small"], o["split_small"]),
        (f"split <= {LARGE_SPLIT_NS:g} ns per input triangle on meshes over {LARGE_MESH:,}",
         met["split_large"], o["split_large"]),
        (f"adaptive / gouraud (split + prepare + raster + shade) <= {ADAPTIVE_OVER_GOURAUD}",
         met["ratio"], o["ratio"])]
    s = result["settings"]
    body = (f"{s['width']}x{s['height']}, {s['threads']} threads, one directional light, "
            f"auto-framed; medians of {s['repeats']} interleaved runs.\n\n" + table(rows)
            + "\n\n" + PHASES_NOTE + "\n\n" + phase_table(rows))
    write_figures_block(name, result["context"], targets, body)


def run(meshes, width, height, threads, repeats, out_dir, argv, progress=True):
    """Measure every (name, path, origin) in meshes; write split.json / split.md; return the
    result dict."""
    threads = set_threads(threads)
    ctx = run_context(argv, threads)
    settings = dict(width=width, height=height, threads=threads, repeats=repeats)
    with tempfile.TemporaryDirectory() as tmp:
        ctx["warm_up_ms"] = round(warm_up(tmp, width, height), 1)
    rows = []
    for name, path, origin in meshes:
        rows.append(measure_mesh(name, path, origin, width, height, repeats))
        if progress:
            r = rows[-1]
            click.echo(f"{name:>20} {r['triangles']:>8} tris  split {r['split_ms']:7.2f} ms  "
                       f"adaptive/gouraud {r['adaptive_over_gouraud']:.2f}", err=True)
    ctx["load_average_after"] = load_average()
    result = dict(context=ctx, settings=settings, rows=rows, overall=overall(rows))
    os.makedirs(out_dir, exist_ok=True)
    write_atomic(os.path.join(out_dir, "split.json"), json.dumps(jsonable(result), indent=1))
    md = markdown(ctx, rows, settings)
    write_atomic(os.path.join(out_dir, "split.md"), md)
    return result, md


def select_meshes(tmp, quick, names):
    levels = QUICK_LEVELS if quick else FULL_LEVELS
    generated = [(n, p, "generated") for n, p in write_icospheres(tmp, levels)]
    origin = "shared" if shared_files() else "stand-in"
    shared = [] if quick else [(n, p, origin) for n, p in shared_meshes()]
    chosen = shared + generated
    if names:
        # --mesh may also name an icosphere outside this mode's levels, or a shared mesh in
        # --quick mode.
        extra = [(n, p, "generated") for n, p in write_icospheres(tmp, FULL_LEVELS)]
        pool = {n: (n, p, o) for n, p, o in
                [(n, p, origin) for n, p in shared_meshes()] + extra + chosen}
        unknown = sorted(set(names) - set(pool))
        if unknown:
            raise click.BadParameter(f"unknown mesh {', '.join(unknown)} (known: "
                                     f"{', '.join(sorted(pool))})", param_hint="--mesh")
        chosen = [pool[n] for n in names]
    return chosen


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--quick", is_flag=True, help="Icospheres of 80..1,280 faces only, 3 repeats.")
@click.option("--repeats", type=click.IntRange(min=1), help="Timed rounds (default 7; quick 3).")
@click.option("--width", type=click.IntRange(min=1), default=1920, show_default=True)
@click.option("--height", type=click.IntRange(min=1), default=1080, show_default=True)
@click.option("--threads", type=click.IntRange(min=1), default=2, show_default=True)
@click.option("--mesh", "names", multiple=True, metavar="NAME",
              help="Only this mesh (repeatable): a shared mesh's file stem or icosphere_N.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default=DEFAULT_OUT,
              show_default=True, help="Folder for split.json and split.md.")
@click.option("--readme/--no-readme", default=None,
              help="Write this run's figures block into benchmarks/README.md (default: yes "
                   "when writing to the default --out and measuring the default meshes).")
def main(quick, repeats, width, height, threads, names, out_dir, readme):
    """Time the adaptive split and check issue 12's targets."""
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    repeats = repeats or (3 if quick else 7)
    if not quick and not shared_files():
        click.echo(f"note: GOURAUD_TEST_MESHES={meshes_dir()} holds no meshes; generated "
                   "stand-ins measured instead of the shared meshes", err=True)
    with tempfile.TemporaryDirectory() as tmp:
        meshes = select_meshes(tmp, quick, names)
        result, md = run(meshes, width, height, threads, repeats, out_dir,
                         command_line(__file__))
    if readme is None:
        readme = not names and os.path.abspath(out_dir) == os.path.abspath(DEFAULT_OUT)
    if readme:
        readme_block(result, "bench_split-quick" if quick else "bench_split")
    click.echo(md)
    click.echo(f"wrote {os.path.join(out_dir, 'split.json')} and split.md", err=True)


if __name__ == "__main__":
    main()
