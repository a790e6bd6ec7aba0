"""A batch's jobs: inputs (files, globs, manifests) times shading modes times orbit frames, each
with its scene, output path and a digest of what produces it."""
import dataclasses
import glob
import hashlib
import math
import os
import string

import numpy as np

from ..errors import UserError
from ..modes import DEFAULT_MODE, SHADING_MODES

# The fields an output template may name.
TEMPLATE_FIELDS = ("stem", "shading", "frame", "width", "height")
# Manifest keys of one [[jobs]] table. Scene tables (camera, lights, material) take the scene
# file's keys; the rest are the command's per-batch flags.
JOB_KEYS = ("input", "stem", "shading", "orbit", "width", "height", "q", "max_depth",
            "cull_backfaces", "camera", "lights", "material")
# Settings the command applies to every job (None: not given).
SETTING_KEYS = ("width", "height", "q", "max_depth", "threads", "cull_backfaces")
MAX_ORBIT = 100_000


@dataclasses.dataclass(frozen=True)
class Job:
    """One image to render: picklable, so it travels to worker processes and Dask workers."""
    index: int
    input: str          # the file the scene came from, as the user named it
    stem: str
    scene: object       # gouraud.types.Scene with every override applied (colour output only)
    frame: int          # orbit frame, 0..frames-1 (0 without an orbit)
    frames: int         # orbit frame count; 0: the scene's own view
    output: str         # absolute path
    digest: str         # what produced the output (journal key): scene, view, mesh files, version
    shadings: tuple = ()  # every shading its input renders in: a worker warms them up together


@dataclasses.dataclass(frozen=True)
class Failed:
    """The jobs of an input that failed before rendering (a bad scene file, no such file)."""
    input: str
    error: str
    count: int          # jobs it stands for (shadings x frames)


@dataclasses.dataclass(frozen=True)
class Spec:
    """One input with its per-input choices (from the command line or a manifest job)."""
    input: str
    stem: str | None = None
    shadings: tuple = ()
    orbit: int | None = None
    settings: tuple = ()     # ((key, value), ...) overriding the scene file's
    tables: tuple = ()       # ((camera, lights, material), where) scene tables from a manifest
    scene_settings: tuple = ()  # ((dotted key, value), ...): --set and the scene flags


def check_template(template):
    """Raise UserError unless `template` is a format string naming only TEMPLATE_FIELDS."""
    try:
        fields = [f for _, f, _, _ in string.Formatter().parse(template) if f is not None]
    except ValueError as exc:
        raise UserError(f"-o {template}: not a valid template ({exc})") from None
    for field in fields:
        name = field.split(".")[0].split("[")[0]
        if name not in TEMPLATE_FIELDS:
            raise UserError(f"-o {template}: unknown field {{{field}}}; fields: "
                            + ", ".join("{%s}" % f for f in TEMPLATE_FIELDS))
    try:
        output_path(template, stem="x", shading=DEFAULT_MODE, frame=0, width=1, height=1)
    except (ValueError, TypeError) as exc:
        raise UserError(f"-o {template}: {exc}") from None
    return fields


def output_path(template, **fields):
    return os.path.abspath(template.format(**fields))


def template_root(template):
    """The folder every output of `template` lies under: its part before the first field."""
    head = template.split("{", 1)[0]
    folder = head if head.endswith(os.sep) else os.path.dirname(head)
    return os.path.abspath(folder or ".")


def expand_inputs(inputs, shadings, orbit, settings, scene_settings=()):
    """[Spec | Failed]: command-line INPUTs as files, globs or manifests (a .toml with [[jobs]])."""
    specs = []
    for item in inputs:
        item = os.fspath(item)
        if not os.path.exists(item) and glob.has_magic(item):
            matches = sorted(glob.glob(item))
            if not matches:
                specs.append(Failed(item, f"{item}: no file matches", 1))
            specs += [Spec(m, shadings=shadings, orbit=orbit, settings=settings,
                           scene_settings=scene_settings) for m in matches]
        elif _is_manifest(item):
            try:
                specs += [dataclasses.replace(spec, scene_settings=scene_settings)
                          for spec in manifest_specs(item, shadings, orbit, settings)]
            except UserError as exc:
                specs.append(Failed(item, str(exc), 1))
        else:
            specs.append(Spec(item, shadings=shadings, orbit=orbit, settings=settings,
                              scene_settings=scene_settings))
    return specs


