"""The statistics of one render (README "Stats JSON"; the key names are a public interface)."""
from .kernels.lighting import TERMS_AMBIENT, TERMS_DIFFUSE, TERMS_SPECULAR


def terms_name(terms):
    """'ambient+diffuse+specular' style name of a TERMS_* mask (the kernel specialisation)."""
    names = [n for bit, n in ((TERMS_AMBIENT, "ambient"), (TERMS_DIFFUSE, "diffuse"),
                              (TERMS_SPECULAR, "specular")) if terms & bit]
    return "+".join(names) or "none"


def render_stats(scene, plan, camera, source_world, split, lighting, tris, covered, timings):
    """The stats dict of RenderResult: the split's counts (split modes), highlight_faces (modes
    that flag them), the plan (effects, skipped), then the render's own figures; timings:
    {stage: ms}."""
    stats = dict(split.stats) if split is not None else {}
    if plan.mode.highlight_faces:
        stats["highlight_faces"] = int(lighting.face_flag.sum())
    stats.update(plan.as_dict())
    stats.update(backfaces_culled=plan.cull_backfaces, backface_culling=plan.cull_reason)
    stats.update(lighting_terms=terms_name(plan.terms), shading=plan.mode.name,
                 width=scene.width, height=scene.height,
                 triangles_in=len(source_world.faces),
                 triangles_rasterized=int(len(tris.face)),
                 pixels_covered=covered,
                 camera=dict(eye=list(map(float, camera.eye)),
                             target=list(map(float, camera.target)), fov_y=camera.fov_y,
                             near=camera.near, far=camera.far),
                 timings_ms=timings)
    return stats
