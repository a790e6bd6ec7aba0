"""Parse and validate scene files (TOML) and build the default scene for a bare mesh file.

Every error names the file and the key (dotted, e.g. `lights[1].direction`) and is a UserError.
Settings (`--set KEY=VALUE` and the command line's scene flags) are applied to the TOML document
before validation, so they are checked exactly as the file's own keys are; an error a setting
causes names the setting instead of the file (a SettingError).
"""
import copy
import math
import os
from dataclasses import replace

import numpy as np

from ..errors import SettingError, UserError
from ..modes import SHADING_MODES
from ..geometry.camera import key_light_direction
from ..types import (CULL_AUTO, Camera, Framing, Light, Material,  # noqa: F401
                     RenderSettings, Scene, SceneObject)

# Upper bound of every colour component, intensity and ka/kd/ks. Images are float32 (max
# 3.4e38): a product of a few such factors must stay far inside it, and no real scene needs a
# light or a reflectance a million times display white (found by the scene fuzzer: an ambient
# intensity of 4e38 overflowed the image to inf).
MAX_FACTOR = 1e6
# Bound of every coordinate (positions, directions, transforms): far beyond any scene scale the
# renderer is tested at (1e6), far inside float64, so products in the view and projection
# matrices cannot overflow.
MAX_COORD = 1e12

OUTPUT_KINDS = ("color", "depth", "normals", "debug_splits", "error")
# The depth output: linear camera-space depth, or OpenGL's window depth in [0, 1].
DEPTH_KINDS = ("camera", "window")


# Default key light for a bare mesh with the default framing: from the upper left, in front,
# towards the origin (it turns with --up, --azimuth and --elevation: key_light_direction).
KEY_LIGHT = Light("directional", (1.0, -1.0, -1.0), (1.0, 1.0, 1.0), 1.0)

# --up choices: the world axis shown upwards.
UP_AXES = {"+x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0), "+y": (0.0, 1.0, 0.0),
           "-y": (0.0, -1.0, 0.0), "+z": (0.0, 0.0, 1.0), "-z": (0.0, 0.0, -1.0)}


class _Checker:
    """Type and range checks that name the file and the dotted key."""

    def __init__(self, path):
        self.path = path

    def fail(self, key, message):
        raise UserError(f"{self.path}: {key}: {message}")

    def table(self, value, key, allowed):
        if not isinstance(value, dict):
            self.fail(key, f"expected a table, got {_kind(value)}")
        for k in value:
            if k not in allowed:
                close = _close_matches(k, allowed)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                where = f"{key}.{k}" if key else k
                self.fail(where, f"unknown key{hint}; allowed: {', '.join(allowed)}")
        return value

    def number(self, value, key, lo=-math.inf, hi=math.inf, lo_open=False, hi_open=False):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(key, f"expected a number, got {_kind(value)}")
        v = float(value)
        if not math.isfinite(v):
            self.fail(key, f"must be finite, got {value}")
        if v < lo or (lo_open and v == lo) or v > hi or (hi_open and v == hi):
            left = "(" if lo_open else "["
            right = ")" if hi_open else "]"
            self.fail(key, f"{value} is out of range {left}{lo:g}, {hi:g}{right}")
        return v

    def integer(self, value, key, lo, hi):
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(key, f"expected an integer, got {_kind(value)}")
        if not lo <= value <= hi:
            self.fail(key, f"{value} is out of range [{lo}, {hi}]")
        return value

    def vec3(self, value, key, lo=-MAX_COORD, hi=MAX_COORD):
        if not isinstance(value, list) or len(value) != 3:
            self.fail(key, f"expected a list of 3 numbers, got {_kind(value)}")
        return tuple(self.number(x, f"{key}[{i}]", lo=lo, hi=hi) for i, x in enumerate(value))

    def color(self, value, key):
        return self.vec3(value, key, lo=0.0, hi=MAX_FACTOR)

    def factor(self, value, key):
        """A non-negative multiplier: intensity, ka, kd, ks."""
        return self.number(value, key, 0.0, MAX_FACTOR)

    def boolean(self, value, key):
        if not isinstance(value, bool):
            self.fail(key, f"expected true or false, got {_kind(value)}")
        return value

    def cull(self, value, key):
        """A cull_backfaces setting: true, false or "auto" (types.CULL_AUTO)."""
        if not (isinstance(value, bool) or value == CULL_AUTO):
            self.fail(key, f'expected true, false or "{CULL_AUTO}", got {_kind(value)}'
                      + (f" '{value}'" if isinstance(value, str) else ""))
        return value

    def choice(self, value, key, choices):
        if not isinstance(value, str):
            self.fail(key, f"expected a string, got {_kind(value)}")
        if value not in choices:
            close = _close_matches(value, choices)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            self.fail(key, f"'{value}' is not one of {', '.join(choices)}{hint}")
        return value


