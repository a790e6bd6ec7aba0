"""The library's import arrows point one way (read from the source with `ast`, nothing imported):
no module imports a module of a higher layer, nothing but the top imports the driver, and
modules with jitted kernels import no I/O library."""
import ast
import functools
import os

from tests.conftest import PROJECT

LIBRARY = os.path.join(PROJECT, "renderer")
PACKAGE = "gouraud"

# Lowest first; a module may import its own layer and the ones below. A subpackage's modules
# (and its __init__) sit in its folder's layer; a top-level module sits where its name is
# listed, else in DEFAULT_LAYER. A new folder must be placed here.
LAYERS = (
    ("base", {"errors", "jit", "modes", "types"}),       # no stage: what every layer shares
    ("kernels", {"kernels"}),                            # jitted array-in, array-out steps
    ("geometry", {"geometry"}),                          # camera, mesh repair, edge table
    ("highlight", {"highlight"}),                        # classify and split
    ("io", {"io"}),                                      # files: scenes, meshes, images
    ("stages", {"plan", "world", "surface", "outputs", "stats", "debug_view", "metrics",
                "memory"}),                              # what the driver calls, Python side
    ("driver", {"pipeline"}),                            # render(): the stages in order
    ("top", {"api", "compare", "warmup", "render_api", "batch", "__init__"}),  # callers of render()
)
DEFAULT_LAYER = "stages"
DRIVER = "pipeline"
TOP = "top"
IO_LIBRARIES = {"OpenImageIO", "trimesh", "click"}
# Jitted modules that may import an I/O library, only inside functions (so loading their
# kernels never loads it), with the reason.
JIT_IO_ALLOWED_IN_FUNCTIONS = {
    "io.image": "the 8-bit sRGB encode kernel sits beside the image writer, its one user",
}
# Upward imports allowed inside functions only (never when the module loads), with the reason.
# Remove an entry once nothing needs it.
UPWARD_ALLOWED_IN_FUNCTIONS = {
}

RANK = {name: rank for rank, (name, _) in enumerate(LAYERS)}
_parse = functools.lru_cache(maxsize=None)(ast.parse)  # the tests below re-check the real tree


def module_name(relpath):
    """'kernels/raster.py' -> 'kernels.raster'; 'kernels/__init__.py' -> 'kernels';
    '__init__.py' -> '__init__'."""
    parts = relpath[:-len(".py")].split(os.sep)
    if parts[-1] == "__init__" and len(parts) > 1:
        parts = parts[:-1]
    return ".".join(parts)


def layer_of(module, packages):
    """The layer name of a module, or None for a folder LAYERS does not place."""
    first = module.split(".")[0]
    for name, members in LAYERS:
        if first in members:
            return name
    return None if "." in module or first in packages else DEFAULT_LAYER


def library_sources():
    """{module name: source} of every module under renderer/."""
    sources = {}
    for folder, dirs, files in os.walk(LIBRARY):
        dirs[:] = sorted(d for d in dirs if not d.startswith((".", "__")))
        for f in sorted(files):
            if f.endswith(".py"):
                path = os.path.join(folder, f)
                with open(path, encoding="utf-8") as fh:
                    sources[module_name(os.path.relpath(path, LIBRARY))] = fh.read()
    return sources


def imports(module, tree, modules, packages):
    """[(target, internal, in_function, line)]: each import of module's syntax tree. Internal
    targets are module names as module_name gives them ('__init__' for the package itself);
    external ones are top-level package names."""
    package = module.split(".") if module in packages else module.split(".")[:-1]
    if module == "__init__":
        package = []
    def internal(parts):
        return ".".join(parts) if parts else "__init__"

    def walk(node, nested):
        """(import node, inside a function) for every import below node, in source order.
        Imports are statements, so only statements (and except clauses) are entered."""
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                yield child, nested
            elif isinstance(child, (ast.stmt, ast.excepthandler)):
                yield from walk(child, nested or isinstance(
                    child, (ast.FunctionDef, ast.AsyncFunctionDef)))

    found = []
    for node, nested in walk(tree, False):
        if isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")
                if parts[0] == PACKAGE:
                    found.append((internal(parts[1:]), True, nested, node.lineno))
                else:
                    found.append((parts[0], False, nested, node.lineno))
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                parts = node.module.split(".")
                if parts[0] != PACKAGE:
                    found.append((parts[0], False, nested, node.lineno))
                    continue
                base = parts[1:]
            else:
                base = package[:len(package) - (node.level - 1)] if node.level > 1 else package
                base = base + (node.module.split(".") if node.module else [])
            for alias in node.names:
                # `from .geometry import camera` imports a module; `from .x import name`, x.
                sub = ".".join(base + [alias.name])
                target = sub if sub in modules else internal(base)
                found.append((target, True, nested, node.lineno))
    return found


