#!/usr/bin/env python
"""Benchmark every shading method against the Phong reference: time per stage and image error.

    python benchmarks/bench_shading.py            # quick (duration: benchmarks/README.md's block)
    python benchmarks/bench_shading.py --full     # every sweep (long: tens of minutes)
    python benchmarks/bench_shading.py --tiny     # seconds; what the test suite runs

Method of measurement
---------------------
- Kernels are compiled first (warm_up per mode, timed apart and written to the header), and every
  (case, method) gets one untimed render of its own before timing, so no compile time, first-touch
  allocation or file I/O is in a render time. Meshes are loaded once per case (load_world) and
  passed in; the "load" stage is therefore ~0.
- Each case renders its methods interleaved, A B C A B C ..., `repeats` rounds, so slow drift of
  the machine (clock, cache, other load) hits every method alike. Times are the renderer's own
  per-stage timings (perf_counter inside `render`); reported as median, quartiles and min/max.
- "uniform" is Gouraud on the mesh subdivided 1-to-4 k times (gouraud.geometry.subdivide), k chosen so the
  triangle count is closest to what the default adaptive split produced in the same case. The
  subdivision is view-independent preprocessing: its time is reported as preprocess_ms and is NOT
  in the uniform method's render times.
- Numba's OpenMP threading layer spins while its threads wait (libgomp's default, "active"). On
  a machine shared with other processes a spinning thread takes the core the working one needs:
  measured here with another process busy on 1 of 2 cores, a 64x48 gouraud render took 36 ms with
  2 threads and 0.4 ms with 1, and 0.4 ms with 2 threads under OMP_WAIT_POLICY=passive. So the
  benchmark sets OMP_WAIT_POLICY=passive unless --omp-wait-policy (or the environment) says
  otherwise; the header records the policy and the threading layer used.
- Errors are against a Phong render of the same scene (gouraud.metrics.image_errors; highlight
  mask: Phong's specular term > metrics.HIGHLIGHT_LEVEL). FLIP costs ~3 s per 1920x1080 image, so
  it is computed only up to --flip-max-pixels pixels (quick: 250,000; full: every case) and is
  null above that. Every ratio (speed-up, target checks) compares medians from the same case of
  the same run.

Outputs in --out: results.jsonl (a header record, then one record per case and method),
results.md (table + target report), plots/*.png (matplotlib, Agg).
"""
import dataclasses
import datetime
import gc
import io
import json
import math
import os
import platform
import shlex
import sys
import time

import click
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
PROJECT = os.path.dirname(HERE)
for _path in (PROJECT, HERE):
    if _path not in sys.path:
        sys.path.insert(0, _path)

from gouraud import metrics  # noqa: E402
from gouraud.compare import without_specular  # noqa: E402
from gouraud.pipeline import load_world, render  # noqa: E402
from gouraud.warmup import warm_up  # noqa: E402
from gouraud.io.scene import load_scene, scene_for_mesh, with_overrides  # noqa: E402
from gouraud.modes import SHADING_MODES  # noqa: E402
from gouraud.world import with_edge_table  # noqa: E402
from gouraud.geometry.subdivide import uniform_subdivide  # noqa: E402
from gouraud.io.atomic import write_bytes, write_text  # noqa: E402
from tests.mesh_generators import STAND_IN_FOR, mesh_or_stand_in  # noqa: E402
from tests.real_meshes import mesh_path, meshes_dir  # noqa: E402
from plot_common import (pareto_front as _pareto_front, text_overlaps,  # noqa: E402, F401
                         texts_outside, tidy_log_axes)
from readme_block import write_figures_block  # noqa: E402
from bench_split import run_context  # noqa: E402

SCENES = os.path.join(PROJECT, "scenes")
SHARED_MESHES = meshes_dir()  # GOURAUD_TEST_MESHES, default ../shared/meshes
SHARED_MESH_FILES = ("cube_compressed.obj", "cylinder.obj", "suzanne.obj", "spot.obj",
                     "teapot.obj", "bunny.ply", "stanford-bunny.obj")
DEFAULT_OUT = os.path.join(PROJECT, "benchmarks", "results")
STAGES = ("load", "split", "prepare", "raster", "shade", "total")
HYBRID = "hybrid" in SHADING_MODES

# Targets of the issue, and the band counted as "near 1" for a log-log slope.
TARGET_ADAPTIVE_VS_GOURAUD = 1.25
TARGET_PHONG_OVER_ADAPTIVE = 2.0
TARGET_HIGHLIGHT_RATIO = 0.3
TARGET_SMALL_MESH = 10_000
TARGET_PIXELS = 1920 * 1080
SLOPE_BAND = (0.8, 1.2)


# ---- What to run ----------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Method:
    """One measured configuration. q / max_depth None: the scene's q and highlight's default
    depth. uniform: Gouraud on the mesh subdivided to the default adaptive's triangle count."""
    label: str
    shading: str
    q: float | None = None
    max_depth: int | None = None
    uniform: bool = False


@dataclasses.dataclass(frozen=True)
class Case:
    """One scene at one resolution, shininess and thread count, rendered by every method.
    source: a scene file or a mesh file; sphere_levels: replace the mesh by the scene's unit
    sphere subdivided that many times and projected onto the sphere (a generated mesh)."""
    sweep: str
    mesh: str
    source: str
    width: int
    height: int
    methods: tuple
    shininess: float | None = None
    threads: int | None = None
    sphere_levels: int | None = None

    @property
    def key(self):
        n = "scene" if self.shininess is None else f"{self.shininess:g}"
        t = "all" if self.threads is None else self.threads
        return f"{self.sweep}:{self.mesh}@{self.width}x{self.height},n={n},threads={t}"


