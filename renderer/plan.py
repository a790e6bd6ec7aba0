"""The effect plan: which effects a scene and command call for, derived once, followed by the
pipeline, and reported (what ran as `effects`, what did not and why as `skipped`)."""
import math
from dataclasses import dataclass, replace

import numpy as np

from .types import CULL_AUTO
from .kernels.lighting import TERMS_AMBIENT, TERMS_DIFFUSE, TERMS_SPECULAR
from .modes import LIGHT_FACE, LIGHT_PIXEL, LIGHT_VERTEX, MODES, SPLIT_NONE, Mode

# The lighting-frequency effect of each Mode.light_at, and what it lights (for `skipped`).
LIGHTING_EFFECT = {LIGHT_FACE: "face_lighting", LIGHT_VERTEX: "vertex_lighting",
                   LIGHT_PIXEL: "per_pixel_lighting"}
LIT = {LIGHT_FACE: "faces", LIGHT_VERTEX: "vertices"}


@dataclass(frozen=True)
class EffectPlan:
    effects: tuple            # names of the effects that run, in pipeline order
    skipped: tuple            # (name, reason) for every effect that does not
    mode: Mode                # the shading mode's row (modes.py)
    active_lights: tuple      # indices into scene.lights that contribute any light
    terms: int                # lighting.TERMS_* mask the lighting kernels are specialised for
    split_objects: tuple      # object indices whose faces are classified and split
    per_pixel_lighting: bool  # some lighting per pixel: face normals are needed as fallback
    classify_highlights: bool  # flag highlight faces: Mode.highlight_faces, and specular light
    two_sided: bool
    outputs: tuple            # image outputs written: "color" first
    phong_reference: bool     # also render the Phong reference (for the error map)
    # Back-face culling is decided once the mesh and camera are known (with_culling); until
    # then it is off and unexplained.
    cull_backfaces: bool = False
    cull_reason: str = ""

    def with_culling(self, cull, reason):
        """The plan with the back-face culling decision (backface_culling) in it."""
        if cull:
            return replace(self, effects=self.effects + (CULLING,), cull_backfaces=True,
                           cull_reason=reason)
        return replace(self, skipped=self.skipped + ((CULLING, reason),), cull_backfaces=False,
                       cull_reason=reason)

    def as_dict(self):
        return {"effects": list(self.effects),
                "skipped": [{"effect": e, "reason": r} for e, r in self.skipped]}

    def explain(self):
        """Human-readable plan, one effect a line (for `gouraud render --explain`); an effect
        that runs for a reason (back-face culling) says it."""
        why = {CULLING: self.cull_reason} if self.cull_backfaces else {}
        lines = ["effects:"] + [f"  + {e}: {why[e]}" if e in why else f"  + {e}"
                                for e in self.effects]
        lines += ["skipped:"] + [f"  - {e}: {r}" for e, r in self.skipped]
        return "\n".join(lines)


CULLING = "backface_culling"


def _specular_material(material):
    # Specular needs ks > 0 and a finite exponent (the parser rejects inf; kept for API users).
    return material.ks > 0.0 and np.isfinite(material.shininess)