def _is_manifest(path):
    if not path.lower().endswith(".toml") or not os.path.isfile(path):
        return False
    import tomllib

    try:
        with open(path, "rb") as fh:
            return "jobs" in tomllib.load(fh)
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return False  # the scene parser reports it with its own message


def manifest_specs(path, shadings, orbit, settings):
    """[Spec | Failed] of a manifest's [[jobs]]; the command's flags override each job's keys."""
    import tomllib

    from ..io.scene import _Checker

    with open(path, "rb") as fh:
        doc = tomllib.load(fh)
    check = _Checker(path)
    check.table(doc, "", ["jobs"])
    jobs = doc["jobs"]
    if not isinstance(jobs, list) or not jobs:
        check.fail("jobs", "expected at least one [[jobs]] table with an input")
    base = os.path.dirname(os.path.abspath(path))
    given = dict(settings)
    specs = []
    for i, raw in enumerate(jobs):
        key = f"jobs[{i}]"
        job = check.table(raw, key, JOB_KEYS)
        if not isinstance(job.get("input"), str):
            check.fail(f"{key}.input", "missing (a mesh or scene file, relative to the manifest)")
        job_settings = {}
        for name, lo, hi in (("width", 1, 16384), ("height", 1, 16384), ("max_depth", 0, 16)):
            if name in job:
                job_settings[name] = check.integer(job[name], f"{key}.{name}", lo, hi)
        if "q" in job:
            job_settings["q"] = check.number(job["q"], f"{key}.q", 0.0)
        if "cull_backfaces" in job:
            job_settings["cull_backfaces"] = check.cull(job["cull_backfaces"],
                                                        f"{key}.cull_backfaces")
        job_settings.update({k: v for k, v in given.items() if v is not None})
        job_shadings = shadings or _manifest_shadings(check, job.get("shading"), f"{key}.shading")
        job_orbit = orbit if orbit is not None else (
            check.integer(job["orbit"], f"{key}.orbit", 1, MAX_ORBIT) if "orbit" in job else None)
        stem = job.get("stem")
        if stem is not None and (not isinstance(stem, str) or not stem):
            check.fail(f"{key}.stem", "expected a non-empty string")
        tables = ((job.get("camera"), job.get("lights"), job.get("material")), f"{path}: {key}")
        target = os.path.normpath(os.path.join(base, job["input"]))
        matches = (sorted(glob.glob(target)) if not os.path.exists(target)
                   and glob.has_magic(target) else [target])
        if not matches:
            specs.append(Failed(target, f"{path}: {key}.input: no file matches {target}", 1))
        specs += [Spec(m, stem, job_shadings, job_orbit, tuple(sorted(job_settings.items())),
                       tables) for m in matches]
    return specs


def _manifest_shadings(check, value, key):
    if value is None:
        return ()
    values = [value] if isinstance(value, str) else value
    if not isinstance(values, list) or not values:
        check.fail(key, "expected a mode or a list of modes")
    return tuple(check.choice(v, f"{key}[{i}]", SHADING_MODES) for i, v in enumerate(values))


def parse_shadings(text):
    """('gouraud', 'phong') from 'gouraud,phong'; UserError naming an unknown mode."""
    modes = tuple(dict.fromkeys(m.strip() for m in text.split(",") if m.strip()))
    if not modes:
        raise UserError("--shading: give at least one mode")
    for m in modes:
        if m not in SHADING_MODES:
            raise UserError(f"--shading: '{m}' is not one of {', '.join(SHADING_MODES)}")
    return modes