FLAT = Method("flat", "flat")
GOURAUD = Method("gouraud", "gouraud")
PAPER = Method("paper", "paper")
ADAPTIVE = Method("adaptive", "adaptive")
PHONG = Method("phong", "phong")
UNIFORM = Method("uniform", "gouraud", uniform=True)


def adaptive_variant(q=None, depth=None):
    parts = ([f"q={q:g}"] if q is not None else []) + ([f"d={depth}"] if depth is not None else [])
    return Method(" ".join(["adaptive"] + parts), "adaptive", q, depth)


def base_methods(*extra):
    hybrid = (Method("hybrid", "hybrid"),) if HYBRID else ()
    return (FLAT, GOURAUD, PAPER, ADAPTIVE) + tuple(extra) + (PHONG, UNIFORM) + hybrid


def _shared(name):
    """The shared mesh `name` (GOURAUD_TEST_MESHES), else its generated stand-in
    (tests/mesh_generators.py), so every target is measured on a lone clone too."""
    return mesh_or_stand_in(name)[0]


def _scene_file(name):
    return os.path.join(SCENES, name)


SPHERE_SCENE = _scene_file("lowpoly_sphere.toml")


def _spheres(levels, width, height, methods, sweep="triangles"):
    return [Case(sweep, f"sphere_{120 * 4 ** k}", SPHERE_SCENE, width, height, methods,
                 sphere_levels=k) for k in levels]


def _shared_cases(sweep, width, height, methods, names=SHARED_MESH_FILES, **kw):
    return [Case(sweep, os.path.splitext(n)[0] if mesh_path(n) else STAND_IN_FOR[n], _shared(n),
                 width, height, methods, **kw) for n in names]


def config_tiny():
    m = base_methods(adaptive_variant(q=0.05))
    lean = (GOURAUD, ADAPTIVE, PHONG)
    cases = [Case("meshes", "lowpoly_sphere", SPHERE_SCENE, 64, 48, m),
             Case("threads", "lowpoly_sphere", SPHERE_SCENE, 64, 48, lean, threads=1)]
    cases += [Case("resolution", "lowpoly_sphere", SPHERE_SCENE, w, h, lean)
              for w, h in ((48, 32), (64, 48), (96, 72))]
    cases += _spheres((0, 1, 2), 64, 48, (GOURAUD, ADAPTIVE, PHONG, UNIFORM))
    return dict(name="tiny", repeats=2, flip_max_pixels=None, cases=cases)


def config_quick():
    m = base_methods()
    cases = [Case("meshes", "lowpoly_sphere", SPHERE_SCENE, 1920, 1080, m)]
    cases += _shared_cases("meshes", 1920, 1080, m)
    cases += [Case("resolution", "lowpoly_sphere", SPHERE_SCENE, w, h, m)
              for w, h in ((256, 256), (640, 360), (1280, 720), (1920, 1080))]
    cases += _spheres(range(1, 6), 640, 360, m)
    params = (ADAPTIVE,) + tuple(adaptive_variant(q, d) for q, d in
                                 ((0.005, None), (0.05, None), (None, 1), (None, 2)))
    cases.append(Case("adaptive-params", "lowpoly_sphere", SPHERE_SCENE, 1280, 720,
                      (GOURAUD, PHONG) + params))
    return dict(name="quick", repeats=5, flip_max_pixels=250_000, cases=cases)


def config_full():
    m = base_methods(adaptive_variant(q=0.05), adaptive_variant(depth=2))
    hd = (1920, 1080)
    cases = [Case("meshes", os.path.splitext(s)[0], _scene_file(s), *hd, m)
             for s in ("lowpoly_sphere.toml", "torus.toml", "shapes.toml")]
    cases.append(Case("meshes", "sphere_smooth",
                      os.path.join(SCENES, "meshes", "sphere_smooth.obj"), *hd, m))
    cases += _shared_cases("meshes", *hd, m)
    cases += _spheres(range(0, 8), *hd, m)          # 120 .. 1,966,080 triangles
    resolutions = ((256, 256), (640, 480), (1280, 720), (1920, 1080), (2560, 1440), (3840, 2160))
    for mesh_case in ([Case("resolution", "lowpoly_sphere", SPHERE_SCENE, 0, 0, m)]
                      + _shared_cases("resolution", 0, 0, m, names=("teapot.obj",))
                      + _spheres((5,), 0, 0, m, sweep="resolution")):
        cases += [dataclasses.replace(mesh_case, width=w, height=h) for w, h in resolutions]
    for n in (8, 32, 128, 512, 2048):
        cases.append(Case("shininess", "lowpoly_sphere", SPHERE_SCENE, *hd, m, shininess=n))
        cases += _shared_cases("shininess", *hd, m, names=("spot.obj", "teapot.obj"), shininess=n)
    for threads in (1, None):
        cases += _shared_cases("threads", *hd, m, names=("teapot.obj", "stanford-bunny.obj"),
                               threads=threads)
        cases += [dataclasses.replace(c, threads=threads)
                  for c in _spheres((6,), *hd, m, sweep="threads")]
    params = (ADAPTIVE,) + tuple(adaptive_variant(q, d) for q in (0.005, 0.01, 0.02, 0.05, 0.1)
                                 for d in (1, 2, 4, 6))
    cases.append(Case("adaptive-params", "lowpoly_sphere", SPHERE_SCENE, *hd,
                      (GOURAUD, PHONG) + params))
    cases += _shared_cases("adaptive-params", *hd, (GOURAUD, PHONG) + params,
                           names=("teapot.obj",))
    return dict(name="full", repeats=5, flip_max_pixels=None, cases=cases)


