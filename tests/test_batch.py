"""`gouraud batch`: jobs and templates, the journal (rerun skips, --force), bad inputs, local
worker processes and a real Dask cluster on 127.0.0.1 giving the local run's pixels, a worker
killed mid-batch, movies."""
import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from click.testing import CliRunner

from gouraud.batch import orbit_camera
from gouraud.types import Camera
from gouraud_cli.main import main
from tests import mesh_generators
from tests.render_helpers import read_image

# Bound on starting a scheduler and its workers, and on any one batch on the cluster (s).
CLUSTER_START_S = 90
# A cluster is stopped this long after it started, whatever its tests are doing: a batch that
# would hang then fails (its jobs report the lost scheduler) instead of holding up the suite.
CLUSTER_LIFE_S = 600
SIZE = ("--width", "40", "--height", "30")


def run(*args):
    return CliRunner().invoke(main, ["batch", *map(str, args)])


@pytest.fixture(scope="module")
def meshes(tmp_path_factory):
    folder = tmp_path_factory.mktemp("meshes")
    sphere = mesh_generators.write(str(folder / "ball.obj"),
                                   mesh_generators.obj_text(mesh_generators.sphere(16, 8)))
    torus = mesh_generators.write(str(folder / "ring.obj"),
                                  mesh_generators.obj_text(mesh_generators.torus(24, 12)))
    broken = mesh_generators.write(str(folder / "broken.obj"), "v 0 0 0\nv 1 0 nan\nv 0 1 0\n"
                                                               "f 1 2 3\n")
    return dict(ball=sphere, ring=torus, broken=broken)


def summary_of(folder):
    with open(os.path.join(folder, "batch.json")) as fh:
        return json.load(fh)


def pixels(paths):
    return {os.path.basename(os.path.dirname(p)) + "/" + os.path.basename(p): read_image(p)
            for p in paths}


def outputs(folder):
    # A worker killed while writing may leave a temporary file (.tmp-*): not an output.
    return sorted(os.path.join(d, f) for d, _, files in os.walk(folder) for f in files
                  if f.endswith(".png") and not f.startswith(".tmp-"))


# ---- Orbit camera ----------------------------------------------------------------------------