def _close_matches(word, choices):
    import difflib  # only for error messages

    return difflib.get_close_matches(word, choices, n=1)


def _kind(value):
    return {dict: "a table", list: "a list", str: "a string", bool: "a boolean", int: "an integer",
            float: "a number"}.get(type(value), type(value).__name__)


def _nonzero(check, v, key):
    if np.linalg.norm(v) == 0.0:
        check.fail(key, "must not be the zero vector")
    return v


def parse_scene_text(text, path, settings=()):
    """Scene from TOML text; `path` names the file in messages and anchors relative mesh paths.
    settings: (dotted key, value) pairs applied first (apply_settings)."""
    import tomllib  # here, not at the top: a bare mesh file (the common case) needs no TOML

    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{path}: TOML syntax error: {exc}") from None

    def build(chosen):
        trial = copy.deepcopy(doc)
        apply_settings(trial, chosen)
        return parse_scene_doc(trial, path)
    return _settled(build, settings, path)


def parse_scene_doc(doc, path):
    """Scene from a TOML document (dict), validated; `path` as for parse_scene_text."""
    check = _Checker(path)
    check.table(doc, "", ["image", "camera", "ambient", "lights", "objects", "render"])
    base = os.path.dirname(os.path.abspath(path))
    scene = Scene(source=path)

    image = check.table(doc.get("image", {}), "image", ["width", "height", "background"])
    width = check.integer(image.get("width", scene.width), "image.width", 1, 16384)
    height = check.integer(image.get("height", scene.height), "image.height", 1, 16384)
    background = check.color(image.get("background", list(scene.background)), "image.background")

    camera, framing = (_camera(check, doc["camera"]) if "camera" in doc
                       else (None, Framing()))

    a = check.table(doc.get("ambient", {}), "ambient", ["color", "intensity"])
    ambient_color = check.color(a.get("color", [1.0, 1.0, 1.0]), "ambient.color")
    ambient_intensity = check.factor(a.get("intensity", 0.05), "ambient.intensity")
    ambient = tuple(x * ambient_intensity for x in ambient_color)

    lights = []
    raw_lights = doc.get("lights", [])
    if not isinstance(raw_lights, list):
        check.fail("lights", "expected an array of tables ([[lights]])")
    for i, raw in enumerate(raw_lights):
        lights.append(_light(check, raw, f"lights[{i}]"))

    objects = []
    raw_objects = doc.get("objects", [])
    if not isinstance(raw_objects, list) or not raw_objects:
        check.fail("objects", "expected at least one [[objects]] table with a mesh")
    for i, raw in enumerate(raw_objects):
        key = f"objects[{i}]"
        ob = check.table(raw, key, ["mesh", "transform", "material"])
        if "mesh" not in ob:
            check.fail(f"{key}.mesh", "missing (path to a mesh file, relative to the scene file)")
        if not isinstance(ob["mesh"], str):
            check.fail(f"{key}.mesh", f"expected a string, got {_kind(ob['mesh'])}")
        mesh_path = os.path.normpath(os.path.join(base, ob["mesh"]))
        if not os.path.isfile(mesh_path):
            check.fail(f"{key}.mesh", f"file not found: {mesh_path}")
        tr = check.table(ob.get("transform", {}), f"{key}.transform",
                         ["translate", "rotate_deg", "scale"])
        translate = check.vec3(tr.get("translate", [0.0, 0.0, 0.0]), f"{key}.transform.translate")
        rotate = check.vec3(tr.get("rotate_deg", [0.0, 0.0, 0.0]), f"{key}.transform.rotate_deg")
        raw_scale = tr.get("scale", 1.0)
        if isinstance(raw_scale, list):
            scale = check.vec3(raw_scale, f"{key}.transform.scale")
        else:
            s = check.number(raw_scale, f"{key}.transform.scale", -MAX_COORD, MAX_COORD)
            scale = (s, s, s)
        if any(s == 0.0 for s in scale):
            check.fail(f"{key}.transform.scale", "must not be zero (the mesh would be flat)")
        objects.append(SceneObject(mesh_path, translate, rotate, scale,
                                   _material(check, ob.get("material", {}), f"{key}.material")))

    render = _render_settings(check, doc.get("render", {}))
    return Scene(path, width, height, background, camera, ambient, tuple(lights), tuple(objects),
                 render, framing)