CONFIGS = dict(tiny=config_tiny, quick=config_quick, full=config_full)


# ---- Building scenes and meshes -------------------------------------------------------------

def _base_scene(case):
    if case.source.endswith(".toml"):
        scene = load_scene(case.source)
    else:
        scene = scene_for_mesh(case.source)
    scene = with_overrides(scene, width=case.width, height=case.height)
    if case.shininess is not None:
        replace = dataclasses.replace
        scene = replace(scene, objects=tuple(
            replace(o, material=replace(o.material, shininess=case.shininess))
            for o in scene.objects))
    return scene


def _sphere_world(world, levels):
    """The unit sphere mesh subdivided `levels` times, every vertex pushed onto the sphere with
    the radial normal (a finer sphere, not a finer polyhedron)."""
    fine, _ = uniform_subdivide(world, len(world.faces) * 4 ** levels)
    unit = fine.positions / np.linalg.norm(fine.positions, axis=1, keepdims=True)
    return fine._replace(positions=unit, normals=unit.copy())


class Worlds:
    """Meshes loaded (or generated) once per run: loading is file I/O, never timed."""

    def __init__(self):
        self._cache = {}

    def get(self, case, scene):
        key = (case.source, case.sphere_levels)
        if key not in self._cache:
            warnings = []
            world = load_world(scene, warnings)
            if case.sphere_levels is not None:
                world = _sphere_world(world, case.sphere_levels)
            # Edge table: view-independent preprocessing, built at load like the mesh.
            self._cache[key] = with_edge_table(world)
        return self._cache[key]


def _method_scene(scene, method):
    return with_overrides(scene, shading=method.shading, q=method.q, max_depth=method.max_depth)


def _mesh_origin(case):
    if case.sphere_levels is not None:
        return "generated"
    if case.source.startswith(SHARED_MESHES):
        return "shared"
    return "repo" if case.source.startswith(PROJECT) else "stand-in"


def _shininess(scene):
    values = sorted({o.material.shininess for o in scene.objects})
    return values[0] if len(values) == 1 else values


# ---- Measuring ------------------------------------------------------------------------------

def _spread(values):
    v = np.asarray(values, np.float64)
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return dict(median=float(med), q1=float(q1), q3=float(q3), min=float(v.min()),
                max=float(v.max()))


STANDARD_STATS = {"shading", "width", "height", "triangles_in", "triangles_rasterized",
                  "pixels_covered", "camera", "timings_ms"}


def run_case(case, repeats, flip_max_pixels, worlds, tick=lambda: None):
    """Records (list of dicts) for one case: every method's timings and errors against Phong."""
    import numba

    numba.set_num_threads(case.threads or numba.config.NUMBA_NUM_THREADS)
    scene = _base_scene(case)
    world = worlds.get(case, scene)
    with_flip = flip_max_pixels is None or case.width * case.height <= flip_max_pixels

    # Reference: Phong, and Phong with ks = 0 for the specular term (metrics module notes).
    phong_scene = with_overrides(scene, shading="phong")
    reference = render(phong_scene, world=world).image
    reference_ks0 = render(without_specular(phong_scene), world=world).image

    # One untimed render per method (warm), which also gives its image for the errors.
    runs = []
    adaptive_faces = None
    for method in case.methods:
        run = dict(method=method, scene=_method_scene(scene, method), world=world,
                   preprocess_ms=None, params=dict(q=method.q, max_depth=method.max_depth))
        if method.uniform:
            if adaptive_faces is None:
                raise ValueError(f"{case.key}: 'uniform' needs the default 'adaptive' before it")
            t = time.perf_counter()
            run["world"], k = uniform_subdivide(world, adaptive_faces)
            run["preprocess_ms"] = (time.perf_counter() - t) * 1e3
            run["params"].update(subdivision_levels=k, target_triangles=adaptive_faces)
        result = render(run["scene"], world=run["world"])
        if method == ADAPTIVE:
            adaptive_faces = len(result.extras["world"].faces)
        run["triangles_rendered"] = len(result.extras["world"].faces)
        run["stats"] = {k: v for k, v in result.stats.items() if k not in STANDARD_STATS}
        run["triangles_rasterized"] = result.stats["triangles_rasterized"]
        run["errors"] = metrics.image_errors(result.image, reference, reference_ks0,
                                             with_flip=with_flip)
        run["times"] = {s: [] for s in STAGES}
        runs.append(run)
        del result
        tick()

    # Timed rounds, interleaved.
    for _ in range(repeats):
        gc.collect()
        for run in runs:
            timings = render(run["scene"], world=run["world"]).stats["timings_ms"]
            for s in STAGES:
                run["times"][s].append(timings[s])
            tick()

    phong_ms = None
    for run in runs:
        run["timings_ms"] = {s: _spread(v) for s, v in run["times"].items()}
        if run["method"] == PHONG:
            phong_ms = run["timings_ms"]["total"]["median"]
    records = []
    for run in runs:
        total = run["timings_ms"]["total"]["median"]
        records.append(dict(
            record="run", case=case.key, sweep=case.sweep, method=run["method"].label,
            shading=run["method"].shading, params=run["params"], mesh=case.mesh,
            mesh_origin=_mesh_origin(case), triangles_in=len(world.faces),
            triangles_rendered=run["triangles_rendered"],
            triangles_rasterized=run["triangles_rasterized"], width=case.width,
            height=case.height, pixels=case.width * case.height,
            threads=numba.get_num_threads(), shininess=_shininess(scene), repeats=repeats,
            timings_ms=run["timings_ms"], preprocess_ms=run["preprocess_ms"],
            speedup_vs_phong=(phong_ms / total if phong_ms and total > 0 else None),
            errors={k: metrics.json_number(v) for k, v in run["errors"].items()},
            split_stats=_jsonable(run["stats"])))
    return records