def _quaternion_turn(v, axis, angle):
    """v rotated by angle about the unit axis, through the quaternion product q v q* (a
    formula independent of Rodrigues' one the library uses)."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    w, xyz = math.cos(angle / 2), axis * math.sin(angle / 2)

    def mul(a, b):
        return np.concatenate([[a[0] * b[0] - a[1:] @ b[1:]],
                               a[0] * b[1:] + b[0] * a[1:] + np.cross(a[1:], b[1:])])

    q = np.concatenate([[w], xyz])
    return mul(mul(q, np.concatenate([[0.0], v])), q * [1, -1, -1, -1])[1:]


@pytest.mark.parametrize("up", [(0, 1, 0), (0, 0, 2), (1, 1, 0.5)])
def test_orbit_turns_the_eye_about_up_through_the_target(up):
    camera = Camera((1.0, 2.0, 5.0), (0.5, -0.5, 0.25), up, 40.0, 0.1, 50.0)
    assert orbit_camera(camera, 0, 8) is camera and orbit_camera(camera, 8, 8) is camera
    v = np.subtract(camera.eye, camera.target)
    for frame in range(1, 8):
        turned = orbit_camera(camera, frame, 8)
        assert turned.target == camera.target and turned.up == camera.up
        expected = _quaternion_turn(v, up, 2 * math.pi * frame / 8) + camera.target
        np.testing.assert_allclose(turned.eye, expected, rtol=0, atol=1e-12)
    # Half a turn about +y puts an eye on +z behind the object, on -z.
    half = orbit_camera(Camera((0, 0, 3.0), (0, 0, 0), (0, 1, 0)), 2, 4)
    np.testing.assert_allclose(half.eye, (0, 0, -3.0), atol=1e-12)
    quarter = orbit_camera(Camera((0, 0, 3.0), (0, 0, 0), (0, 1, 0)), 1, 4)
    np.testing.assert_allclose(quarter.eye, (3.0, 0, 0), atol=1e-12)  # right-handed about +y


# ---- Templates and arguments ------------------------------------------------------------------

def test_template_errors_are_one_line_and_write_nothing(tmp_path, meshes):
    r = run(meshes["ball"], "-o", tmp_path / "{name}.png")
    assert r.exit_code == 1
    assert r.output.strip().splitlines()[-1].startswith("error: -o ")
    assert "unknown field {name}; fields: {stem}, {shading}, {frame}, {width}, {height}" in r.output
    r = run(meshes["ball"], "-o", tmp_path / "{stem}.png", "--orbit", 3, *SIZE)
    assert r.exit_code == 1 and "would both write" in r.output and "{frame}" in r.output
    r = run(meshes["ball"], "-o", tmp_path / "{stem}.png", "--shading", "gouraud,nope")
    assert r.exit_code == 1 and "--shading: 'nope' is not one of" in r.output
    r = run(meshes["ball"], "-o", tmp_path / "{shading}_{frame}.png", "--orbit", 2, "--shading",
            "gouraud,phong", "--movie", tmp_path / "{stem}.gif")
    assert r.exit_code == 1 and "would share" in r.output
    assert "Traceback" not in r.output and os.listdir(tmp_path) == []
    assert run(meshes["ball"], "-o", "x.png", "--orbit", 0).exit_code == 2
    assert run("-o", "x.png").exit_code == 2


# ---- Local runs, journal ----------------------------------------------------------------------

def test_rerun_skips_current_outputs_and_force_renders_again(tmp_path, meshes):
    template = tmp_path / "out" / "{stem}" / "{shading}_{frame:02d}.png"
    args = (meshes["ball"], "-o", template, "--orbit", 3, "--shading", "gouraud,phong", *SIZE)
    r = run(*args)
    assert r.exit_code == 0, r.output
    files = outputs(tmp_path / "out")
    assert [os.path.relpath(f, tmp_path / "out") for f in files] == [
        f"ball/{m}_{i:02d}.png" for m in ("gouraud", "phong") for i in range(3)]
    first = summary_of(tmp_path / "out")
    assert first["counts"] == {"done": 6, "skipped": 0, "failed": 0}
    assert {j["status"] for j in first["jobs"]} == {"done"}
    assert all(j["timings"]["render"] > 0 for j in first["jobs"])
    # Per job: input, settings, output, status, timings (the batch.json keys).
    for job in first["jobs"]:
        assert job["input"] == meshes["ball"] and os.path.isfile(job["output"])
        assert job["settings"] == dict(width=40, height=30, q=0.02, max_depth=None,
                                       threads=None, cull_backfaces="auto", orbit=3)
        assert set(job["timings"]) == {"load", "warm", "render", "write", "total"}
        assert job["timings"]["total"] >= job["timings"]["render"] + job["timings"]["write"]
    # The orbit moves the view: consecutive frames differ, phong differs from gouraud.
    images = pixels(files)
    assert not np.array_equal(images["ball/gouraud_00.png"], images["ball/gouraud_01.png"])
    assert not np.array_equal(images["ball/gouraud_00.png"], images["ball/phong_00.png"])
    mtimes = [os.stat(f).st_mtime_ns for f in files]

    r = run(*args)
    assert r.exit_code == 0 and summary_of(tmp_path / "out")["counts"]["skipped"] == 6
    assert [os.stat(f).st_mtime_ns for f in files] == mtimes
    # A changed setting re-renders; a thread count does not change the image, so not the jobs.
    r = run(*args, "--q", 0.05, "--threads", 1)
    assert summary_of(tmp_path / "out")["counts"] == {"done": 6, "skipped": 0, "failed": 0}
    r = run(*args, "--q", 0.05, "--threads", 2)
    assert summary_of(tmp_path / "out")["counts"]["skipped"] == 6
    r = run(*args, "--q", 0.05, "--force")
    assert summary_of(tmp_path / "out")["counts"]["done"] == 6
    r = run(*args, "--q", 0.05, "--max-depth", 2)
    again = summary_of(tmp_path / "out")
    assert again["counts"]["done"] == 6
    assert {(j["settings"]["q"], j["settings"]["max_depth"]) for j in again["jobs"]} == {(0.05, 2)}
    r = run(*args, "--q", 0.05)
    assert summary_of(tmp_path / "out")["counts"]["done"] == 6
    # An output the journal does not know (or that was removed) is rendered again.
    os.remove(files[0])
    os.remove(tmp_path / "out" / ".gouraud-batch-journal.json")
    r = run(*args, "--q", 0.05)
    assert summary_of(tmp_path / "out")["counts"]["done"] == 6 and os.path.isfile(files[0])
    # A changed mesh file re-renders its jobs.
    os.utime(meshes["ball"], ns=(time.time_ns(), time.time_ns()))
    r = run(*args, "--q", 0.05)
    assert summary_of(tmp_path / "out")["counts"]["done"] == 6


def test_set_and_scene_flags_reach_every_job(tmp_path, meshes):
    # --set and the scene flags change each job's scene as they change render's, and a bad
    # key fails its input with the one-line error.
    plain = tmp_path / "plain" / "{stem}.png"
    grey = tmp_path / "grey" / "{stem}.png"
    assert run(meshes["ball"], "-o", plain, *SIZE).exit_code == 0
    r = run(meshes["ball"], "-o", grey, "--set", "image.background=[0.5, 0.5, 0.5]",
            "--shininess", 8, *SIZE)
    assert r.exit_code == 0, r.output
    a = read_image(str(tmp_path / "plain" / "ball.png"))
    b = read_image(str(tmp_path / "grey" / "ball.png"))
    srgb_half = 1.055 * 0.5 ** (1 / 2.4) - 0.055  # the PNG holds sRGB values
    assert a[0, 0].max() == 0 and abs(b[0, 0] - srgb_half).max() < 0.01
    r = run(meshes["ball"], "-o", tmp_path / "bad" / "{stem}.png", "--set", "bogus.key=1",
            *SIZE)
    assert r.exit_code == 1 and "bogus" in r.output
    assert summary_of(tmp_path / "bad")["counts"]["failed"] == 1


def test_one_process_loads_each_mesh_once_warms_once_and_reuses_its_frame_buffer(
        tmp_path, meshes, monkeypatch):
    import threading

    import gouraud.api
    import gouraud.pipeline
    import gouraud.world
    from gouraud.batch import run_batch, worker

    monkeypatch.setattr(worker, "_local", threading.local())  # no cache from earlier tests
    loads, warms, buffers = [], [], []
    real_load, real_warm, real_render = (gouraud.world.load_mesh, gouraud.api.warm_up,
                                         gouraud.pipeline.render)
    monkeypatch.setattr(gouraud.world, "load_mesh", lambda path: loads.append(path) or
                        real_load(path))
    monkeypatch.setattr(gouraud.api, "warm_up", lambda scene, shadings=None, **kw: warms.append(
        tuple(shadings or (scene.render.shading,))) or real_warm(scene, shadings, **kw))

    def render(scene, world=None, out=None, **kw):
        buffers.append(out)
        return real_render(scene, world=world, out=out, **kw)

    monkeypatch.setattr(gouraud.pipeline, "render", render)
    folder = tmp_path / "meshes"
    folder.mkdir()
    paths = [mesh_generators.write(str(folder / f"{name}.obj"), open(meshes[name]).read())
             for name in ("ball", "ring")]
    # gouraud first, then adaptive: the second mode needs the edge table, not a second read.
    summary = run_batch(paths, str(tmp_path / "out" / "{stem}_{shading}_{frame}.png"),
                        ("gouraud", "adaptive"), 3, dict(width=40, height=30))
    assert summary["counts"] == {"done": 12, "skipped": 0, "failed": 0}
    assert sorted(loads) == sorted(paths)
    # For both shadings together (one's split kernels may compile aside meanwhile), for the
    # paths each mesh takes: once per mesh at most, and a second run warms up nothing.
    assert warms and set(warms) == {("gouraud", "adaptive")} and len(warms) <= len(paths)
    warms.clear()
    run_batch(paths, str(tmp_path / "again" / "{stem}_{shading}_{frame}.png"),
              ("gouraud", "adaptive"), 3, dict(width=40, height=30))
    assert warms == []
    del buffers[12:]
    assert len(buffers) == 12 and all(b is buffers[0] for b in buffers)
    assert buffers[0].shape == (30, 40, 3)
    # Each cached world gives the image a fresh render of that frame gives.
    monkeypatch.undo()
    for shading in ("gouraud", "adaptive"):
        img = gouraud.render(paths[1], shading=shading, width=40, height=30)
        batch = read_image(tmp_path / "out" / f"ring_{shading}_0.png")
        assert np.array_equal(np.round(batch * 255).astype(np.uint8), img.srgb8), shading


def _bbox_centre(obj_path):
    """Bounding-box centre of an OBJ's vertices, read with numpy (not the renderer's loader)."""
    with open(obj_path) as fh:
        v = np.array([line.split()[1:4] for line in fh if line.startswith("v ")], float)
    return (v.min(axis=0) + v.max(axis=0)) / 2


def test_orbit_of_a_mesh_turns_about_up_around_the_framed_object(tmp_path, meshes):
    import dataclasses

    from gouraud.api import flag_settings, load_input, with_overrides
    from gouraud.io.image import to_8bit
    from gouraud.pipeline import render
    from gouraud.world import frame_camera, load_world

    r = run(meshes["ring"], "-o", tmp_path / "{frame}.png", "--orbit", 6, "--shading", "phong",
            "--up", "+z", *SIZE)
    assert r.exit_code == 0, r.output
    scene = with_overrides(load_input(meshes["ring"], flag_settings(up="+z")), width=40,
                           height=30)
    framed = frame_camera(scene, load_world(scene, []))
    np.testing.assert_allclose(framed.target, _bbox_centre(meshes["ring"]), atol=1e-9)
    assert framed.up == (0.0, 0.0, 1.0)
    v = np.subtract(framed.eye, framed.target)
    for frame in (1, 3, 4):
        eye = _quaternion_turn(v, framed.up, 2 * math.pi * frame / 6) + framed.target
        # The key light stays where frame 0's framing put it: only the camera turns.
        view = dataclasses.replace(with_overrides(scene, shading="phong"),
                                   camera=dataclasses.replace(framed, eye=tuple(eye)))
        expected = to_8bit(render(view).image)
        batch = np.round(read_image(tmp_path / f"{frame}.png") * 255)
        assert np.abs(batch - expected).max() <= 1, frame


def test_orbit_of_a_scene_file_turns_about_its_up_around_its_target(tmp_path, meshes):
    import gouraud
    from gouraud.types import Camera

    scene = tmp_path / "tilted.toml"
    scene.write_text(f"""
