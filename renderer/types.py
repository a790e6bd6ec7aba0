"""The arrays that pass between stages, grouped at stage boundaries (Python side only: kernels
take their fields one by one)."""
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from .modes import DEFAULT_MODE


# RenderSettings.cull_backfaces: cull where that cannot change the image (plan.backface_culling).
CULL_AUTO = "auto"


class Closure(NamedTuple):
    """Whether a mesh bounds solids, over positions welded by exact equality (so seams and
    creases join): the view-independent facts that make back-face culling safe
    (geometry.mesh.mesh_closure, found once at load)."""
    open_edges: int          # geometric edges used by one face
    non_manifold_edges: int  # geometric edges used by more than two faces
    inconsistent_edges: int  # directed edges used more than once (two faces wind them alike)
    parts: int = 0           # edge-connected parts; counted only when closed and consistent
    inward_parts: int = 0    # parts among them enclosing zero or negative signed volume

    @property
    def closed(self):
        """Every geometric edge is used by exactly two faces."""
        return self.open_edges == 0 and self.non_manifold_edges == 0

    @property
    def consistent(self):
        """No two faces traverse an edge in the same direction."""
        return self.inconsistent_edges == 0

    @property
    def solid(self):
        """Closed, consistently wound and every part outward: from outside its volume only
        front faces are ever nearest."""
        return self.closed and self.consistent and self.parts > 0 and self.inward_parts == 0


class MeshData(NamedTuple):
    """One mesh file, object space; faces counter-clockwise seen from the front."""
    positions: np.ndarray  # (V, 3) float64
    normals: np.ndarray    # (V, 3) float64, unit
    faces: np.ndarray      # (F, 3) int32
    albedo: np.ndarray | None = None  # (V, 3) float64 linear vertex colours from the file
    closure: Closure | None = None    # None: not known (the arrays did not come from a load)


class LoadReport(NamedTuple):
    """What loading repaired or noticed, for the user's warning line (README "Mesh defects")."""
    dropped_degenerate_faces: int
    repaired_normals: int
    had_file_normals: bool
    dropped_duplicate_faces: int = 0
    non_manifold_edges: int = 0
    inconsistent_winding_edges: int = 0
    ignored: tuple = ()  # materials and textures the file names, none rendered (mesh_file)

    def warning(self, path):
        """One line listing what was repaired or noticed, or None."""
        parts = []
        if self.dropped_degenerate_faces:
            parts.append(f"dropped {self.dropped_degenerate_faces} zero-area faces")
        if self.dropped_duplicate_faces:
            parts.append(f"dropped {self.dropped_duplicate_faces} duplicate faces")
        if self.repaired_normals:
            parts.append(f"repaired {self.repaired_normals} zero-length or non-finite normals")
        if self.non_manifold_edges:
            parts.append(f"{self.non_manifold_edges} non-manifold edges (rendered as they are)")
        if self.inconsistent_winding_edges:
            parts.append(f"{self.inconsistent_winding_edges} edges with inconsistent winding "
                         "(rendered as they are; back-face culling may drop faces)")
        if self.ignored:
            parts.append("not rendered (the scene's material is used): "
                         + ", ".join(self.ignored))
        return f"{path}: " + ", ".join(parts) if parts else None



class WorldMesh(NamedTuple):
    """All scene objects in one indexed mesh, world space."""
    positions: np.ndarray        # (V, 3) float64
    normals: np.ndarray          # (V, 3) float64, unit
    faces: np.ndarray            # (F, 3) int32
    vertex_material: np.ndarray  # (V,) int32
    face_material: np.ndarray    # (F,) int32
    # geometry.edges.mesh_edges(faces, V): the edge table the adaptive split starts from. It
    # depends only on the mesh, not the view, so load_world builds it once for the modes that
    # use it.
    edges: tuple | None = None
    # (V, 3) float64 linear albedo per vertex where some object's file has vertex colours (the
    # others' vertices carry their material's colour), else None: the material's colour.
    vertex_albedo: np.ndarray | None = None
    # One ObjectShape per scene object (load_world), for the back-face culling decision; None:
    # not known (a world built from arrays), so back faces are culled only when asked.
    shapes: tuple | None = None


class ObjectShape(NamedTuple):
    """One scene object as the back-face culling decision sees it (plan.backface_culling)."""
    name: str                # its mesh file's name, for messages
    closure: Closure | None  # its mesh's Closure (winding as placed: a mirror flips both)
    box_lo: np.ndarray       # (3,) float64 world-space bounding box
    box_hi: np.ndarray       # (3,) float64


