import os

import numpy as np
import pytest

from tests.real_meshes import PROJECT, mesh_path, missing_reason

SCENES = os.path.join(PROJECT, "scenes")


def shared_mesh(name):
    """Path to the real mesh `name` (tests/real_meshes.py: GOURAUD_TEST_MESHES), or skip the
    test with the reason where it is absent."""
    path = mesh_path(name)
    if path is None:
        pytest.skip(missing_reason(name))
    return path


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