[image]
width = 40
height = 30
[camera]
eye = [2.5, -3.0, 1.5]
target = [0.2, 0.1, -0.1]
up = [0.0, 0.3, 1.0]
fov_y = 45.0
near = 0.5
far = 20.0
[[lights]]
type = "point"
position = [1.0, -2.0, 3.0]
[[objects]]
mesh = "{meshes['ring']}"
""")
    r = run(scene, "-o", tmp_path / "out" / "{stem}_{frame}.png", "--orbit", 5, "--shading",
            "adaptive")
    assert r.exit_code == 0, r.output
    target, up = np.array([0.2, 0.1, -0.1]), np.array([0.0, 0.3, 1.0])
    v = np.array([2.5, -3.0, 1.5]) - target
    for frame in range(5):
        eye = _quaternion_turn(v, up, 2 * math.pi * frame / 5) + target
        img = gouraud.render(str(scene), shading="adaptive", camera=Camera(
            tuple(eye), tuple(target), tuple(up), 45.0, 0.5, 20.0))
        batch = np.round(read_image(tmp_path / "out" / f"tilted_{frame}.png") * 255)
        assert np.abs(batch.astype(int) - img.srgb8).max() <= 1, frame


def test_a_glob_on_the_command_line_takes_every_match(tmp_path, meshes):
    folder = os.path.dirname(meshes["ball"])
    r = run(os.path.join(folder, "[br]*g.obj"), os.path.join(folder, "b*l.obj"),
            os.path.join(folder, "nothing*.obj"), "-o", tmp_path / "{stem}.png", *SIZE)
    assert r.exit_code == 1, r.output  # the glob that matches nothing fails its one job
    assert sorted(os.path.basename(f) for f in outputs(tmp_path)) == ["ball.png", "ring.png"]
    summary = summary_of(tmp_path)
    assert summary["counts"] == {"done": 2, "skipped": 0, "failed": 1}
    assert summary["inputs_failed"][0]["error"].endswith("nothing*.obj: no file matches")


# The command under a wrapper of click.progressbar that reports its show_eta, so the test sees
# the ETA is asked for without waiting the second click takes to estimate one.
_REPORT_BAR = """import sys, click
real = click.progressbar
def bar(*args, **kwargs):
    print(f"[bar show_eta={kwargs.get('show_eta')}]", file=sys.stderr)
    return real(*args, **kwargs)
