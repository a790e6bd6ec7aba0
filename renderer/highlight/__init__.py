"""Classify triangles by where the specular highlight crosses them and split them."""
from .split import (CLASS_INTERIOR, CLASS_UNSPLIT, DEFAULT_MAX_DEPTH, SplitResult,  # noqa: F401
                    mesh_edges, split_adaptive, split_paper, warm_up_splits)
