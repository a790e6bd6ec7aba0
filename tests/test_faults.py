"""Faults while writing: a full disk (a real one, a small tmpfs), a signal at a chosen stage, an
OpenImageIO failure, concurrent writers. Each must end in one `error:` line, a non-zero exit,
every old file byte-identical and no temporary file left."""
import errno
import os
import shutil
import signal
import subprocess
import sys
import re
import textwrap
import time
from typing import NamedTuple

import numpy as np
import pytest
from click.testing import CliRunner

from gouraud.errors import UserError
from gouraud.io import atomic
from gouraud.io import image as image_io
from gouraud_cli.main import main
from tests.conftest import SCENES
from tests.render_helpers import read_image

SCENE = os.path.join(SCENES, "shapes.toml")
# Written by the tests that fill the disk: every format's file is well over the free space they
# leave (12 KB); the good file before it is a 64x48 render.
BIG = ("--width", "640", "--height", "480")
SMALL = ("--width", "64", "--height", "48")
NO_SPACE = "no space left on device"
# The notice the CLI prints when a kernel compiles (its first use: an empty cache).
COMPILE_NOTICE = "compiling kernels"


class Run(NamedTuple):
    returncode: int
    stderr: str


def gouraud(*args, script=None, process=True):
    """Run `gouraud` with args: in a new process (script: Python run there first, e.g. to install
    a hook), or with click's CliRunner in this one (process=False: no start-up cost)."""
    args = [str(a) for a in args]
    if not process:
        result = CliRunner().invoke(main, args)
        return Run(result.exit_code, result.output)  # the command's stdout is empty
    code = (script or "") + "\nfrom gouraud_cli.main import main\nmain(sys.argv[1:], 'gouraud')\n"
    done = subprocess.run([sys.executable, "-c", "import sys\n" + code, *args],
                          capture_output=True, text=True, timeout=300)
    return Run(done.returncode, done.stderr)


def assert_one_error(proc, code, *fragments):
    assert proc.returncode == code, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = [l for l in proc.stderr.strip().splitlines()
             if not l.startswith(COMPILE_NOTICE) and not l.startswith("signal at ")]
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


def temporaries(*folders):
    return [n for f in folders for n in os.listdir(f) if n.startswith(atomic.TEMP_PREFIX)]


def snapshot(folder):
    """{name: bytes} of every file in folder."""
    return {n: open(os.path.join(folder, n), "rb").read() for n in sorted(os.listdir(folder))}


# ---- A real full disk ------------------------------------------------------------------------

@pytest.fixture
def small_disk(tmp_path):
    """A folder on a fresh 1 MiB tmpfs, unmounted afterwards; skips where mounting is not
    possible (not root, no mount command, no permission in this container)."""
    if os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root")
    if shutil.which("mount") is None:
        pytest.skip("no mount command")
    folder = tmp_path / "disk"
    folder.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(folder)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
    try:
        yield folder
    finally:
        if subprocess.run(["umount", str(folder)], capture_output=True).returncode != 0:
            subprocess.run(["umount", "-l", str(folder)], capture_output=True)


def fill(folder, leave=0):
    """Fill folder's file system with a file `filler`, leaving `leave` bytes free (rounded by the
    file system to whole pages). Returns the filler's path."""
    path = os.path.join(folder, "filler")
    fd = os.open(path, os.O_WRONLY | os.O_CREAT, 0o644)
    try:
        for block in (1 << 16, 1 << 9, 1):
            try:
                while True:
                    os.write(fd, b"\0" * block)
            except OSError as exc:
                assert exc.errno == errno.ENOSPC, exc
    finally:
        os.close(fd)
    os.truncate(path, os.path.getsize(path) - leave)
    st = os.statvfs(folder)
    assert st.f_bavail * st.f_frsize <= leave + st.f_frsize, "the disk did not fill"
    return path