click.progressbar = bar
from gouraud_cli.main import main
sys.argv[0] = "gouraud"
main()
"""


def _batch_on_a_terminal(*args):
    """stderr of `gouraud batch ARGS` run with its stderr on a pseudo-terminal."""
    import pty  # noqa: F401  (POSIX only, as the terminal check is)

    master, slave = os.openpty()
    proc = subprocess.Popen([sys.executable, "-c", _REPORT_BAR, "batch", *map(str, args)],
                            stdout=subprocess.DEVNULL, stderr=slave, stdin=subprocess.DEVNULL)
    os.close(slave)
    out = b""
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:  # EIO: the command exited and closed the terminal
            break
        if not chunk:
            break
        out += chunk
    os.close(master)
    assert proc.wait(timeout=120) == 0, out
    return out.decode()


def test_progress_bar_with_eta_on_a_terminal_only(tmp_path, meshes):
    args = (meshes["ball"], "-o", tmp_path / "{frame}.png", "--orbit", 4, *SIZE)
    shown = _batch_on_a_terminal(*args, "--force")
    assert "[bar show_eta=True]" in shown
    for done in range(5):
        assert f" {done}/4" in shown  # click's bar, redrawn as each job finishes
    assert "batch: 4 done, 0 skipped, 0 failed" in shown
    r = run(*args, "--force")  # CliRunner's stderr is not a terminal: no bar
    assert r.exit_code == 0 and "/4" not in r.output and "[#" not in r.output
    assert "batch" not in [line.strip() for line in r.output.splitlines()]  # nor its label


def test_a_broken_input_fails_its_jobs_and_the_batch_goes_on(tmp_path, meshes):
    bad_scene = tmp_path / "bad.toml"
    bad_scene.write_text("[image]\nwidht = 3\n")
    template = tmp_path / "out" / "{stem}_{shading}_{frame}.png"
    r = run(meshes["ball"], meshes["broken"], tmp_path / "missing.obj", bad_scene,
            meshes["ring"], "-o", template, "--orbit", 2, "--shading", "gouraud,adaptive", *SIZE)
    assert r.exit_code == 1, r.output
    assert "Traceback" not in r.output
    summary = summary_of(tmp_path / "out")
    # 5 inputs x 2 modes x 2 frames: the two good meshes' 8 done, the broken mesh's 4 failed
    # on the worker, the missing file's and the bad scene's 4 each before rendering.
    assert summary["counts"] == {"done": 8, "skipped": 0, "failed": 12}
    done = sorted(os.path.basename(f) for f in outputs(tmp_path / "out"))
    assert done == sorted(f"{s}_{m}_{i}.png" for s in ("ball", "ring")
                          for m in ("gouraud", "adaptive") for i in range(2))
    failed = [j for j in summary["jobs"] if j["status"] == "failed"]
    assert len(failed) == 4 and all(j["error"].startswith(meshes["broken"]) for j in failed)
    errors = {f["input"]: f["error"] for f in summary["inputs_failed"]}
    assert errors[str(tmp_path / "missing.obj")] == f"{tmp_path / 'missing.obj'}: no such file"
    assert "image.widht: unknown key" in errors[str(bad_scene)]
    # Each error is one line of the command's output, with no blank lines between (no bar).
    assert "" not in r.output.splitlines()
    lines = [line for line in r.output.splitlines() if line.startswith("error: ")]
    assert any(meshes["broken"] in line for line in lines)
    assert any("image.widht" in line for line in lines)


def test_manifest_jobs_with_globs_overrides_and_stems(tmp_path, meshes):
    manifest = tmp_path / "jobs.toml"
    folder = os.path.dirname(meshes["ball"])
    manifest.write_text(f"""