def _jsonable(value):
    """Plain JSON types (numpy scalars and arrays converted, non-finite floats -> null)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return metrics.json_number(value)
    return value


def compile_kernels(cases):
    """warm_up every shading mode the cases use, once; {mode: ms} (compile or cache load)."""
    modes = dict.fromkeys(m.shading for c in cases for m in c.methods)
    modes["phong"] = None
    scene = load_scene(SPHERE_SCENE)
    return {mode: round(warm_up(with_overrides(scene, shading=mode)), 1) for mode in modes}


def _load_average():
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):  # not on every platform
        return None


def _threading_layer():
    import numba

    try:
        return numba.threading_layer()
    except ValueError:  # no parallel kernel has run yet
        return None


def header(config, compile_ms, argv, load_before):
    import numba

    return dict(record="header", date=datetime.datetime.now(datetime.timezone.utc).isoformat(),
                command=shlex.join(argv), config=config["name"], repeats=config["repeats"],
                flip_max_pixels=config["flip_max_pixels"],
                highlight_level=metrics.HIGHLIGHT_LEVEL, hybrid_available=HYBRID,
                compile_ms=compile_ms, threading_layer=_threading_layer(),
                omp_wait_policy=os.environ.get("OMP_WAIT_POLICY"),
                # Other processes on the machine stall parallel kernels (a prange region waits
                # for its slowest thread); 1/5/15-minute load averages before and after the run
                # (after includes this run's own load).
                load_average_before=load_before, load_average_after=_load_average(),
                machine=dict(platform=platform.platform(), processor=platform.processor(),
                             machine=platform.machine(), cpu_count=os.cpu_count(),
                             numba_threads_available=numba.config.NUMBA_NUM_THREADS,
                             python=platform.python_version(), numba=numba.__version__,
                             numpy=np.__version__),
                notes=["times exclude compiling and file I/O (warm_up + one untimed render "
                       "per case and method; meshes loaded once)",
                       "methods interleaved per round; median, quartiles, min/max of repeats",
                       "uniform: gouraud on the mesh subdivided to the default adaptive's "
                       "triangle count; subdivision time in preprocess_ms, not in render times",
                       f"highlight mask: Phong specular luminance > {metrics.HIGHLIGHT_LEVEL}",
                       "psnr null: identical images (infinite PSNR); other nulls: undefined "
                       "(no highlight) or not computed (flip above flip_max_pixels)"])


def run_benchmark(config, out_dir, argv=None, plots=True, progress=True, readme=None):
    """Run every case of `config`, write results.jsonl, results.md and plots to out_dir, print
    the target report; with readme (a path), also write this run's figures block there
    (readme_block.py). Returns (header, records)."""
    import numba

    started = time.perf_counter()
    context = run_context(argv or sys.argv, numba.get_num_threads())
    os.makedirs(out_dir, exist_ok=True)
    cases = config["cases"]
    threads_before = numba.get_num_threads()
    load_before = _load_average()
    compile_ms = compile_kernels(cases)
    worlds = Worlds()
    records = []
    total_renders = sum(len(c.methods) * (config["repeats"] + 1) for c in cases)
    bar = _progress_bar(total_renders, progress)
    try:
        for case in cases:
            bar.set_description(case.key[:60])
            records += run_case(case, config["repeats"], config["flip_max_pixels"], worlds,
                                tick=lambda: bar.update(1))
    finally:
        bar.close()
        numba.set_num_threads(threads_before)
    head = header(config, compile_ms, argv or sys.argv, load_before)
    write_text(os.path.join(out_dir, "results.jsonl"),
               "".join(json.dumps(_jsonable(rec), allow_nan=False) + "\n"
                       for rec in [head] + records))
    verdicts = []
    report = target_report(records, verdicts)
    before = head["load_average_before"]
    if before and before[0] > 0.5:
        # Only the load before the run says something about other processes; the load after
        # includes this benchmark's own threads.
        report += (f"note: 1-minute load average {before[0]} before the run: other processes "
                   "were running, multi-thread times may be inflated and noisy\n")
    write_text(os.path.join(out_dir, "results.md"), markdown(head, records, report))
    if plots:
        make_plots(records, os.path.join(out_dir, "plots"))
    if readme:
        context["duration_s"] = time.perf_counter() - started
        write_figures_block(f"bench_shading-{config['name']}", context, verdicts,
                            readme_body(records), readme=readme)
    print(report)
    return head, records


def readme_body(records):
    """The README block's table: per case of the meshes sweep, each method's median total ms
    and highlight RMSE against phong."""
    cases = {k: v for k, v in _by_case(records).items()
             if next(iter(v.values()))["sweep"] == "meshes"}
    if not cases:
        return ""
    methods = list(dict.fromkeys(r["method"] for v in cases.values() for r in v.values()))
    first = next(iter(next(iter(cases.values())).values()))
    lines = [f"{first['width']}x{first['height']}, median total ms per render (no compile, no "
             "I/O) / highlight RMSE against phong (- : no highlight):", "",
             "| case | tris | " + " | ".join(methods) + " |",
             "|---|---:|" + "---:|" * len(methods)]
    for key, by_method in cases.items():
        cells = []
        for m in methods:
            r = by_method.get(m)
            cells.append("" if r is None else
                         f"{_total(r):.1f} / {_fmt(r['errors']['highlight_rmse'], '.3f')}")
        tris = next(iter(by_method.values()))["triangles_in"]
        lines.append(f"| {_short(key)} | {tris} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


class _NoBar:
    def set_description(self, text):
        pass

    def update(self, n):
        pass

    def close(self):
        pass


def _progress_bar(total, enabled):
    if not enabled:
        return _NoBar()
    try:
        from tqdm import tqdm
    except ImportError:
        return _NoBar()
    # disable=None: no bar when stderr is not a terminal (logs, CI).
    return tqdm(total=total, unit="render", disable=None, leave=False)


# ---- Analysis -------------------------------------------------------------------------------

def _total(rec):
    return rec["timings_ms"]["total"]["median"]


def _by_case(records):
    cases = {}
    for rec in records:
        cases.setdefault(rec["case"], {})[rec["method"]] = rec
    return cases


def fit_slope(xs, ys):
    """Least-squares slope of log10(y) against log10(x); None with fewer than two sizes."""
    xs, ys = np.asarray(xs, np.float64), np.asarray(ys, np.float64)
    if len(np.unique(xs)) < 2:
        return None
    return float(np.polyfit(np.log10(xs), np.log10(ys), 1)[0])


def scaling_series(records, sweep, x_key):
    """{(mesh, method): (xs, times)} over a sweep's cases at all threads, scene shininess."""
    series = {}
    for rec in records:
        if rec["sweep"] == sweep:
            group = rec["mesh"] if sweep == "resolution" else f"{rec['width']}x{rec['height']}"
            xs, ts = series.setdefault((group, rec["method"]), ([], []))
            xs.append(rec[x_key])
            ts.append(_total(rec))
    return series