def _camera(check, raw, key="camera"):
    """(Camera or None, Framing) from a [camera] table, checked: with eye and target a fixed
    camera; with neither, framed automatically from the direction azimuth and elevation give."""
    c = check.table(raw, key, ["eye", "target", "up", "fov_y", "near", "far", "azimuth",
                               "elevation"])
    up = _nonzero(check, check.vec3(c.get("up", [0.0, 1.0, 0.0]), f"{key}.up"), f"{key}.up")
    fov = check.number(c.get("fov_y", 40.0), f"{key}.fov_y", 0.0, 180.0, True, True)
    if "eye" not in c and "target" not in c:
        for k in ("near", "far"):
            if k in c:
                check.fail(f"{key}.{k}", "is set automatically for a framed camera "
                                         f"(give {key}.eye and {key}.target to set it)")
        return None, Framing(
            up, fov,
            check.number(c.get("azimuth", 0.0), f"{key}.azimuth", -360.0, 360.0),
            check.number(c.get("elevation", 0.0), f"{key}.elevation", -90.0, 90.0, True, True))
    for k in ("eye", "target"):
        if k not in c:
            check.fail(f"{key}.{k}", f"missing (give both {key}.eye and {key}.target, or "
                                     "neither to frame the objects automatically)")
    for k in ("azimuth", "elevation"):
        if k in c:
            check.fail(f"{key}.{k}", f"only for a camera framed automatically (this one gives "
                                     f"{key}.eye and {key}.target)")
    eye = check.vec3(c["eye"], f"{key}.eye")
    target = check.vec3(c["target"], f"{key}.target")
    view = np.subtract(target, eye)
    if np.linalg.norm(view) == 0.0:
        check.fail(f"{key}.target", f"equals {key}.eye; the camera has no view direction")
    if np.linalg.norm(np.cross(view / np.linalg.norm(view),
                               np.asarray(up) / np.linalg.norm(up))) < 1e-9:
        check.fail(f"{key}.up", "is parallel to the view direction (target - eye)")
    near = check.number(c.get("near", 0.1), f"{key}.near", 0.0, lo_open=True)
    far = check.number(c.get("far", 100.0), f"{key}.far", 0.0, lo_open=True)
    if near >= far:
        check.fail(f"{key}.near", f"must be less than {key}.far ({near:g} >= {far:g})")
    return Camera(eye, target, up, fov, near, far), Framing()


def _light(check, raw, key):
    """Light from a [[lights]] table, checked."""
    lt = check.table(raw, key, ["type", "direction", "position", "color", "intensity"])
    kind = check.choice(lt.get("type", "directional"), f"{key}.type", ["directional", "point"])
    vec_key = "direction" if kind == "directional" else "position"
    wrong = "position" if kind == "directional" else "direction"
    if wrong in lt:
        check.fail(f"{key}.{wrong}", f"not used by a {kind} light (give {vec_key})")
    if vec_key not in lt:
        check.fail(f"{key}.{vec_key}", f"missing (required for a {kind} light)")
    vec = check.vec3(lt[vec_key], f"{key}.{vec_key}")
    if kind == "directional":
        _nonzero(check, vec, f"{key}.direction")
    return Light(kind, vec, check.color(lt.get("color", [1.0, 1.0, 1.0]), f"{key}.color"),
                 check.factor(lt.get("intensity", 1.0), f"{key}.intensity"))