[[jobs]]
input = "{folder}/ri*.obj"
shading = ["gouraud", "phong"]
width = 32
height = 24

[[jobs]]
input = "{meshes['ball']}"
stem = "shiny_ball"
orbit = 2
[jobs.material]
ks = 0.9
shininess = 200
""")
    r = run(manifest, "-o", tmp_path / "out" / "{stem}_{shading}_{frame}_{width}.png",
            "--height", 30)
    assert r.exit_code == 0, r.output
    names = sorted(os.path.basename(f) for f in outputs(tmp_path / "out"))
    assert names == ["ring_gouraud_0_32.png", "ring_phong_0_32.png", "shiny_ball_gouraud_0_800.png",
                     "shiny_ball_gouraud_1_800.png"]
    assert read_image(tmp_path / "out" / "ring_phong_0_32.png").shape == (30, 32, 3)
    # The material override reached the render: a plain ball at the same size differs.
    r = run(meshes["ball"], "-o", tmp_path / "plain" / "{stem}.png", "--width", 800,
            "--height", 30)
    assert not np.array_equal(read_image(tmp_path / "plain" / "ball.png"),
                              read_image(tmp_path / "out" / "shiny_ball_gouraud_0_800.png"))
    manifest.write_text('[[jobs]]\ninput = "x.obj"\nshadding = "phong"\n')
    r = run(manifest, "-o", tmp_path / "bad" / "{stem}.png")
    assert r.exit_code == 1 and "jobs[0].shadding: unknown key" in r.output


def test_worker_processes_give_the_local_pixels(tmp_path, meshes):
    args = ("--orbit", 4, "--shading", "gouraud,adaptive", *SIZE)
    assert run(meshes["ring"], "-o", tmp_path / "local" / "{shading}_{frame}.png", *args
               ).exit_code == 0
    r = run(meshes["ring"], "-o", tmp_path / "pool" / "{shading}_{frame}.png", *args,
            "--workers", 2)
    assert r.exit_code == 0, r.output
    summary = summary_of(tmp_path / "pool")
    assert summary["counts"]["done"] == 8 and summary["ran_in"] == "2 local workers"
    assert len({j["worker"] for j in summary["jobs"]}) >= 1
    _assert_same_pixels(tmp_path / "local", tmp_path / "pool", 8)


def test_with_workers_the_command_process_imports_no_numba(tmp_path, meshes):
    # The parent only plans, journals and collects: Numba's import (and the kernels') is for the
    # workers, whose start-up overlaps the parent's planning.
    code = ("import sys\nfrom gouraud_cli.main import main\ntry:\n    main(sys.argv[1:])\n"
            "except SystemExit as exc:\n    print('exit', exc.code, 'numba' in sys.modules)\n")
    proc = subprocess.run([sys.executable, "-c", code, "batch", meshes["ring"], "-o",
                           str(tmp_path / "{shading}_{frame}.png"), "--orbit", "2", "--shading",
                           "gouraud,adaptive", "--workers", "2", *SIZE], capture_output=True,
                          text=True, timeout=300)
    assert proc.stdout.split() == ["exit", "0", "False"], proc.stderr
    assert summary_of(tmp_path)["counts"]["done"] == 4


def test_a_local_worker_killed_mid_batch_costs_no_frame(tmp_path, meshes):
    from gouraud.batch import run_batch

    killed = []

    def on_record(record):
        if not killed:  # the worker that sent the first result is on its next job by now
            killed.append(int(record["worker"].rsplit(":", 1)[1]))
            os.kill(killed[0], signal.SIGKILL)

    settings = dict(width=40, height=30, threads=1)
    summary = run_batch([meshes["ring"]], str(tmp_path / "pool" / "{frame}.png"), ("gouraud",),
                        8, settings, workers=2, on_record=on_record)
    assert summary["counts"] == {"done": 8, "skipped": 0, "failed": 0}
    assert killed and killed[0] != os.getpid()
    run_batch([meshes["ring"]], str(tmp_path / "local" / "{frame}.png"), ("gouraud",), 8,
              settings)
    _assert_same_pixels(tmp_path / "local", tmp_path / "pool", 8)


def _assert_same_pixels(a, b, count):
    left = {os.path.relpath(p, a): read_image(p) for p in outputs(a)}
    right = {os.path.relpath(p, b): read_image(p) for p in outputs(b)}
    assert len(left) == count and left.keys() == right.keys()
    for name in left:
        assert np.array_equal(left[name], right[name]), name


# ---- Movies -----------------------------------------------------------------------------------

def test_movie_holds_the_orbit_frames(tmp_path, meshes):
    iio = pytest.importorskip("imageio.v3")
    r = run(meshes["ring"], "-o", tmp_path / "{stem}_{frame}.png", "--orbit", 4, *SIZE,
            "--movie", tmp_path / "{stem}.gif")
    assert r.exit_code == 0, r.output
    movie = iio.imread(tmp_path / "ring.gif", index=None)
    assert movie.shape[:3] == (4, 30, 40)
    frames = [np.round(read_image(tmp_path / f"ring_{i}.png") * 255) for i in range(4)]
    # GIF keeps at most 256 colours: each movie frame matches its PNG frame closely.
    for i, frame in enumerate(frames):
        assert np.abs(movie[i][..., :3].astype(float) - frame).mean() < 4.0
    assert "movie: " in r.output
    pytest.importorskip("imageio_ffmpeg")
    import imageio_ffmpeg

    r = run(meshes["ring"], "-o", tmp_path / "{stem}_{frame}.png", "--orbit", 4, *SIZE,
            "--movie", tmp_path / "{stem}.mp4")
    assert r.exit_code == 0, r.output
    assert summary_of(tmp_path)["counts"]["skipped"] == 4  # the frames were current
    assert imageio_ffmpeg.count_frames_and_secs(str(tmp_path / "ring.mp4"))[0] == 4


# ---- A Dask cluster on this machine -----------------------------------------------------------

@contextlib.contextmanager
def dask_cluster(folder, workers=2):
    """A scheduler and `workers` worker processes (1 thread each, no nanny, so a killed worker
    stays dead) on 127.0.0.1, stopped after CLUSTER_LIFE_S at the latest; yields (address,
    {worker address: pid}, scheduler process); stops them all."""
    import threading

    distributed = pytest.importorskip("distributed")
    scheduler_file = os.path.join(folder, "scheduler.json")
    env = dict(os.environ, OMP_WAIT_POLICY="PASSIVE")
    procs = [subprocess.Popen([sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1",
                               "--port", "0", "--no-dashboard", "--scheduler-file",
                               scheduler_file], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]

    def stop():
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()

    watchdog = threading.Timer(CLUSTER_LIFE_S, stop)
    watchdog.daemon = True
    watchdog.start()
    try:
        deadline = time.monotonic() + CLUSTER_START_S
        while not os.path.exists(scheduler_file) and time.monotonic() < deadline:
            time.sleep(0.1)
        for _ in range(workers):
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "dask", "worker", "--scheduler-file", scheduler_file,
                 "--nthreads", "1", "--no-nanny", "--no-dashboard", "--host", "127.0.0.1"],
                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with distributed.Client(scheduler_file=scheduler_file,
                                timeout=CLUSTER_START_S) as client:
            client.wait_for_workers(workers, timeout=CLUSTER_START_S)
            pids = client.run(os.getpid)
            address = client.scheduler.address
        # No other client in this process while a batch runs (two share one event loop badly).
        yield address, pids, procs[0]
    finally:
        watchdog.cancel()
        stop()
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=20)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    with dask_cluster(str(tmp_path_factory.mktemp("cluster"))) as found:
        yield found


def test_a_dask_cluster_gives_the_local_pixels_and_a_rerun_skips(tmp_path, meshes, cluster):
    address, _, _ = cluster
    args = ("--orbit", 4, "--shading", "gouraud,adaptive", "--threads", 1, *SIZE)
    assert run(meshes["ring"], "-o", tmp_path / "local" / "{shading}_{frame}.png", *args
               ).exit_code == 0
    template = tmp_path / "dask" / "{shading}_{frame}.png"
    t = time.monotonic()
    r = run(meshes["ring"], "-o", template, *args, "--scheduler", address)
    assert r.exit_code == 0, r.output
    assert time.monotonic() - t < CLUSTER_START_S
    summary = summary_of(tmp_path / "dask")
    assert summary["counts"]["done"] == 8 and summary["ran_in"] == f"dask {address}"
    assert all(j["worker"].split(":")[1] != str(os.getpid()) for j in summary["jobs"])
    _assert_same_pixels(tmp_path / "local", tmp_path / "dask", 8)
    r = run(meshes["ring"], "-o", template, *args, "--scheduler", address)
    assert r.exit_code == 0 and summary_of(tmp_path / "dask")["counts"] == {
        "done": 0, "skipped": 8, "failed": 0}


def test_a_worker_killed_mid_batch_costs_no_frame(tmp_path, meshes):
    from gouraud.batch import run_batch


    settings = dict(width=160, height=120, threads=1)
    frames = 24
    local = run_batch([meshes["ring"]], str(tmp_path / "local" / "{frame}.png"),
                      ("adaptive",), frames, settings)
    assert local["counts"]["done"] == frames
    with dask_cluster(str(tmp_path)) as (address, pids, _):
        killed = []

        def on_record(record):
            # The worker that sent the first result has its next task by now (Dask hands
            # a one-thread worker up to two): it dies in the middle of the batch.
            if not killed:
                killed.append(int(record["worker"].rsplit(":", 1)[1]))
                os.kill(killed[0], signal.SIGKILL)

        summary = run_batch([meshes["ring"]], str(tmp_path / "dask" / "{frame}.png"),
                            ("adaptive",), frames, settings, scheduler=address,
                            on_record=on_record)
    assert killed[0] in pids.values()
    assert len(killed) == 1
    with pytest.raises(ProcessLookupError):
        os.kill(killed[0], 0)
    assert summary["counts"] == {"done": frames, "skipped": 0, "failed": 0}, [
        j["error"] for j in summary["jobs"] if j["error"]]
    _assert_same_pixels(tmp_path / "local", tmp_path / "dask", frames)


def test_a_scheduler_lost_mid_batch_fails_the_rest_in_one_line_each(tmp_path, meshes):
    out = tmp_path / "out"
    with dask_cluster(str(tmp_path), workers=1) as (address, _, scheduler):
        proc = subprocess.Popen(
            [sys.executable, "-m", "gouraud_cli.main", "batch", meshes["ring"], "-o",
             str(out / "{frame:03d}.png"), "--orbit", "400", "--width", "160", "--height", "120",
             "--threads", "1", "--scheduler", address], stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + CLUSTER_START_S
        while len(outputs(out)) < 5 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        scheduler.kill()  # mid-batch: frames are being written, most are still to come
        stdout, stderr = proc.communicate(timeout=CLUSTER_START_S)
    assert proc.returncode == 1, stderr
    assert "Traceback" not in stderr
    counts = summary_of(out)["counts"]
    # A frame written as the scheduler died may not have been reported: then it counts failed
    # (and is rendered again next time), as the journal does not know it.
    assert counts["failed"] >= 1 and counts["done"] + counts["failed"] == 400
    lines = stderr.splitlines()
    assert lines[-1].startswith(f"batch: {counts['done']} done, 0 skipped, {counts['failed']} failed")
    errors = [line for line in lines if line.strip()][:-1]
    assert len(errors) == counts["failed"]
    assert all(line.startswith(f"error: {meshes['ring']}: not rendered: ") for line in errors)


def test_scheduler_errors_are_one_line(tmp_path, meshes, monkeypatch):
    from gouraud.batch import execute

    r = run(meshes["ball"], "-o", tmp_path / "{stem}.png", "--scheduler", "tcp://x:1",
            "--workers", 2)
    assert r.exit_code == 1 and "give one" in r.output
    with monkeypatch.context() as patch:
        patch.setitem(sys.modules, "distributed", None)  # as where the extra is absent
        r = run(meshes["ball"], "-o", tmp_path / "{stem}.png", "--scheduler",
                "tcp://127.0.0.1:9")
        assert r.exit_code == 1 and "needs Dask: pip install" in r.output
    assert "Traceback" not in r.output
    pytest.importorskip("distributed")  # the rest needs the dask extra
    monkeypatch.setattr(execute, "CONNECT_TIMEOUT", 2)
    r = run(meshes["ball"], "-o", tmp_path / "{stem}.png", "--scheduler", "tcp://127.0.0.1:9")
    assert r.exit_code == 1 and "--scheduler tcp://127.0.0.1:9: cannot connect" in r.output
    assert "Traceback" not in r.output