@pytest.mark.parametrize("ext", [".png", ".jpg", ".exr", ".tif", ".webp"])
def test_full_disk_keeps_the_old_image(small_disk, ext):
    # JPEG and WebP in a process of their own: should their writers reach the full disk, libjpeg
    # calls exit() and WebP's loops forever (the subprocess has a timeout).
    process = ext in (".jpg", ".webp")
    out = small_disk / f"good{ext}"
    assert gouraud("render", SCENE, "-o", out, *SMALL, process=process).returncode == 0
    filler = fill(small_disk, leave=12 * 1024)  # the write fails part-way, not at its start
    before = snapshot(small_disk)
    proc = gouraud("render", SCENE, "-o", out, *BIG, process=process)
    assert_one_error(proc, 1, f"{out}: cannot write: {NO_SPACE}")
    assert snapshot(small_disk) == before  # old image byte-identical, no temporary file
    # The same command succeeds once there is room: the failure was the full disk.
    os.remove(filler)
    assert gouraud("render", SCENE, "-o", out, *BIG, process=process).returncode == 0
    assert out.read_bytes() != before[out.name] and temporaries(small_disk) == []


def test_full_disk_keeps_the_old_stats_json_and_image(small_disk, tmp_path):
    folder = tmp_path / "images"  # on an ordinary disk: its write succeeds, but waits
    folder.mkdir()
    image, stats = folder / "good.png", small_disk / "stats.json"
    args = ("render", SCENE, "-o", image, "--stats-json", stats)
    assert gouraud(*args, *SMALL, process=False).returncode == 0
    fill(small_disk)
    before, images_before = snapshot(small_disk), snapshot(folder)
    proc = gouraud(*args, *BIG, process=False)
    assert_one_error(proc, 1, f"{stats}: cannot write: {NO_SPACE}")
    assert snapshot(small_disk) == before
    assert snapshot(folder) == images_before  # all or nothing: the image is not replaced either


@pytest.mark.parametrize("ext", [".png", ".exr", ".tif"])
def test_full_disk_without_the_memory_stage(small_disk, monkeypatch, ext):
    # Where there is no memfd, OpenImageIO writes the temporary file itself and its reports are
    # all there is (PNG's write_image() returns True on a full disk: has_error() tells). Not
    # JPEG: its libjpeg exits the process.
    out = small_disk / f"good{ext}"
    image_io.write_image(str(out), np.full((48, 64, 3), 0.5, np.float32))
    fill(small_disk, leave=12 * 1024)
    before = snapshot(small_disk)
    rng = np.random.default_rng(1)  # noise: no format compresses it into 12 KB
    monkeypatch.setattr(image_io, "_can_stage_in_memory", lambda: False)
    with pytest.raises(UserError, match="^" + re.escape(f"{out}: cannot write image (")):
        image_io.write_image(str(out), rng.random((300, 400, 3), dtype=np.float32))
    assert snapshot(small_disk) == before


# ---- Signals at a chosen stage ----------------------------------------------------------------

# Installed in the render's process: at the chosen stage it lists the output folder on stderr and
# sends the signal to its own process (Python runs the handler at once, in this function).
HOOK = textwrap.dedent("""
    import os, signal
    import gouraud.api, gouraud.io.atomic as atomic, gouraud.io.image as image
    import gouraud.kernels.tiles as tiles
    SIG, STAGE, FOLDER = getattr(signal, sys.argv.pop(1)), sys.argv.pop(1), sys.argv.pop(1)

    def hook(module, name):
        real = getattr(module, name)
        def stop(*args, **kwargs):
            listing = " ".join(sorted(os.listdir(FOLDER)))
            print(f"signal at {STAGE}: {listing}", file=sys.stderr, flush=True)
            os.kill(os.getpid(), SIG)
            return real(*args, **kwargs)
        # Every module that imported the function by name calls it through its own global.
        for m in list(sys.modules.values()):
            if getattr(m, "__name__", "").startswith("gouraud") and getattr(m, name, None) is real:
                setattr(m, name, stop)

    # render: before the tile pass; image: the image's temporary file exists, OpenImageIO is
    # about to write; stats: the image is complete and waits as a temporary file.
    hook(*{"render": (tiles, "render_image"), "image": (image, "_create_output"),
           "stats": (atomic, "write_text")}[STAGE])
""")