def _short(key):
    # Plot labels: drop the parts that are the default (scene shininess, all threads).
    return key.replace(",n=scene", "").replace(",threads=all", "")


def _fmt(v, spec=".3g"):
    return "-" if v is None else format(v, spec)


def target_report(records, verdicts_out=None):
    """The issue's targets checked on this run's records, as text. verdicts_out: a list that
    gets one (description, met: True / False / None, detail) per target, for the README block."""
    lines = ["Targets (every ratio from medians measured in this run, same case):"]
    cases = _by_case(records)
    summary = verdicts_out if verdicts_out is not None else []

    lines.append(f"1. adaptive total <= {TARGET_ADAPTIVE_VS_GOURAUD} x gouraud at 1920x1080 on "
                 "every shared mesh (its generated stand-in where GOURAUD_TEST_MESHES is "
                 "absent):")
    verdicts = []
    for key, by_method in cases.items():
        g, a = by_method.get("gouraud"), by_method.get("adaptive")
        if not (g and a) or g["sweep"] != "meshes" \
                or g["mesh_origin"] not in ("shared", "stand-in") \
                or (g["width"], g["height"]) != (1920, 1080):
            continue
        ratio = _total(a) / _total(g)
        ok = ratio <= TARGET_ADAPTIVE_VS_GOURAUD
        verdicts.append(ok)
        lines.append(f"   {g['mesh']:<18} {g['triangles_in']:>8} tris: adaptive {_total(a):8.1f} ms"
                     f" / gouraud {_total(g):7.1f} ms = {ratio:5.2f}x  {'PASS' if ok else 'FAIL'}")
    lines.append(_overall(verdicts, "no shared mesh at 1920x1080 in this run "
                                    "(--tiny?)"))
    summary.append(_verdict(f"1. adaptive total <= {TARGET_ADAPTIVE_VS_GOURAUD} x gouraud at "
                            "1920x1080 on every shared mesh", verdicts))

    lines.append(f"2. phong / adaptive >= {TARGET_PHONG_OVER_ADAPTIVE} at >= 1920x1080 on meshes "
                 f"< {TARGET_SMALL_MESH} triangles, with adaptive highlight RMSE <= "
                 f"{TARGET_HIGHLIGHT_RATIO} x gouraud's:")
    verdicts = []
    for key, by_method in cases.items():
        g, a, p = by_method.get("gouraud"), by_method.get("adaptive"), by_method.get("phong")
        if not (g and a and p) or g["pixels"] < TARGET_PIXELS \
                or g["triangles_in"] >= TARGET_SMALL_MESH:
            continue
        speed = _total(p) / _total(a)
        hg, ha = g["errors"]["highlight_rmse"], a["errors"]["highlight_rmse"]
        hl = ha / hg if (hg and ha is not None) else None
        ok_speed = speed >= TARGET_PHONG_OVER_ADAPTIVE
        ok_hl = hl is not None and hl <= TARGET_HIGHLIGHT_RATIO
        verdicts.append(ok_speed and ok_hl)
        lines.append(f"   {key:<58} phong/adaptive {speed:5.2f}x ({'ok' if ok_speed else 'no'}),"
                     f" hl RMSE adaptive/gouraud {_fmt(hl, '.3f')} "
                     f"({'ok' if ok_hl else 'no' if hl is not None else 'no highlight'})"
                     f"  {'PASS' if ok_speed and ok_hl else 'FAIL'}")
    lines.append(_overall(verdicts, "no qualifying case in this run"))
    summary.append(_verdict(f"2. phong / adaptive >= {TARGET_PHONG_OVER_ADAPTIVE} at >= "
                            f"1920x1080 on meshes < {TARGET_SMALL_MESH} triangles, adaptive "
                            f"highlight RMSE <= {TARGET_HIGHLIGHT_RATIO} x gouraud's", verdicts))

    slope_verdicts = []
    lines.append(f"3. log-log slopes near 1 (band {SLOPE_BAND[0]}..{SLOPE_BAND[1]}, judged on "
                 "top3); 'all' fits every size, 'top3' the three largest (fixed per-frame costs "
                 "flatten the low end):")
    for sweep, x_key, what in (("triangles", "triangles_in", "time vs triangles"),
                               ("resolution", "pixels", "time vs pixels")):
        series = scaling_series(records, sweep, x_key)
        if not series:
            lines.append(f"   {what}: not measured in this run")
        for (group, method), (xs, ts) in sorted(series.items()):
            order = np.argsort(xs)
            xs_sorted, ts_sorted = np.asarray(xs)[order], np.asarray(ts)[order]
            s_all = fit_slope(xs_sorted, ts_sorted)
            s_top = fit_slope(xs_sorted[-3:], ts_sorted[-3:])
            near = s_top is not None and SLOPE_BAND[0] <= s_top <= SLOPE_BAND[1]
            slope_verdicts.append(near)
            lines.append(f"   {what:<17} [{group}] {method:<16} all {_fmt(s_all, '5.2f')}  "
                         f"top3 {_fmt(s_top, '5.2f')}  over {min(xs):.3g}..{max(xs):.3g}"
                         f"  {'near 1' if near else 'not near 1'}")
    summary.append(_verdict(f"3. log-log slopes of time against triangles and pixels within "
                            f"{SLOPE_BAND[0]}..{SLOPE_BAND[1]} (three largest sizes)",
                            slope_verdicts, unit="series"))
    return "\n".join(lines) + "\n"


