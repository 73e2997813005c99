"""The plan of a kinematic scene (a ``[kinematic]`` table): the seed scenes ``morph`` and ``wave``.

Nothing is integrated: each step one pass (``Morph`` or ``Wave``, see
``streamsim/families/kinematic/passes.py`` and the banners of ``kernels/morph.cl`` /
``kernels/wave.cl``) computes ``position`` and ``normal`` at t + dt from the
read-only constant ``rest``. The state also has ``velocity``, a constant of
zeros: the outputs (diagnostics, snapshots) expect one, and the motion is a
function of time, not a velocity field.

The ``[kinematic]`` table (validated here; an error names ``kinematic.<key>``):

``type = "morph"``
    particles on a tessellated square [-1, 1]^2 (z = 0) morph onto the unit
    sphere (phi = (u - 1) pi, theta = v pi / 2) and back, blend = |mod(t, 2) - 1|.
``type = "wave"``
    a sheet (``center``, ``size``) through which a damped circular sine wave
    runs out from ``source``: ``amplitude``, ``wavelength``, ``speed``, ``damping``.

Both: ``resolution = [nu, nv]`` (default: a square grid of ``particles.count``,
which must then be a perfect square) and ``colour_by`` (what the renderer
colours by, default ``"position.z"``: the height; any attribute spec that
``PackRender`` takes, e.g. ``"normal.z"``); ``[render] colour_by`` only knows
``speed``/``age``/``none``, and speed and age mean nothing here, so this one is
used unless ``[render]`` says ``"none"``.

Importing this module registers the builder in ``streamsim.core.plan.PLAN_BUILDERS``.
"""
from __future__ import annotations

import math

import numpy as np

from streamsim.core.passes.base import StepUniforms
from streamsim.core.plan import PLAN_BUILDERS, Plan
from streamsim.core.scene import Scene
from streamsim.core.state import AttributeSpec
from streamsim.errors import SceneError
from streamsim.families.kinematic import reference as kref
from streamsim.families.kinematic.passes import ATTRIBUTES, Morph, Wave
from streamsim.render.pack import PackRender

TYPES = ("morph", "wave")
COMMON = {"type", "resolution", "colour_by"}
WAVE_DEFAULTS = dict(amplitude=0.05, wavelength=0.25, speed=0.5, damping=1.0)
WAVE_KEYS = COMMON | set(WAVE_DEFAULTS) | {"source", "center", "size"}
KNOWN = {"morph": COMMON, "wave": WAVE_KEYS}
DEFAULT_COLOUR_BY = "position.z"

# position, normal (ping-pong), rest and velocity (constants).
KINEMATIC_ATTRIBUTES = list(ATTRIBUTES) + [AttributeSpec("velocity", 3, pingpong=False)]


class MorphPass(Morph):
    """``Morph`` with its numpy twin (``streamsim.families.kinematic.reference.morph``)."""

    def reference(self, arrays, scratch, uniforms: StepUniforms) -> dict:
        rest = arrays["rest"]
        position, normal = kref.morph(rest, self.real(uniforms.time + uniforms.dt))
        return {"position": position, "normal": normal}


class WavePass(Wave):
    """``Wave`` with its numpy twin (``streamsim.families.kinematic.reference.wave``)."""

    def reference(self, arrays, scratch, uniforms: StepUniforms) -> dict:
        position, normal = kref.wave(arrays["rest"], self.real(uniforms.time + uniforms.dt),
                                     self.amplitude, self.wavelength, self.speed, self.damping,
                                     self.source)
        return {"position": position, "normal": normal}


# --- validation -------------------------------------------------------------------
def _number(table, key, default, check=None, what=""):
    value = table.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SceneError(f"kinematic.{key}: must be a finite number, got {value!r}")
    if check is not None and not check(value):
        raise SceneError(f"kinematic.{key}: must be {what}, got {value!r}")
    return float(value)


def _vector(table, key, default, size, positive=False):
    value = table.get(key, default)
    if (not isinstance(value, (list, tuple)) or len(value) != size
            or any(isinstance(x, bool) or not isinstance(x, (int, float))
                   or not math.isfinite(x) for x in value)):
        raise SceneError(f"kinematic.{key}: must be an array of {size} finite numbers, "
                         f"got {value!r}")
    if positive and not all(x > 0 for x in value):
        raise SceneError(f"kinematic.{key}: every component must be > 0, got {list(value)}")
    return tuple(float(x) for x in value)