@pytest.mark.parametrize("sig, stage", [(signal.SIGINT, "render"), (signal.SIGINT, "image"),
                                        (signal.SIGTERM, "render"), (signal.SIGTERM, "image"),
                                        (signal.SIGTERM, "stats")],
                         ids=["SIGINT-render", "SIGINT-image", "SIGTERM-render", "SIGTERM-image",
                              "SIGTERM-stats"])
def test_signal_at_a_stage_keeps_the_old_files(tmp_path, sig, stage):
    code, message = {signal.SIGINT: (130, "error: interrupted"),
                     signal.SIGTERM: (143, "error: terminated")}[sig]
    image, stats = tmp_path / "good.png", tmp_path / "stats.json"
    image.write_bytes(b"old image")
    stats.write_bytes(b"old stats")
    before = snapshot(tmp_path)
    depth = tmp_path / "depth.exr"  # a new output: it must not appear
    proc = gouraud(sig.name, stage, tmp_path, "render", SCENE, "-o", image, "--stats-json",
                   stats, "--depth", depth, *SMALL, script=HOOK)
    assert_one_error(proc, code, message)
    seen = [l for l in proc.stderr.splitlines() if l.startswith(f"signal at {stage}: ")]
    assert len(seen) == 1, proc.stderr  # the hook fired, once
    if stage != "render":  # the signal came while a temporary file existed
        assert atomic.TEMP_PREFIX in seen[0], seen
    assert snapshot(tmp_path) == before