class SplitResult(NamedTuple):
    """A mesh after the highlight split (highlight/): input vertices first, unchanged."""
    positions: np.ndarray        # (V2, 3) float64, world space
    normals: np.ndarray          # (V2, 3) float64, unit
    vertex_material: np.ndarray  # (V2,) int32
    faces: np.ndarray            # (F2, 3) int32, winding of the parent kept
    face_parent: np.ndarray      # (F2,) int32, input face each piece comes from
    face_class: np.ndarray       # (F2,) int8: first-level split of the parent, 0/2/3/4/5
    face_depth: np.ndarray       # (F2,) int8: pass that produced the piece (0 = original)
    stats: dict


class RenderResult(NamedTuple):
    image: np.ndarray   # (H, W, 3) float32 linear RGB
    stats: dict
    warnings: list
    extras: dict        # e.g. "depth", "split": arrays behind optional outputs


class SceneArrays(NamedTuple):
    """The scene's materials and lights as the kernels take them (world.scene_arrays)."""
    materials: np.ndarray   # (M, MAT_COLUMNS) kernels.lighting table, one row per object
    lights: np.ndarray      # (L, LIGHT_COLUMNS) kernels.lighting table, the active lights only
    ambient: np.ndarray     # (3,) float64, ambient colour * intensity


class Lighting(NamedTuple):
    """What the pixel stage interpolates; arrays a mode does not read are empty."""
    face_rgb: np.ndarray     # (S, F, 3) float64: flat (S: sides, see surface.light_corners)
    vertex_rgb: np.ndarray   # (S, V, 3) float64: gouraud, paper, adaptive, hybrid
    base_rgb: np.ndarray     # (S, V, 3) float64: hybrid's ambient + diffuse
    face_normal: np.ndarray  # (F, 3) float64: flat, and per-pixel lighting's fallback
    face_flag: np.ndarray    # (F,) bool: hybrid's highlight faces


# The scene description, as parsed and validated by io.scene.
@dataclass(frozen=True)
class Camera:
    eye: tuple
    target: tuple
    up: tuple = (0.0, 1.0, 0.0)
    fov_y: float = 40.0
    near: float = 0.1
    far: float = 100.0


@dataclass(frozen=True)
class Framing:
    """How a scene without an explicit camera is framed (geometry.camera.auto_camera): the
    world axis shown upwards, the view direction around it (degrees: azimuth turns the eye
    about `up` towards the screen's right, elevation raises it towards `up`) and the field of
    view."""
    up: tuple = (0.0, 1.0, 0.0)
    fov_y: float = 40.0
    azimuth: float = 0.0
    elevation: float = 0.0


@dataclass(frozen=True)
class Material:
    color: tuple = (0.8, 0.8, 0.8)
    ka: float = 1.0
    kd: float = 0.7
    ks: float = 0.35
    shininess: float = 64.0
    specular_color: tuple = (1.0, 1.0, 1.0)
    two_sided: bool = False


@dataclass(frozen=True)
class Light:
    type: str
    vector: tuple          # direction the light travels (directional) or position (point)
    color: tuple = (1.0, 1.0, 1.0)
    intensity: float = 1.0


@dataclass(frozen=True)
class SceneObject:
    mesh: str              # absolute path
    translate: tuple = (0.0, 0.0, 0.0)
    rotate_deg: tuple = (0.0, 0.0, 0.0)
    scale: tuple = (1.0, 1.0, 1.0)
    material: Material = Material()


@dataclass(frozen=True)
class RenderSettings:
    shading: str = DEFAULT_MODE
    q: float = 0.02
    max_depth: int | None = None     # None: the adaptive method's measured default
    threads: int | None = None       # None: all cores
    cull_backfaces: bool | str = CULL_AUTO  # True, False or CULL_AUTO
    outputs: tuple = ("color",)
    depth_kind: str = "camera"       # the depth output: "camera" (linear) or "window" (0..1)


@dataclass(frozen=True)
class Scene:
    source: str                      # the file the scene came from (for messages)
    width: int = 800
    height: int = 600
    background: tuple = (0.0, 0.0, 0.0)
    camera: Camera | None = None     # None: frame the objects automatically, as `framing` says
    ambient: tuple = (0.05, 0.05, 0.05)   # color * intensity
    lights: tuple = ()
    objects: tuple = ()
    render: RenderSettings = field(default_factory=RenderSettings)
    framing: Framing = Framing()