def _verdict(description, verdicts, unit="cases"):
    """(description, met, detail) for the README block: met when every case meets it, None
    when nothing was measured."""
    if not verdicts:
        return description, None, "nothing measured in this run"
    return description, all(verdicts), f"{sum(verdicts)}/{len(verdicts)} {unit} meet it"


def _overall(verdicts, missing):
    if not verdicts:
        return f"   overall: NOT MEASURED ({missing})"
    return (f"   overall: {'PASS' if all(verdicts) else 'FAIL'} "
            f"({sum(verdicts)}/{len(verdicts)} cases meet it)")


def markdown(head, records, report):
    """results.md: machine line, one table row per record, the target report."""
    m = head["machine"]
    out = [f"# Shading benchmark ({head['config']})", "",
           f"{head['date']}; `{head['command']}`; {m['platform']}, {m['cpu_count']} CPUs, "
           f"Python {m['python']}, Numba {m['numba']}, NumPy {m['numpy']}; {head['repeats']} "
           f"repeats, interleaved; times in ms, median [q1-q3] of the renderer's own timings, "
           f"no compile or I/O; errors against Phong (highlight mask: specular > "
           f"{head['highlight_level']}). Compile/cache-load ms per mode: "
           + ", ".join(f"{k} {v:g}" for k, v in head["compile_ms"].items()), "",
           "| case | method | tris in | tris rendered | total ms | split | raster | shade "
           "| vs phong | RMSE | PSNR dB | max abs | HL RMSE | peak | FLIP |",
           "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in records:
        t, e = r["timings_ms"], r["errors"]
        extra = ""
        if r["preprocess_ms"] is not None:
            extra = f" (k={r['params']['subdivision_levels']}, +{r['preprocess_ms']:.0f} ms pre)"
        out.append(
            f"| {r['case']} | {r['method']}{extra} | {r['triangles_in']} | "
            f"{r['triangles_rendered']} | {t['total']['median']:.1f} [{t['total']['q1']:.1f}-"
            f"{t['total']['q3']:.1f}] | {t['split']['median']:.1f} | {t['raster']['median']:.1f} | "
            f"{t['shade']['median']:.1f} | {_fmt(r['speedup_vs_phong'], '.2f')} | "
            f"{_fmt(e['rmse'], '.4f')} | {_fmt(e['psnr'], '.1f')} | {_fmt(e['max_abs'], '.3f')} | "
            f"{_fmt(e['highlight_rmse'], '.4f')} | {_fmt(e['peak_recovery'], '.2f')} | "
            f"{_fmt(e['flip'], '.4f')} |")
    out += ["", "```", report.rstrip(), "```", ""]
    return "\n".join(out)


# ---- Plots ----------------------------------------------------------------------------------

def pareto_front(points, reference=None):
    """plot_common.pareto_front: the non-dominated (time, error) points, without those the
    reference (Phong) beats in both."""
    return _pareto_front(points, reference)


def _save(fig, path):
    """Write a figure as PNG, atomically, and close it."""
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    write_bytes(path, buf.getbuffer())


def _method_styles(records):
    """{method: (colour, marker)}, the same in every plot of a run."""
    markers = "osD^v<>Ph*X"
    methods = list(dict.fromkeys(r["method"] for r in records))
    return {m: (f"C{i % 10}", markers[i % len(markers)]) for i, m in enumerate(methods)}


def plot_error_vs_time(records, metric, name):
    """Figure: one panel per case, each method's median time against its error vs Phong;
    filled markers on the Pareto front (dashed), hollow ones beaten by Phong (dotted line:
    Phong's time, error 0) or by another method. One legend for the figure, no point labels."""
    import matplotlib.pyplot as plt

    cases = _by_case(records)
    styles = _method_styles(records)
    shown = [k for k, v in cases.items() if next(iter(v.values()))["sweep"] in
             ("meshes", "adaptive-params")]
    cols = min(3, max(1, len(shown)))
    rows = max(1, math.ceil(len(shown) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(max(4.6 * cols, 8.0), 3.6 * rows + 1.2),
                             squeeze=False, layout="constrained")
    used = set()
    for ax, key in zip(axes.flat, shown):
        recs = [r for r in cases[key].values() if r["method"] != "phong"]
        pts = [(_total(r), r["errors"][metric]) for r in recs]
        phong = cases[key].get("phong")
        reference = (_total(phong), 0.0) if phong else None
        front = pareto_front(pts, reference)
        for i, (r, (t, e)) in enumerate(zip(recs, pts)):
            if e is None:
                continue
            colour, marker = styles[r["method"]]
            used.add(r["method"])
            ax.scatter(t, max(e, 1e-6), marker=marker, s=42, zorder=3, linewidths=1.4,
                       facecolors=colour if i in front else "none", edgecolors=colour)
        if front:
            ax.plot([pts[i][0] for i in front], [max(pts[i][1], 1e-6) for i in front],
                    "--", color="0.3", lw=1.0)
        if phong:
            ax.axvline(_total(phong), color="grey", lw=1.0, ls=":")
        if any(e is not None for _, e in pts):
            ax.set_yscale("log")
        else:
            ax.text(0.5, 0.5, f"no {name}\n(no highlight)", ha="center", va="center",
                    transform=ax.transAxes, fontsize=9)
        ax.tick_params(labelsize=8)
        tidy_log_axes(ax)
        ax.set_title(_short(key), fontsize=9)
        ax.set_xlabel("median time, ms", fontsize=8)
        ax.set_ylabel(f"{name} vs phong", fontsize=8)
    for ax in list(axes.flat)[len(shown):]:
        ax.axis("off")
    handles = [plt.Line2D([], [], marker=styles[m][1], ls="", color=styles[m][0],
                          markerfacecolor=styles[m][0], label=m) for m in styles if m in used]
    handles += [plt.Line2D([], [], ls="--", color="0.3", label="Pareto front (filled)"),
                plt.Line2D([], [], ls=":", color="grey", label="phong's time (error 0)")]
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 4),
               fontsize=8, frameon=False)
    fig.suptitle(f"{name} against time per case\n(filled: on the Pareto front; hollow: beaten "
                 "by phong or another method)", fontsize=10)
    return fig