def checked_settings(where, camera=None, lights=None, material=None):
    """(Camera or None, tuple of Light or None, Material or None) from tables given in code
    (dicts with the scene file's keys, lists or tuples for vectors), checked as a scene file's
    are; errors name `where` and the key. A Camera, Light or Material passes through."""
    check = _Checker(where)
    if camera is not None and not isinstance(camera, Camera):
        camera, _ = _camera(check, _as_toml(camera), "camera")
        if camera is None:
            check.fail("camera", "give eye and target (leave camera out to frame the mesh "
                                 "automatically)")
    if lights is not None:
        if isinstance(lights, (Light, dict)):
            lights = [lights]
        lights = tuple(l if isinstance(l, Light) else _light(check, _as_toml(l), f"lights[{i}]")
                       for i, l in enumerate(lights))
    if material is not None and not isinstance(material, Material):
        material = _material(check, _as_toml(material), "material")
    return camera, lights, material


def scene_tables_changes(scene, where, camera=None, lights=None, material=None):
    """{field: value} replacing scene's camera, lights and every object's material with the
    given tables, checked by checked_settings (None: keep the scene's)."""
    camera, lights, material = checked_settings(where, camera, lights, material)
    changes = {}
    if camera is not None:
        changes["camera"] = camera
    if lights is not None:
        changes["lights"] = lights
    if material is not None:
        changes["objects"] = tuple(replace(o, material=material) for o in scene.objects)
    return changes


