"""The kernel cache works across processes: a second identical run compiles nothing.

(A closure kernel capturing another compiled function got a new cache key in every process,
so every run recompiled it: seconds per command.)"""
import os
import subprocess
import sys

from tests.conftest import SCENES


def _run(args, env):
    return subprocess.run([sys.executable, "-m", "gouraud_cli.main", *args], env=env,
                          capture_output=True, text=True, timeout=600)


def test_second_run_loads_every_kernel_from_the_cache(tmp_path):
    env = dict(os.environ, NUMBA_DEBUG_CACHE="1")
    for shading in ("gouraud", "phong", "adaptive"):
        args = ["render", os.path.join(SCENES, "lowpoly_sphere.toml"), "--shading", shading,
                "--width", "64", "--height", "48", "-o", str(tmp_path / f"{shading}.png")]
        first = _run(args, env)
        assert first.returncode == 0, first.stderr
        second = _run(args, env)
        assert second.returncode == 0, second.stderr
        saved = [line for line in second.stdout.splitlines() if "data saved" in line]
        assert saved == [], f"{shading}: recompiled on a second run: {saved[:3]}"
        assert any("data loaded" in line for line in second.stdout.splitlines())