def plot_scaling(records, sweep, x_key, xlabel):
    """Figure: median time against x_key, log-log, one panel per group, slopes in the legend;
    None when the run has no such sweep."""
    import matplotlib.pyplot as plt

    series = scaling_series(records, sweep, x_key)
    if not series:
        return None
    groups = sorted({g for g, _ in series})
    fig, axes = plt.subplots(1, len(groups), figsize=(6.2 * len(groups), 4.8), squeeze=False,
                             layout="constrained")
    for ax, group in zip(axes.flat, groups):
        for (g, method), (xs, ts) in sorted(series.items()):
            if g != group:
                continue
            order = np.argsort(xs)
            xs_s, ts_s = np.asarray(xs)[order], np.asarray(ts)[order]
            slope, top = fit_slope(xs_s, ts_s), fit_slope(xs_s[-3:], ts_s[-3:])
            ax.plot(xs_s, ts_s, "o-", label=f"{method}: slope {_fmt(slope, '.2f')} "
                                            f"(top 3: {_fmt(top, '.2f')})")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(xlabel, fontsize=9)
        ax.set_ylabel("median time, ms", fontsize=9)
        ax.set_title(group, fontsize=10)
        ax.tick_params(which="both", labelsize=8)
        tidy_log_axes(ax)
        ax.legend(fontsize=8)
    fig.suptitle(f"Time against {xlabel} ({sweep} sweep, log-log)", fontsize=11)
    return fig