def violations(sources):
    """Every broken rule in {module name: source}, as readable lines (empty: all hold)."""
    modules = set(sources)
    packages = {m for m, s in sources.items() if "." not in m and any(
        o.startswith(m + ".") for o in modules)}
    problems = []
    for module, source in sorted(sources.items()):
        layer = layer_of(module, packages)
        if layer is None:
            problems.append(f"{module}: folder {module.split('.')[0]}/ has no layer in LAYERS")
            continue
        found = imports(module, _parse(source), modules, packages)
        # Jitted: it imports Numba or the presets (gouraud.jit).
        jitted = any(target == ("jit" if internal else "numba") for target, internal, _, _ in found)
        for target, internal, nested, line in found:
            where = f"{module}:{line}"
            if not internal:
                if jitted and target in IO_LIBRARIES and (
                        not nested or module not in JIT_IO_ALLOWED_IN_FUNCTIONS):
                    problems.append(f"{where}: jitted module imports the I/O library {target}")
                continue
            target_layer = layer_of(target, packages)
            if target_layer is None:
                continue  # reported as the target's own problem
            if nested and (module, target) in UPWARD_ALLOWED_IN_FUNCTIONS:
                continue
            if RANK[target_layer] > RANK[layer]:
                problems.append(f"{where}: {module} ({layer}) imports {target} "
                                f"({target_layer}, a higher layer)")
            if target.split(".")[0] == DRIVER and RANK[layer] < RANK[TOP] and module != DRIVER:
                problems.append(f"{where}: {module} imports the driver {target}; only the top "
                                "layer may")
    return problems


def test_the_library_keeps_its_layers():
    sources = library_sources()
    # The scan saw the library, not an empty folder: every layer but the new ones is populated.
    assert {"kernels.raster", "pipeline", "io.image", "geometry.mesh", "jit"} <= set(sources)
    assert violations(sources) == []


def test_imports_resolve_to_modules():
    sources = {"__init__": "", "api": "", "errors": "", "metrics": "", "geometry": "",
               "geometry.camera": "", "kernels": "", "kernels.raster": "", "kernels.clip": ""}
    modules, packages = set(sources), {"geometry", "kernels"}
    code = ("from . import metrics, __version__\nfrom .geometry import camera\n"
            "from gouraud.kernels.clip import outcode\nimport gouraud.kernels.raster\n"
            "def f():\n    import trimesh\n")
    found = imports("api", ast.parse(code), modules, packages)
    assert [(t, i, n) for t, i, n, _ in found] == [
        ("metrics", True, False), ("__init__", True, False), ("geometry.camera", True, False),
        ("kernels.clip", True, False), ("kernels.raster", True, False),
        ("trimesh", False, True)]
    found = imports("kernels.raster", ast.parse("from .clip import outcode\nfrom ..jit import njit\n"
                                                "from .. import errors\n"), modules, packages)
    assert [t for t, _, _, _ in found] == ["kernels.clip", "jit", "errors"]


def real_with(**extra):
    """The library's sources plus fake modules."""
    sources = library_sources()
    sources.update(extra)
    return sources


def test_a_kernel_importing_io_or_the_driver_fails():
    found = violations(real_with(**{"kernels.fake": "from ..io.image import write_image\n"}))
    assert found == ["kernels.fake:1: kernels.fake (kernels) imports io.image (io, a higher "
                     "layer)"]
    found = violations(real_with(**{"kernels.fake": "def f():\n"
                                                    "    from gouraud.pipeline import render\n"}))
    assert len(found) == 2 and "higher layer" in found[0] and "the driver" in found[1]


def test_a_stage_importing_the_driver_fails():
    found = violations(real_with(plan="from .pipeline import render\n"))
    assert any("plan imports the driver pipeline" in f for f in found)
    # A new top-level module is a stage by default: it may use io/, not the driver.
    assert violations(real_with(newstage="from .io.scene import load_scene\n")) == []
    assert violations(real_with(newstage="from .pipeline import render\n")) != []
    # The top may.
    assert violations(real_with(api="from .pipeline import render\n")) == []


def test_an_allowed_upward_import_only_inside_functions():
    pipeline = library_sources()["pipeline"]
    assert violations(real_with(pipeline=pipeline + "\nfrom .warmup import warm_up\n")) == [
        f"pipeline:{pipeline.count(chr(10)) + 2}: pipeline (driver) imports warmup (top, a "
        "higher layer)"]
    lazy = pipeline + "\n\ndef probe():\n    from .api import render_file\n"
    assert violations(real_with(pipeline=lazy)) != []  # only the listed pair


def test_a_lower_layer_importing_a_higher_one_fails():
    assert violations(real_with(**{"geometry.fake": "from ..highlight import split\n"})) != []
    assert violations(real_with(types="from .io import scene\n")) != []
    # Downward is fine: io reads meshes and repairs them with geometry.
    assert violations(real_with(**{"io.fake": "from ..geometry.mesh import clean_mesh\n"})) == []


def test_a_jitted_module_importing_an_io_library_fails():
    kernel = "from ..jit import njit\n\ndef load():\n    import trimesh\n"
    assert violations(real_with(**{"highlight.fake": kernel})) == [
        "highlight.fake:4: jitted module imports the I/O library trimesh"]
    assert violations(real_with(**{"kernels.fake": "import numba\nimport click\n"})) != []
    # A module with no kernel may (io.mesh_file reads with trimesh).
    assert violations(real_with(**{"io.fake": "def load():\n    import trimesh\n"})) == []
    # The allowed module only inside functions.
    image = library_sources()["io.image"] + "\nimport OpenImageIO\n"
    assert violations(real_with(**{"io.image": image})) != []


def test_a_new_folder_must_be_placed():
    assert violations(real_with(**{"shaders": "", "shaders.x": "import numpy\n"})) == [
        "shaders: folder shaders/ has no layer in LAYERS",
        "shaders.x: folder shaders/ has no layer in LAYERS"]