def build_jobs(specs, template):
    """([Job], [Failed]): every (input, shading, frame), with its scene and output. UserError if
    two jobs would write one file."""
    from .. import __version__
    from ..io.inputs import load_input
    from ..io.scene import with_overrides

    check_template(template)
    jobs, failed, owner = [], [], {}
    for spec in specs:
        if isinstance(spec, Failed):
            failed.append(spec)
            continue
        shadings = spec.shadings or (None,)
        frames = spec.orbit or 0
        try:
            scene = load_input(spec.input, spec.scene_settings)
            if spec.tables:
                scene = _with_tables(scene, *spec.tables)
            scene = with_overrides(scene, **dict(spec.settings), outputs=("color",))
            sources = _source_stats(scene)
        except UserError as exc:
            failed.append(Failed(spec.input, str(exc), len(shadings) * max(frames, 1)))
            continue
        stem = spec.stem or os.path.splitext(os.path.basename(spec.input))[0]
        together = tuple(dict.fromkeys(with_overrides(scene, shading=s).render.shading
                                       for s in shadings))
        for shading in shadings:
            shaded = with_overrides(scene, shading=shading)
            for frame in range(max(frames, 1)):
                out = output_path(template, stem=stem, shading=shaded.render.shading,
                                  frame=frame, width=shaded.width, height=shaded.height)
                if out in owner:
                    raise UserError(f"-o {template}: {owner[out]} and {spec.input} "
                                    f"({shaded.render.shading}, frame {frame}) would both write "
                                    f"{out}; add {{stem}}, {{shading}} or {{frame}} to it")
                owner[out] = f"{spec.input} ({shaded.render.shading}, frame {frame})"
                # The thread count is left out: the image is the same for any count.
                unthreaded = dataclasses.replace(
                    shaded, render=dataclasses.replace(shaded.render, threads=None))
                ident = repr((unthreaded, frame, frames, sources, os.path.splitext(out)[1],
                              __version__))
                digest = hashlib.sha256(ident.encode()).hexdigest()[:20]
                jobs.append(Job(len(jobs), spec.input, stem, shaded, frame, frames, out, digest,
                                together))
    return jobs, failed


def job_record(job, status, **fields):
    """A job's entry in batch.json: input, shading, frame, settings (what the job rendered with:
    size, q, max_depth, threads, culling, orbit frame count), output, digest, status, error,
    warnings, worker (host:pid) and timings (stage: ms); fields fills in the rest."""
    render = job.scene.render
    record = dict(index=job.index, input=job.input, shading=render.shading, frame=job.frame,
                  settings=dict(width=job.scene.width, height=job.scene.height, q=render.q,
                                max_depth=render.max_depth, threads=render.threads,
                                cull_backfaces=render.cull_backfaces, orbit=job.frames),
                  output=job.output, digest=job.digest, status=status, error=None,
                  warnings=[], worker=None, timings={})
    record.update(fields)
    return record


def _with_tables(scene, tables, where):
    from ..io.scene import scene_tables_changes

    return dataclasses.replace(scene, **scene_tables_changes(scene, where, *tables))


def _source_stats(scene):
    """((path, size, mtime_ns), ...) of the scene's files: a changed mesh re-renders its jobs."""
    paths = dict.fromkeys([scene.source] + [o.mesh for o in scene.objects])
    stats = []
    for path in paths:
        try:
            st = os.stat(path)
        except OSError as exc:
            raise UserError(f"{path}: cannot read ({exc.strerror})") from None
        stats.append((os.path.abspath(path), st.st_size, st.st_mtime_ns))
    return tuple(stats)


def orbit_camera(camera, frame, frames):
    """camera turned by 360 * frame / frames degrees about its up axis through its target
    (counter-clockwise seen from above: right-handed about up). Frame 0 is camera itself."""
    if frames <= 0 or frame % frames == 0:
        return camera
    angle = 2.0 * math.pi * frame / frames
    axis = np.asarray(camera.up, np.float64)
    axis = axis / np.linalg.norm(axis)  # the scene parser refuses a zero up vector
    target = np.asarray(camera.target, np.float64)
    v = np.asarray(camera.eye, np.float64) - target
    # Rodrigues' rotation formula.
    turned = (v * math.cos(angle) + np.cross(axis, v) * math.sin(angle)
              + axis * float(axis @ v) * (1.0 - math.cos(angle)))
    return dataclasses.replace(camera, eye=tuple(float(x) for x in target + turned))
