"""Classify triangles by where the specular highlight crosses them and split them (METHOD.md).

common.py holds the conventions and what both methods share; paper.py is the paper's method as
written and pieces.py its piece emission; refine.py is the robust method (the adaptive mode),
refine_error.py and refine_bound.py its error estimate and bound; warmup.py compiles either
method's kernels.
"""
from ..geometry.edges import mesh_edges  # noqa: F401
from ..types import SplitResult  # noqa: F401
from .common import CLASS_INTERIOR, CLASS_UNSPLIT  # noqa: F401
from .paper import split_paper  # noqa: F401
from .warmup import warm_up_splits  # noqa: F401
from .refine import (DEFAULT_REFINE_DEPTH, cap_warning, refine_tables,  # noqa: F401
                     split_refine)
