"""Classify triangles by where the specular highlight crosses them and split them (METHOD.md).

common.py holds the conventions and what both methods share; paper.py is the paper's method as
written; adaptive.py the robust method's decisions, filters.py its conservative pre-filters,
split.py its driver; pieces.py turns decisions into pieces; warmup.py compiles them all.
"""
from ..geometry.edges import mesh_edges  # noqa: F401
from ..types import SplitResult  # noqa: F401
from .common import CLASS_INTERIOR, CLASS_UNSPLIT, DEFAULT_MAX_DEPTH  # noqa: F401
from .paper import split_paper  # noqa: F401
from .split import split_adaptive  # noqa: F401
from .warmup import warm_up_splits  # noqa: F401
from .refine import (DEFAULT_REFINE_DEPTH, cap_warning, refine_tables,  # noqa: F401
                     split_refine)
