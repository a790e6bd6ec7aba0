import atexit
import os
import shutil
import tempfile

import numpy as np
import pytest
from hypothesis import settings

# Property tests draw the same examples on every run (CI must not pass or fail by luck);
# HYPOTHESIS_PROFILE=explore draws new ones each run to look for fresh counterexamples.
settings.register_profile("repeatable", derandomize=True, database=None)
settings.register_profile("explore")
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))

# The test run asks for passive OpenMP waiting, as the command does (cli/main.py): the library
# itself sets no process-wide setting. Set before numba starts its threads.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from tests import mesh_generators
from tests.real_meshes import PROJECT, mesh_path, missing_reason

SCENES = os.path.join(PROJECT, "scenes")


def shared_mesh(name):
    """Path to the real mesh `name` (tests/real_meshes.py: GOURAUD_TEST_MESHES), or skip the
    test with the reason where it is absent."""
    path = mesh_path(name)
    if path is None:
        pytest.skip(missing_reason(name))
    return path


_GENERATED = {}


def generated_mesh(name):
    """Path to the generated stand-in mesh `name` (tests/mesh_generators.stand_ins), written once
    per test session to a temporary folder."""
    if not _GENERATED:
        folder = tempfile.mkdtemp(prefix="gouraud-generated-")
        atexit.register(shutil.rmtree, folder, True)
        _GENERATED.update(mesh_generators.stand_ins(folder))
    return _GENERATED[name]


# The stand-ins by the role they play, for tests run over shared and generated meshes alike.
GENERATED_NAMES = ("noisy_bumpy_sphere", "bumpy_sphere", "torus", "creased_cylinder", "flat_cube",
                   "scan_with_defects", "uv_sphere_seams")


def any_mesh(name):
    """A generated stand-in by name, else the shared mesh `name` (skipping where absent)."""
    return generated_mesh(name) if name in GENERATED_NAMES else shared_mesh(name)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
