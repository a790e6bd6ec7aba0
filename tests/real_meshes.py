"""Where tests and benchmarks find the real (shared) meshes: the one setting
GOURAUD_TEST_MESHES, a folder; default ../shared/meshes beside the project. A relative path is
taken from the project root, so the answer does not depend on the working directory.
No pytest import: the benchmarks use this module too."""
import os

PROJECT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SETTING = "GOURAUD_TEST_MESHES"
DEFAULT = os.path.join("..", "shared", "meshes")


def meshes_dir():
    """The folder GOURAUD_TEST_MESHES names (absolute, normalized); it may not exist."""
    return os.path.normpath(os.path.join(PROJECT, os.environ.get(SETTING) or DEFAULT))


def mesh_path(name):
    """Path to the real mesh `name`, or None where the folder does not hold it."""
    path = os.path.join(meshes_dir(), name)
    return path if os.path.isfile(path) else None


def missing_reason(name):
    """Why a test or benchmark that needs mesh `name` cannot run."""
    return (f"{SETTING}={meshes_dir()} has no {name}; set it to a folder of the shared meshes "
            "(README.md, Tests: what it holds and where the public meshes come from)")
