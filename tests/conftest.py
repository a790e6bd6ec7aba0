import os

import numpy as np
import pytest

SHARED = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "..", "shared")
SHARED_MESHES = os.path.normpath(os.path.join(SHARED, "meshes"))
PROJECT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENES = os.path.join(PROJECT, "scenes")


def shared_mesh(name):
    """Path to a mesh in ../shared/meshes, or skip the test cleanly where it is absent."""
    path = os.path.join(SHARED_MESHES, name)
    if not os.path.isfile(path):
        pytest.skip(f"../shared/meshes/{name} is not available")
    return path


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