def _resolution(table, count: int) -> tuple[int, int]:
    res = table.get("resolution")
    if res is None:
        side = math.isqrt(count)
        if count < 4 or side * side != count:
            raise SceneError(f"kinematic.resolution: particles.count = {count} is not a square "
                             f"of at least 2 x 2; give resolution = [nu, nv]")
        return side, side
    if (not isinstance(res, list) or len(res) != 2
            or not all(isinstance(x, int) and not isinstance(x, bool) and x >= 2 for x in res)):
        raise SceneError(f"kinematic.resolution: must be [nu, nv], integers >= 2, got {res!r}")
    if count and res[0] * res[1] != count:
        raise SceneError(f"kinematic.resolution: {res[0]} x {res[1]} = {res[0] * res[1]} "
                         f"particles, but particles.count = {count}")
    return res[0], res[1]


def colour_by(scene: Scene) -> str:
    """What the renderer colours a kinematic scene by (validated by ``kinematic_plan``)."""
    return scene.kinematic.get("colour_by", DEFAULT_COLOUR_BY)


def parse_kinematic(scene: Scene) -> dict:
    """The validated ``[kinematic]`` table: type, resolution, rest grid, pass parameters."""
    table = scene.kinematic
    kind = table.get("type")
    if kind not in TYPES:
        raise SceneError(f"kinematic.type: must be one of {', '.join(TYPES)}; got {kind!r}")
    unknown = sorted(set(table) - KNOWN[kind])
    if unknown:
        raise SceneError(f"kinematic.{unknown[0]}: unknown key for type = {kind!r}; "
                         f"known: {', '.join(sorted(KNOWN[kind]))}")
    if scene.forces or scene.emitter is not None:
        raise SceneError("kinematic: a kinematic scene moves by formula; it takes no "
                         "[[forces]] or [emitter]")
    cb = table.get("colour_by", DEFAULT_COLOUR_BY)
    if not isinstance(cb, str):
        raise SceneError(f"kinematic.colour_by: must be a string, got {cb!r}")
    try:
        PackRender.for_specs(KINEMATIC_ATTRIBUTES, colour_by=cb)
    except SceneError as exc:
        raise SceneError(f"kinematic.colour_by: {str(exc).split(': ', 1)[-1]}") from None
    nu, nv = _resolution(table, scene.particles.count)
    out = {"type": kind, "resolution": (nu, nv)}
    if kind == "morph":
        out["rest"] = kref.square_grid(nu, nv)
        out["pass"] = {}
        return out
    params = {"amplitude": _number(table, "amplitude", WAVE_DEFAULTS["amplitude"]),
              "wavelength": _number(table, "wavelength", WAVE_DEFAULTS["wavelength"],
                                    lambda x: x > 0, "> 0"),
              "speed": _number(table, "speed", WAVE_DEFAULTS["speed"], lambda x: x >= 0, ">= 0"),
              "damping": _number(table, "damping", WAVE_DEFAULTS["damping"],
                                 lambda x: x >= 0, ">= 0"),
              "source": _vector(table, "source", (0.0, 0.0), 2)}
    center = np.asarray(_vector(table, "center", (0.0, 0.0, 0.0), 3))
    size = np.asarray(_vector(table, "size", (2.0, 2.0), 2, positive=True))
    rest = kref.square_grid(nu, nv)
    rest[:, :2] *= size / 2.0
    out["rest"] = rest + center
    out["pass"] = params
    return out


# --- the builder ---------------------------------------------------------------------
def kinematic_plan(scene: Scene, precision: str) -> Plan | None:
    """The plan of a scene with a ``[kinematic]`` table; None for any other scene."""
    if scene.kinematic is None:
        return None
    try:
        k = parse_kinematic(scene)
    except SceneError as exc:             # name the file, as scene_from_dict's errors do
        raise SceneError(f"{scene.path}: {exc}" if scene.path else str(exc)) from None
    if k["type"] == "morph":
        step = MorphPass()
        note = ("morph: position and normal are a formula of t (square -> unit sphere, "
                "blend = |mod(t, 2) - 1|); nothing is integrated")
    else:
        step = WavePass(**k["pass"])
        note = ("wave: position and normal are a formula of t (a damped circular sine wave "
                "from the source); nothing is integrated")
    rest = k["rest"]

    def initial_state() -> dict:
        if k["type"] == "morph":
            position, normal = kref.morph(rest, 0.0)
        else:
            position, normal = kref.wave(rest, 0.0, **k["pass"])
        return {"position": position, "normal": normal, "rest": rest.copy(),
                "velocity": np.zeros_like(rest)}

    nu, nv = k["resolution"]
    notes = [note, f"rest grid {nu} x {nv}; velocity is a constant of zeros (not tracked)"]
    return Plan(scene, precision, list(KINEMATIC_ATTRIBUTES), [step], notes,
                initial_state=initial_state)


if kinematic_plan not in PLAN_BUILDERS:
    PLAN_BUILDERS.append(kinematic_plan)