def plan_effects(scene):
    """EffectPlan for a validated Scene and its [render] settings."""
    settings = scene.render
    shading = settings.shading
    mode = MODES[shading]
    materials = [o.material for o in scene.objects]
    effects, skipped = [], []

    # Ambient
    ambient_on = any(c > 0 for c in scene.ambient)
    if not ambient_on:
        skipped.append(("ambient", "ambient intensity is 0"))
    elif not any(m.ka > 0 and any(c > 0 for c in m.color) for m in materials):
        skipped.append(("ambient", "no material has ka > 0 and a non-black colour"))
        ambient_on = False
    else:
        effects.append("ambient")

    # Lights: a light with zero radiance contributes nothing and is dropped from the kernels.
    any_diffuse = any(m.kd > 0 and any(c > 0 for c in m.color) for m in materials)
    any_specular = any(_specular_material(m) and any(c > 0 for c in m.specular_color)
                       for m in materials)
    active = []
    if not scene.lights:
        skipped.append(("diffuse", "the scene has no lights"))
        skipped.append(("specular", "the scene has no lights"))
    for i, light in enumerate(scene.lights):
        if light.intensity <= 0 or not any(c > 0 for c in light.color):
            skipped.append((f"light[{i}]", "its intensity or colour is zero"))
            continue
        active.append(i)
        if any_diffuse:
            effects.append(f"diffuse[light {i}]")
        else:
            skipped.append((f"diffuse[light {i}]", "no material has kd > 0"))
        if any_specular:
            effects.append(f"specular[light {i}]")
        else:
            skipped.append((f"specular[light {i}]", "no material has ks > 0"))
    with_specular = bool(active) and any_specular
    terms = ((TERMS_AMBIENT if ambient_on else 0) | (TERMS_DIFFUSE if active and any_diffuse else 0)
             | (TERMS_SPECULAR if with_specular else 0))

    # Highlight classification and splitting: only the split modes, only with specular, only
    # on objects whose material has specular.
    split_objects = ()
    if mode.split == SPLIT_NONE:
        skipped.append(("highlight_split", f"shading '{shading}' does not split triangles"))
    elif not with_specular:
        skipped.append(("highlight_split", "the scene has no specular light"))
    else:
        split_objects = tuple(i for i, m in enumerate(materials) if _specular_material(m))
        effects.append(f"highlight_split[{shading}]")
        for i, m in enumerate(materials):
            if i not in split_objects:
                skipped.append((f"highlight_split[object {i}]", "its material has ks = 0"))

    # Lighting frequency
    effects.append(LIGHTING_EFFECT[mode.light_at])
    classify = mode.highlight_faces and with_specular
    if mode.highlight_faces:
        if classify:
            effects.append(f"highlight_classification[{shading}]")
            effects.append("per_pixel_specular[flagged faces]")
        else:
            skipped.append(("per_pixel_specular", "the scene has no specular light"))
    elif mode.light_at != LIGHT_PIXEL:
        skipped.append(("per_pixel_lighting", f"shading '{shading}' lights {LIT[mode.light_at]}"))

    two_sided = any(m.two_sided for m in materials)
    if two_sided:
        effects.append("two_sided_lighting")
    else:
        skipped.append(("two_sided_lighting", "no material is two-sided"))

    outputs = tuple(settings.outputs)
    for kind in outputs:
        effects.append(f"output[{kind}]")
    from .io.scene import OUTPUT_KINDS
    for kind in OUTPUT_KINDS:
        if kind not in outputs:
            skipped.append((f"output[{kind}]", "not requested"))
    reference = "error" in outputs
    if reference:
        effects.append("phong_reference[error map]")
    else:
        skipped.append(("phong_reference", "no comparison or metric was requested "
                        "(the error output and `gouraud compare` render it)"))
    return EffectPlan(effects=tuple(effects), skipped=tuple(skipped), mode=mode,
                      active_lights=tuple(active), terms=terms, split_objects=split_objects,
                      per_pixel_lighting=mode.per_pixel_lighting, classify_highlights=classify,
                      two_sided=two_sided, outputs=outputs, phong_reference=reference)


def backface_culling(scene, world, camera):
    """(cull, reason): whether the raster drops back faces, and why, for a validated Scene, its
    WorldMesh (as loaded: world.shapes) and the Camera it is seen with.

    An explicit render.cull_backfaces wins. "auto" culls only where that cannot change the
    image: every object closed, consistently wound and outward (types.Closure.solid), with a
    one-sided material, and wholly beyond the near plane's reach, so the eye is outside it and
    no near-plane cut opens it. Seen from outside such a solid, a ray enters it through a front
    face before any back face (back faces can only tie at shared silhouette edges)."""
    setting = scene.render.cull_backfaces
    if setting != CULL_AUTO:
        return bool(setting), ("forced on (cull_backfaces = true)" if setting
                               else "forced off (cull_backfaces = false)")
    why = _culling_unsafe(scene, world, camera)
    if why:
        return False, f"{why} (auto)"
    return True, ("every object is closed, consistently wound and outward, and seen from "
                  "outside (auto)")


def _culling_unsafe(scene, world, camera):
    """Why auto culling could change the image, naming the first object it concerns, or None."""
    shapes = world.shapes
    if shapes is None or len(shapes) != len(scene.objects):
        return "the world was built in code without its shapes (world.with_shapes)"
    # Every point of the near plane's rectangle in the frustum lies within this distance of the
    # eye; an object farther than that from the eye is neither around it nor cut by the plane.
    tan_y = math.tan(math.radians(camera.fov_y) / 2)
    tan_x = tan_y * scene.width / scene.height
    near_reach = camera.near * math.sqrt(1.0 + tan_x * tan_x + tan_y * tan_y)
    eye = np.asarray(camera.eye, np.float64)
    for index, (obj, shape) in enumerate(zip(scene.objects, shapes)):
        name = f"object {index} ({shape.name})"
        c = shape.closure
        if obj.material.two_sided:
            return f"{name}: its material is two-sided"
        if c is None:
            return f"{name}: its closure is not known"
        if c.open_edges:
            return f"{name}: {c.open_edges} open edges"
        if c.non_manifold_edges:
            return f"{name}: {c.non_manifold_edges} non-manifold edges"
        if c.inconsistent_edges:
            return f"{name}: {c.inconsistent_edges} edges with inconsistent winding"
        if not c.solid:
            return (f"{name}: {c.inward_parts} of its {c.parts} parts wound inside out or "
                    "enclosing no volume")
        gap = np.maximum(np.maximum(shape.box_lo - eye, eye - shape.box_hi), 0.0)
        distance = float(np.sqrt(gap @ gap))
        if distance == 0.0:
            return f"{name}: the eye is inside its bounding box"
        if not distance > near_reach:
            return f"{name}: the near plane reaches into its bounding box"
    return None