def plot_speedup(records):
    """Figure: each method's speed-up against Phong (phong ms / method ms) per case, as a dot
    plot (one row per case, names read left to right, one marker per method); None without
    Phong."""
    import matplotlib.pyplot as plt

    cases = _by_case(records)
    keys = [k for k, v in cases.items() if "phong" in v]
    methods = list(dict.fromkeys(r["method"] for r in records if r["method"] != "phong"))
    if not (keys and methods):
        return None
    styles = _method_styles(records)
    fig, ax = plt.subplots(figsize=(9.0, 1.8 + 0.3 * len(keys)), layout="constrained")
    for method in methods:
        rows = [i for i, k in enumerate(keys) if method in cases[k]]
        xs = [cases[keys[i]][method]["speedup_vs_phong"] for i in rows]
        colour, marker = styles[method]
        ax.scatter(xs, rows, marker=marker, color=colour, s=36, label=method, zorder=3)
    ax.axvline(1.0, color="k", lw=0.8)
    ax.set_xscale("log")
    ax.set_yticks(range(len(keys)))
    ax.set_yticklabels([_short(k) for k in keys], fontsize=8)
    ax.set_ylim(len(keys) - 0.5, -0.5)
    ax.grid(axis="y", color="0.9", zorder=0)
    ax.set_xlabel("speed-up vs phong (phong ms / method ms; right of the line: faster than "
                  "phong)", fontsize=9)
    ax.tick_params(axis="x", which="both", labelsize=8)
    tidy_log_axes(ax)
    ax.set_title("Speed-up against phong per case", fontsize=11)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", fontsize=8,
               ncol=min(len(methods), 6), frameon=False)
    return fig


def make_plots(records, folder):
    """Error vs time per case (Pareto front marked), time vs triangles and vs pixels (log-log,
    fitted slope in the legend), speed-up vs Phong per method. PNGs in folder."""
    import matplotlib
    matplotlib.use("Agg")

    os.makedirs(folder, exist_ok=True)
    for metric, name in (("rmse", "RMSE"), ("highlight_rmse", "highlight RMSE")):
        _save(plot_error_vs_time(records, metric, name),
              os.path.join(folder, f"error_vs_time_{metric}.png"))
    for sweep, x_key, xlabel, fname in (("triangles", "triangles_in", "triangles",
                                         "time_vs_triangles.png"),
                                        ("resolution", "pixels", "pixels", "time_vs_pixels.png")):
        fig = plot_scaling(records, sweep, x_key, xlabel)
        if fig is not None:
            _save(fig, os.path.join(folder, fname))
    fig = plot_speedup(records)
    if fig is not None:
        _save(fig, os.path.join(folder, "speedup_vs_phong.png"))


# ---- Command line ---------------------------------------------------------------------------

@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--full", is_flag=True, help="Every sweep: meshes up to ~2M triangles, 256x256 to "
              "3840x2160, shininess 8..2048, 1 and all threads, adaptive q x depth.")
@click.option("--tiny", is_flag=True, help="A few 64x48 renders (seconds); for the test suite.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default=DEFAULT_OUT,
              show_default=True, help="Folder for results.jsonl, results.md and plots/.")
@click.option("--repeats", type=click.IntRange(min=1), help="Timed rounds per case "
              "(default: 5; tiny 2).")
@click.option("--flip-max-pixels", type=click.IntRange(min=0), help="Compute FLIP only up to "
              "this many pixels per image (default: quick 250000, full and tiny all).")
@click.option("--omp-wait-policy", type=click.Choice(["passive", "active"], case_sensitive=False),
              help="OMP_WAIT_POLICY for Numba's OpenMP threads (default: the environment's, "
                   "else passive; see the module notes).")
@click.option("--only", "sweeps", multiple=True, metavar="SWEEP",
              help="Run only this sweep (repeatable): meshes, resolution, triangles, shininess, "
                   "threads, adaptive-params (which exist depends on the mode).")
@click.option("--no-plots", is_flag=True, help="Skip the matplotlib plots.")
@click.option("--readme/--no-readme", default=None,
              help="Write this run's figures block into benchmarks/README.md (default: yes for "
                   "the quick and full runs, no for --tiny or --only).")
def main(full, tiny, out_dir, repeats, flip_max_pixels, omp_wait_policy, sweeps, no_plots,
         readme):
    """Time every shading method and measure its error against Phong."""
    if full and tiny:
        raise click.UsageError("--full and --tiny exclude each other")
    # Read by libgomp when Numba starts its threads (the first parallel kernel), so it must be
    # set before anything renders; in a process that already rendered it has no effect.
    if omp_wait_policy:
        os.environ["OMP_WAIT_POLICY"] = omp_wait_policy.upper()
    else:
        os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    config = CONFIGS["full" if full else "tiny" if tiny else "quick"]()
    if repeats is not None:
        config["repeats"] = repeats
    if flip_max_pixels is not None:
        config["flip_max_pixels"] = flip_max_pixels
    if sweeps:
        known = sorted({c.sweep for c in config["cases"]})
        unknown = sorted(set(sweeps) - set(known))
        if unknown:
            raise click.BadParameter(f"{', '.join(unknown)} not in this mode's sweeps "
                                     f"({', '.join(known)})", param_hint="--only")
        config["cases"] = [c for c in config["cases"] if c.sweep in sweeps]
    missing = [n for n in sorted(STAND_IN_FOR) if not mesh_path(n)]
    if not tiny and missing:
        click.echo(f"note: GOURAUD_TEST_MESHES={SHARED_MESHES} lacks {', '.join(missing)}; their "
                   "generated stand-ins (tests/mesh_generators.py) are measured instead", err=True)
    t = time.perf_counter()
    if readme is None:
        readme = not (tiny or sweeps)
    run_benchmark(config, out_dir, argv=[sys.argv[0]] + sys.argv[1:], plots=not no_plots,
                  readme=os.path.join(HERE, "README.md") if readme else None)
    click.echo(f"wrote {out_dir}/results.jsonl, results.md, plots/ in "
               f"{time.perf_counter() - t:.0f} s", err=True)


if __name__ == "__main__":
    main()
