"""The shading modes, one row each: the CLI's choices, the scene check, the effect plan, compare
and the pipeline all read this table, so a new mode is a new row (and its kernels).

Import-light on purpose (no numpy, no numba): the CLI builds its `--shading` choice from it, and
`gouraud --help` must stay instant.
"""
from typing import NamedTuple

# Pixel-kernel ids (Mode.pixel_kernel): which pixel pass kernels/tiles.py runs (the keys of its
# SHADE table; the tile kernel is compiled for each id's pass on its first use only).
MODE_FLAT = 0
MODE_GOURAUD = 1
MODE_PHONG = 2
MODE_HYBRID = 3

# Mode.split: how triangles are classified and split before lighting.
SPLIT_NONE = "none"
SPLIT_PAPER = "paper"          # METHOD.md as written, per triangle
SPLIT_ADAPTIVE = "adaptive"    # per shared edge, refined in passes

# Mode.light_at: where the lighting model is evaluated.
LIGHT_FACE = "face"
LIGHT_VERTEX = "vertex"
LIGHT_PIXEL = "pixel"


class Mode(NamedTuple):
    name: str
    split: str              # SPLIT_*
    light_at: str           # LIGHT_*
    pixel_kernel: int       # MODE_*: what the pixel pass interpolates
    help: str               # one line for `gouraud render --help`
    edge_table: bool = False       # its split or classification starts from the mesh edge
                                   # table, so load_world builds it once (view-independent)
    highlight_faces: bool = False  # flags faces with one pass of the adaptive classifier and
                                   # lights their specular per pixel (the rest as light_at says)
    baseline: bool = False         # a benchmark baseline, not a method under study
    reference: bool = False        # the exact answer the others are measured against

    @property
    def per_pixel_lighting(self):
        """True if some of its lighting is evaluated per pixel."""
        return self.light_at == LIGHT_PIXEL or self.highlight_faces

    @property
    def split_kernels(self):
        """Whose classify/split kernels of the highlight package it runs (SPLIT_*; SPLIT_NONE:
        none): its split's, or the adaptive classifier's that flags highlight faces."""
        return SPLIT_ADAPTIVE if self.highlight_faces else self.split

    @property
    def uses_split_kernels(self):
        """True if it runs the highlight package's classify/split kernels."""
        return self.split_kernels != SPLIT_NONE


ROWS = (
    Mode("flat", SPLIT_NONE, LIGHT_FACE, MODE_FLAT,
         help="one colour per face, lit at its centroid"),
    Mode("gouraud", SPLIT_NONE, LIGHT_VERTEX, MODE_GOURAUD, help="vertex colours interpolated"),
    Mode("paper", SPLIT_PAPER, LIGHT_VERTEX, MODE_GOURAUD,
         help="the paper's highlight split as written, then Gouraud"),
    Mode("adaptive", SPLIT_ADAPTIVE, LIGHT_VERTEX, MODE_GOURAUD, edge_table=True,
         help="the robust highlight split, then Gouraud"),
    Mode("phong", SPLIT_NONE, LIGHT_PIXEL, MODE_PHONG, reference=True,
         help="per-pixel lighting, the reference"),
    Mode("hybrid", SPLIT_NONE, LIGHT_VERTEX, MODE_HYBRID, edge_table=True, highlight_faces=True,
         baseline=True,
         help="a benchmark baseline: Gouraud, plus per-pixel specular on the faces adaptive flags"),
)

MODES = {m.name: m for m in ROWS}


def split_free(mode):
    """The name of the mode that renders as `mode` does without its split kernels: itself if it
    has none, its twin for a split mode (adaptive, paper: gouraud), None if there is none
    (hybrid flags faces with the split's classifier)."""
    if not mode.uses_split_kernels:
        return mode.name
    for row in ROWS:
        if (not row.uses_split_kernels and row.light_at == mode.light_at
                and row.pixel_kernel == mode.pixel_kernel and not row.highlight_faces):
            return row.name
    return None
SHADING_MODES = tuple(MODES)
DEFAULT_MODE = "gouraud"
REFERENCE = next(m.name for m in ROWS if m.reference)
