"""Many frames, many meshes: `gouraud batch` as a library (jobs, journal, execution, movies)."""
from .jobs import TEMPLATE_FIELDS, orbit_camera, parse_shadings  # noqa: F401
from .run import SUMMARY_NAME, run_batch  # noqa: F401