def test_held_signals_wait_for_the_end_of_the_block():
    # How a second Ctrl-C during a cleanup (or the final renames) waits until it is done.
    script = textwrap.dedent("""
        import os, signal
        from gouraud.io import atomic
        with atomic._signals_held():
            os.kill(os.getpid(), signal.SIGINT)
            print("block finished", flush=True)
        print("not reached", flush=True)
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120)
    assert proc.stdout == "block finished\n" and "KeyboardInterrupt" in proc.stderr, proc


# ---- OpenImageIO failing in other ways ---------------------------------------------------------

class FakeOutput:
    """An ImageOutput that behaves as the real one except for the failure `fault` names."""

    def __init__(self, real, fault):
        self.real, self.fault = real, fault

    def open(self, *args):
        return self.real.open(*args)

    @property
    def has_error(self):
        return self.fault == "has_error" or self.real.has_error

    def write_image(self, pixels):
        if self.fault == "raises":
            raise RuntimeError("an exception inside OpenImageIO (simulated)")
        return self.real.write_image(pixels)

    def close(self):
        return self.real.close() and self.fault != "close"

    def geterror(self):
        return f"{self.fault} (simulated)\nsecond line"


@pytest.mark.parametrize("fault, error", [("has_error", UserError), ("close", UserError),
                                          ("raises", RuntimeError)])
@pytest.mark.parametrize("staged", [True, False])
def test_openimageio_failure_keeps_the_old_image(tmp_path, monkeypatch, fault, error, staged):
    out = tmp_path / "keep.png"
    out.write_bytes(b"old image")
    real_create = image_io._create_output
    monkeypatch.setattr(image_io, "_create_output", lambda p: FakeOutput(real_create(p), fault))
    monkeypatch.setattr(image_io, "_can_stage_in_memory", lambda: staged)
    with pytest.raises(error) as caught:
        image_io.write_image(str(out), np.zeros((4, 4, 3), np.float32))
    if error is UserError:
        assert str(caught.value) == f"{out}: cannot write image ({fault} (simulated))"
    assert out.read_bytes() == b"old image" and temporaries(tmp_path) == []


def test_staged_and_direct_writes_give_the_same_bytes(tmp_path, monkeypatch):
    rng = np.random.default_rng(2)
    pixels = rng.random((30, 40, 3), dtype=np.float32)
    for ext in (".png", ".jpg", ".exr", ".tif"):
        image_io.write_image(str(tmp_path / f"staged{ext}"), pixels)
        with monkeypatch.context() as m:
            m.setattr(image_io, "_can_stage_in_memory", lambda: False)
            image_io.write_image(str(tmp_path / f"direct{ext}"), pixels)
        a, b = (read_image(tmp_path / f"{k}{ext}") for k in ("staged", "direct"))
        assert np.array_equal(a, b), ext
        # TIFF holds its DateTime and OpenEXR its capDate, to the second: the two writes may
        # straddle one (seen once in a full run).
        if ext not in (".tif", ".exr"):
            assert (tmp_path / f"staged{ext}").read_bytes() == (tmp_path / f"direct{ext}").read_bytes()


# ---- The atomic writer itself ------------------------------------------------------------------

def test_a_short_write_is_retried_and_a_failing_one_reported(tmp_path, monkeypatch):
    out = tmp_path / "data.json"
    out.write_bytes(b"old")
    real_write, calls = os.write, []

    def short_then_full(fd, data):  # writes one byte per call, then the disk is full
        calls.append(len(data))
        if len(calls) > 3:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_write(fd, bytes(data[:1]))

    monkeypatch.setattr(atomic.os, "write", short_then_full)
    with pytest.raises(UserError, match="^" + re.escape(f"{out}: cannot write: {NO_SPACE}") + "$"):
        atomic.write_json(out, {"a": 1})
    assert calls == [13, 12, 11, 10]  # the 13 bytes of the JSON, one byte per call
    assert out.read_bytes() == b"old" and temporaries(tmp_path) == []
    monkeypatch.setattr(atomic.os, "write", real_write)
    atomic.write_json(out, {"a": 1})
    assert out.read_text() == '{\n  "a": 1\n}\n'


def test_all_or_nothing(tmp_path):
    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    a.write_text("old a")
    with pytest.raises(UserError, match="later failure"):
        with atomic.all_or_nothing():
            atomic.write_text(a, "new a")
            assert a.read_text() == "old a" and len(temporaries(tmp_path)) == 1  # waiting
            atomic.write_text(b, "new b")
            raise UserError("later failure")
    assert snapshot(tmp_path) == {"a.txt": b"old a"}
    with atomic.all_or_nothing():
        atomic.write_text(a, "new a")
        atomic.write_text(b, "new b")
    assert snapshot(tmp_path) == {"a.txt": b"new a", "b.txt": b"new b"}


def test_new_files_get_the_permissions_of_a_plain_open(tmp_path):
    atomic.write_text(tmp_path / "mine.txt", "x")
    with open(tmp_path / "plain.txt", "w") as fh:
        fh.write("x")
    assert (tmp_path / "mine.txt").stat().st_mode == (tmp_path / "plain.txt").stat().st_mode


# ---- Concurrent writers -----------------------------------------------------------------------

WRITER = textwrap.dedent("""
    import sys
    import numpy as np
    from gouraud.io.image import write_image
    pixels = np.load(sys.argv[2])
    for _ in range(200):
        write_image(sys.argv[1], pixels)
""")


def test_concurrent_writers_leave_one_complete_file(tmp_path):
    folder = tmp_path / "out"
    folder.mkdir()
    out = folder / "same.png"
    inputs, expected = [], []
    for value in (0.2, 0.7):
        pixels = np.full((96, 128, 3), value, np.float32)
        pixels[::7] = 1.0 - value  # some structure, so the PNG is a few KB
        inputs.append(tmp_path / f"{value}.npy")
        np.save(inputs[-1], pixels)
        image_io.write_image(str(out), pixels)  # what each writer's file holds, written alone
        expected.append(out.read_bytes())
    out.write_bytes(b"old image")
    writers = [subprocess.Popen([sys.executable, "-c", WRITER, str(out), str(p)]) for p in inputs]
    while any(w.poll() is None for w in writers):  # a reader never sees a partial file
        data = out.read_bytes()
        assert data in (b"old image", *expected), len(data)
        time.sleep(0.001)
    assert [w.returncode for w in writers] == [0, 0]
    assert out.read_bytes() in expected
    assert os.listdir(folder) == ["same.png"]