def _as_toml(value):
    """value with tuples and numpy arrays as lists and numpy scalars as Python numbers, as
    tomllib would give them."""
    if isinstance(value, dict):
        return {k: _as_toml(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_as_toml(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _material(check, raw, key):
    m = check.table(raw, key, ["color", "ka", "kd", "ks", "shininess", "specular_color",
                               "two_sided"])
    d = Material()
    return Material(
        color=check.color(m.get("color", list(d.color)), f"{key}.color"),
        ka=check.factor(m.get("ka", d.ka), f"{key}.ka"),
        kd=check.factor(m.get("kd", d.kd), f"{key}.kd"),
        ks=check.factor(m.get("ks", d.ks), f"{key}.ks"),
        shininess=check.number(m.get("shininess", d.shininess), f"{key}.shininess", 0.0),
        specular_color=check.color(m.get("specular_color", list(d.specular_color)),
                                   f"{key}.specular_color"),
        two_sided=check.boolean(m.get("two_sided", d.two_sided), f"{key}.two_sided"))


def _render_settings(check, raw):
    r = check.table(raw, "render", ["shading", "q", "max_depth", "threads", "cull_backfaces",
                                    "outputs", "depth_kind"])
    d = RenderSettings()
    outputs = r.get("outputs", list(d.outputs))
    if not isinstance(outputs, list):
        check.fail("render.outputs", f"expected a list of strings, got {_kind(outputs)}")
    outputs = tuple(check.choice(o, f"render.outputs[{i}]", OUTPUT_KINDS)
                    for i, o in enumerate(outputs))
    if "color" not in outputs:
        outputs = ("color",) + outputs
    return RenderSettings(
        shading=check.choice(r.get("shading", d.shading), "render.shading", SHADING_MODES),
        q=check.number(r.get("q", d.q), "render.q", 0.0),
        max_depth=(check.integer(r["max_depth"], "render.max_depth", 0, 16)
                   if "max_depth" in r else None),
        threads=(check.integer(r["threads"], "render.threads", 1, 1024) if "threads" in r else None),
        cull_backfaces=check.cull(r.get("cull_backfaces", d.cull_backfaces),
                                  "render.cull_backfaces"),
        outputs=outputs,
        depth_kind=check.choice(r.get("depth_kind", d.depth_kind), "render.depth_kind",
                                DEPTH_KINDS))


def load_scene(path, settings=()):
    """Scene from a TOML file; settings as for apply_settings."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise UserError(f"{path}: no such file")
    if os.path.isdir(path):
        raise UserError(f"{path}: is a directory, not a scene file")
    try:
        with open(path, "rb") as fh:
            data = fh.read()
        text = data.decode("utf-8")
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise UserError(f"{path}: not UTF-8 text, so not a TOML scene file") from None
    return parse_scene_text(text, path, settings)


def bare_mesh_scene(source):
    """scene_for_mesh's scene for a mesh that is not a file (arrays given in code): no file
    check, no settings."""
    framing = Framing()
    light = replace(KEY_LIGHT, vector=tuple(float(x) for x in key_light_direction(framing)))
    return Scene(source=source, lights=(light,), objects=(SceneObject(source),),
                 framing=framing)


def scene_for_mesh(mesh_path, settings=()):
    """The default scene for a bare mesh file: default material, camera framed automatically
    (camera=None), a key light from the upper left as that camera sees it. settings as for
    apply_settings, on the document {"objects": [{"mesh": path}]}; settings of `lights...` see
    the key light as lights[0] (so `lights[0].intensity=2` brightens it, `lights=[...]`
    replaces it)."""
    path = os.path.abspath(os.fspath(mesh_path))
    return _settled(lambda chosen: _mesh_scene(path, chosen), settings, path)


def _mesh_scene(path, settings):
    """scene_for_mesh's scene for the absolute path, settings applied."""
    doc = {"objects": [{"mesh": path}]}
    light_settings = [(k, v) for k, v in settings if _key_steps(k)[0][0] == "lights"]
    apply_settings(doc, [(k, v) for k, v in settings if _key_steps(k)[0][0] != "lights"])
    scene = parse_scene_doc(doc, path)
    key_light = replace(KEY_LIGHT, vector=tuple(float(x)
                                               for x in key_light_direction(scene.framing)))
    if not light_settings:
        return replace(scene, lights=(key_light,))
    doc["lights"] = [{"type": "directional", "direction": list(key_light.vector),
                      "color": list(key_light.color), "intensity": key_light.intensity}]
    apply_settings(doc, light_settings)
    return parse_scene_doc(doc, path)


# ---------------------------------------------------------------------------------------------
# Settings: dotted keys with values, applied to the TOML document before it is validated
# ---------------------------------------------------------------------------------------------

def _settled(build, settings, path):
    """build(settings) -> Scene (the settings applied to the document, then validated). An error
    that only the settings cause is the command line's, not the file's: a SettingError naming the
    first setting that brings it about (`--set lights[0].intensity: ...`); an error the file has
    on its own stays the file's."""
    try:
        return build(settings)
    except SettingError:
        raise
    except UserError as exc:
        if not settings:
            raise
        detail = str(exc).removeprefix(f"{path}: ")
    build(())  # the file's own error, if it has one, is reported as the file's

    def causes(chosen):
        try:
            build(chosen)
        except UserError as exc:
            return str(exc).removeprefix(f"{path}: ") == detail
        return False
    culprit = next((s for i, s in enumerate(settings) if causes(settings[:i + 1])), None)
    if culprit is None:
        raise SettingError(f"the command line's settings: {detail}") from None
    key = culprit[0]
    raise SettingError(f"{getattr(culprit, 'flag', None) or '--set ' + key}: "
                       f"{detail.removeprefix(f'{key}: ')}") from None


class FlagSetting(tuple):
    """A (dotted key, value) setting that a scene flag made; .flag names the flag in errors."""

    def __new__(cls, key, value, flag):
        setting = super().__new__(cls, (key, value))
        setting.flag = flag
        return setting

    def __getnewargs__(self):  # pickled to batch worker processes
        return (*self, self.flag)


def parse_setting(text):
    """(dotted key, value) from "KEY=VALUE" (`--set`). VALUE is a TOML value (0.5, true,
    [1, 0, 0], "text", {type = "point", position = [0, 2, 0]}); a bare word that is not one is
    taken as a string (so render.shading=phong needs no quotes). UserError naming the setting
    if it has no '=', no key, or a value that is not TOML."""
    import tomllib

    key, sep, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    if not sep or not key:
        raise SettingError(f"--set {text}: expected KEY=VALUE, e.g. render.q=0.01")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        if not raw or any(ch in raw for ch in "[]{}\"=,"):
            raise SettingError(f"--set {key}: cannot read the value '{raw}' (give a TOML value: "
                            "0.5, true, [1, 0, 0], \"text\")") from None
        value = raw
    return key, value


def _key_steps(key):
    """[(name, index)] of a dotted key: index an int, "*" (every entry) or None."""
    import re

    steps = []
    for part in key.split("."):
        m = re.fullmatch(r"([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+|\*)\])?", part)
        if m is None:
            raise SettingError(f"--set {key}: '{part}' is not a key name (keys look like "
                            "render.q, lights[0].direction or objects[*].material.ks)")
        index = m.group(2)
        steps.append((m.group(1), None if index is None else
                      "*" if index == "*" else int(index)))
    return steps


def apply_settings(doc, settings):
    """Set each (dotted key, value) of settings in the TOML document doc (a dict, changed in
    place), in order, creating the tables on the way. `lights[1]` is an entry of an array of
    tables (the next free index appends one), `objects[*]` every entry. Only the structure is
    checked here (names and indices: a SettingError); the values are checked with the rest of the
    scene."""
    for key, value in settings:
        steps = _key_steps(key)
        targets = [doc]
        for depth, (name, index) in enumerate(steps):
            last = depth == len(steps) - 1
            where = ".".join(n if i is None else f"{n}[{i}]" for n, i in steps[:depth + 1])
            following = []
            for table in targets:
                if not isinstance(table, dict):
                    raise SettingError(f"--set {key}: {where}: cannot set a key inside "
                                       f"{_kind(table)}")
                if index is None:
                    if last:
                        table[name] = value
                    else:
                        following.append(table.setdefault(name, {}))
                    continue
                entries = table.setdefault(name, [])
                if not isinstance(entries, list):
                    raise SettingError(f"--set {key}: {where}: {name} is not an array of "
                                       "tables")
                if index == "*":
                    chosen = list(range(len(entries)))
                elif index < len(entries):
                    chosen = [index]
                elif index == len(entries):
                    entries.append({})
                    chosen = [index]
                else:
                    raise SettingError(f"--set {key}: {where}: no such entry ({name} has "
                                       f"{len(entries)}; the next one is {name}[{len(entries)}])")
                for i in chosen:
                    if last:
                        entries[i] = value
                    else:
                        following.append(entries[i])
            targets = following


def flag_settings(up=None, azimuth=None, elevation=None, fov=None, background=None, color=None,
                  ks=None, shininess=None, light_dir=None):
    """The (dotted key, value) settings of the command line's scene flags (None: not given),
    each a FlagSetting naming its flag:
    up one of UP_AXES; colours and light_dir sequences of 3 numbers. light_dir replaces the
    scene's lights with one white directional light travelling that way; the material flags
    apply to every object."""
    pairs = [("--up", "camera.up", list(UP_AXES[up]) if up else None),
             ("--azimuth", "camera.azimuth", azimuth),
             ("--elevation", "camera.elevation", elevation), ("--fov", "camera.fov_y", fov),
             ("--background", "image.background", background),
             ("--color", "objects[*].material.color", color),
             ("--ks", "objects[*].material.ks", ks),
             ("--shininess", "objects[*].material.shininess", shininess),
             ("--light-dir", "lights", None if light_dir is None else
              [{"type": "directional", "direction": list(light_dir)}])]
    return [FlagSetting(k, list(v) if isinstance(v, tuple) else v, flag)
            for flag, k, v in pairs if v is not None]


def with_overrides(scene, **overrides):
    """Scene with command-line values replacing the file's; None means not given."""
    image = {k: v for k, v in overrides.items() if k in ("width", "height") and v is not None}
    render = {k: v for k, v in overrides.items()
              if k in ("shading", "q", "max_depth", "threads", "cull_backfaces", "outputs",
                       "depth_kind")
              and v is not None}
    if "outputs" in render:
        render["outputs"] = tuple(dict.fromkeys(("color",) + tuple(render["outputs"])))
    return replace(scene, **image, render=replace(scene.render, **render))
