"""Control names and how they drive the rig's actuators.

Every name a frame may carry is a LINEAR map onto the actuators of
``shiwa.runtime.actuators.ACTUATORS`` (muscles, jaw, eyelids, gaze)::

    activation[actuator] = clip(sum_name coefficient[name][actuator] * value[name], 0, 1)

``CONTROL_MAP`` is that table. The viewer and the glTF export reuse it as it is, so every kind
of name here (actuators, FACS action units, ARKit / MediaPipe blendshapes, emotion presets) is
expanded to actuators once, at import time; nothing downstream needs to know the kinds.

Left and right are the subject's own: ``AU12L``, ARKit ``mouthSmileLeft`` and
``zygomaticus_major_left`` all act on the subject's left side (+X in the rig's frame).

A few names have no actuator to drive (``IGNORED_CONTROLS``, each with the reason); they are
accepted, so that a whole ARKit or MediaPipe frame can be passed as it comes, and they do
nothing.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from types import MappingProxyType

from ..errors import ControlError
from .actuators import ACTUATORS, JOINT_ACTUATORS, MUSCLES

__all__ = [
    "ACTION_UNITS",
    "ALL_CONTROLS",
    "ARKIT_BLENDSHAPES",
    "CONTROL_MAP",
    "IGNORED_CONTROLS",
    "MEDIAPIPE_BLENDSHAPES",
    "PRESETS",
    "PRESET_ACTION_UNITS",
    "control_kind",
    "inert_reason",
    "resolve",
]

_Map = dict[str, float]


def _both(stem: str, c: float = 1.0) -> _Map:
    return {f"{stem}_left": c, f"{stem}_right": c}


def _side(m: _Map, side: str, unsided_share: float = 0.5) -> _Map:
    """The one-sided half of a bilateral map: keep ``*_<side>`` actuators, scale unsided ones
    (procerus, orbicularis oris, mentalis, jaw) by ``unsided_share`` so that left + right at 1
    give the bilateral map exactly."""
    other = "_right" if side == "left" else "_left"
    out: _Map = {}
    for a, c in m.items():
        if a.endswith(other):
            continue
        out[a] = c if a.endswith("_" + side) else c * unsided_share
    return out


def _combine(*terms: tuple[float, Mapping[str, float]]) -> _Map:
    out: _Map = {}
    for w, m in terms:
        for a, c in m.items():
            out[a] = out.get(a, 0.0) + w * c
    return {a: round(c, 12) for a, c in out.items() if c != 0.0}


# -- FACS action units (Ekman & Friesen) -------------------------------------------------------
# Each AU is mapped to the muscle(s) FACS attributes it to, as far as the rig has them.
_AU_BILATERAL: dict[str, _Map] = {
    # inner brow raiser: frontalis, pars medialis
    "AU1": _both("frontalis_inner"),
    # outer brow raiser: frontalis, pars lateralis
    "AU2": _both("frontalis_outer"),
    # brow lowerer: corrugator supercilii + procerus (depressor supercilii acts with the
    # procerus; the rig folds it into the procerus)
    "AU4": {**_both("corrugator"), "procerus": 0.6},
    # upper lid raiser: levator palpebrae superioris (the lid joint turned up)
    "AU5": _both("levator_palpebrae"),
    # cheek raiser: orbicularis oculi, pars orbitalis
    "AU6": _both("orbicularis_oculi"),
    # lid tightener: orbicularis oculi, pars palpebralis: narrows the aperture
    "AU7": {**_both("eyelid", 0.3), **_both("orbicularis_oculi", 0.35)},
    # nose wrinkler: levator labii superioris alaeque nasi -> the levator's nasal slip and the
    # procerus (the bunny lines on the nose root)
    "AU9": {**_both("levator_labii_superioris", 0.8), "procerus": 0.7},
    # upper lip raiser: levator labii superioris
    "AU10": _both("levator_labii_superioris"),
    # lip corner puller: zygomaticus major
    "AU12": _both("zygomaticus_major"),
    # dimpler: the buccinator draws the corners straight back
    "AU14": _both("buccinator"),
    # lip corner depressor: depressor anguli oris (triangularis)
    "AU15": _both("depressor_anguli_oris"),
    # lower lip depressor: depressor labii inferioris
    "AU16": _both("depressor_labii_inferioris"),
    # chin raiser: mentalis
    "AU17": {"mentalis": 1.0},
    # lip pucker: the incisivi labii draw the lips in and forward
    "AU18": {"incisivus": 1.0},
    # lip stretcher: risorius (with platysma)
    "AU20": _both("risorius"),
    # lip funneler: orbicularis oris (pars peripheralis), the lips everted forward and apart
    "AU22": {"orbicularis_oris_funnel": 1.0},
    # lip tightener: orbicularis oris
    "AU23": {"orbicularis_oris": 1.0},
    # lip pressor: orbicularis oris with a little mentalis
    "AU24": {"orbicularis_oris": 0.8, "mentalis": 0.3},
    # lips part: a small jaw opening
    "AU25": {"jaw": 0.15},
    # jaw drop: masseter relaxed, jaw half open
    "AU26": {"jaw": 0.5},
    # lip suck: orbicularis oris (pars marginalis), both red lips rolled in
    "AU28": {"orbicularis_oris_roll_upper": 1.0, "orbicularis_oris_roll_lower": 1.0},
    # mouth stretch: pterygoids / digastric, jaw fully open
    "AU27": {"jaw": 1.0},
    # eyes closed (levator relaxed) and blink: full lid closure; a blink is a brief AU43
    "AU43": _both("eyelid"),
    "AU45": _both("eyelid"),
    # eyes up / down (gaze): the eyeballs turn, the lids and the skin around follow
    "AU63": {**_both("eye_look_up"), **_both("lid_follow_up")},
    "AU64": {**_both("eye_look_down"), **_both("lid_follow_down")},
}
_UNSIDED_AUS = {"AU17", "AU18", "AU22", "AU23", "AU24", "AU25", "AU26", "AU27", "AU28"}

_AU: dict[str, _Map] = dict(_AU_BILATERAL)
for _name, _m in _AU_BILATERAL.items():
    if _name in _UNSIDED_AUS:
        continue
    _AU[_name + "L"] = _side(_m, "left")
    _AU[_name + "R"] = _side(_m, "right")
# wink: one lid closed
_AU["AU46L"] = {"eyelid_left": 1.0}
_AU["AU46R"] = {"eyelid_right": 1.0}

ACTION_UNITS: tuple[str, ...] = tuple(sorted(_AU, key=lambda s: (int(s[2:].rstrip("LR")), s)))
"""The FACS action units accepted, with ``L`` / ``R`` (subject's side) variants."""


# -- ARKit blendshapes (ARFaceAnchor.BlendShapeLocation), as ARKit spells them -----------------
ARKIT_BLENDSHAPES: tuple[str, ...] = (
    "eyeBlinkLeft", "eyeLookDownLeft", "eyeLookInLeft", "eyeLookOutLeft", "eyeLookUpLeft",
    "eyeSquintLeft", "eyeWideLeft",
    "eyeBlinkRight", "eyeLookDownRight", "eyeLookInRight", "eyeLookOutRight", "eyeLookUpRight",
    "eyeSquintRight", "eyeWideRight",
    "jawForward", "jawLeft", "jawRight", "jawOpen",
    "mouthClose", "mouthFunnel", "mouthPucker", "mouthLeft", "mouthRight",
    "mouthSmileLeft", "mouthSmileRight", "mouthFrownLeft", "mouthFrownRight",
    "mouthDimpleLeft", "mouthDimpleRight", "mouthStretchLeft", "mouthStretchRight",
    "mouthRollLower", "mouthRollUpper", "mouthShrugLower", "mouthShrugUpper",
    "mouthPressLeft", "mouthPressRight", "mouthLowerDownLeft", "mouthLowerDownRight",
    "mouthUpperUpLeft", "mouthUpperUpRight",
    "browDownLeft", "browDownRight", "browInnerUp", "browOuterUpLeft", "browOuterUpRight",
    "cheekPuff", "cheekSquintLeft", "cheekSquintRight",
    "noseSneerLeft", "noseSneerRight",
    "tongueOut",
)  # fmt: skip
"""The 52 ARKit blendshape names (Left = the subject's left)."""

MEDIAPIPE_BLENDSHAPES: tuple[str, ...] = ("_neutral",) + tuple(
    sorted(n for n in ARKIT_BLENDSHAPES if n != "tongueOut")
)
"""MediaPipe Face Landmarker's 52 blendshape categories: ``_neutral`` + 51 ARKit names."""


def _sided(side: str) -> dict[str, _Map]:
    s = side.capitalize()
    one = lambda au: _AU[f"{au}{s[0]}"]
    return {
        # the lid closed, the lid part of the orbicularis drawing the lower lid in with it
        f"eyeBlink{s}": {f"eyelid_{side}": 1.0, f"orbicularis_oculi_palpebral_{side}": 0.3},
        # the eyeball turns (a joint) and the lids and the skin around follow (a field)
        **{f"eyeLook{g.capitalize()}{s}": {f"eye_look_{g}_{side}": 1.0, f"lid_follow_{g}_{side}": 1.0}
           for g in ("down", "in", "out", "up")},
        # the eye narrowed from below as ARKit's captures show it: the palpebral part raises the
        # lower lid and draws it toward the inner corner, the orbital ring lifts the skin below
        f"eyeSquint{s}": {f"orbicularis_oculi_palpebral_{side}": 0.8, f"orbicularis_oculi_{side}": 0.35},
        f"eyeWide{s}": {f"levator_palpebrae_{side}": 1.0},
        # the smile of ARKit's captures: the corner drawn up (zygomaticus major) and back
        # (buccinator), the upper lip raised a little with it (levator labii superioris) and the
        # cheek lifted toward the eye (the orbital orbicularis: a smile that reaches the eyes)
        f"mouthSmile{s}": {f"zygomaticus_major_{side}": 0.8, f"buccinator_{side}": 0.7,
                           f"levator_labii_superioris_{side}": 0.3, f"orbicularis_oculi_{side}": 0.7},
        f"mouthFrown{s}": one("AU15"),
        # the corner drawn back (buccinator), a little up with the zygomaticus
        f"mouthDimple{s}": {f"buccinator_{side}": 1.0, f"zygomaticus_major_{side}": 0.2},
        # the corner drawn out (risorius) and back (buccinator)
        f"mouthStretch{s}": {f"risorius_{side}": 1.0, f"buccinator_{side}": 0.6},
        # one side's lips pressed together: the lower lip pushed up against the upper one
        f"mouthPress{s}": {f"orbicularis_oris_press_{side}": 1.0},
        # the lower lip drawn down and out, the corner down a little with it
        f"mouthLowerDown{s}": {f"depressor_labii_inferioris_{side}": 1.0, f"depressor_anguli_oris_{side}": 0.35},
        # the upper lip raised on that side (levator labii superioris), the whole upper lip
        # lifting a little with it and the corner drawn up a touch (the zygomaticus), as
        # ARKit's captures show it (levator alone: ICT's own reads it 0.67 as large, cosine 0.71)
        f"mouthUpperUp{s}": {f"levator_labii_superioris_{side}": 0.8, "orbicularis_oris_shrug_upper": 0.4,
                             f"zygomaticus_major_{side}": 0.2},
        f"browDown{s}": one("AU4"),
        f"browOuterUp{s}": one("AU2"),
        # the cheek raised toward the eye (the orbital orbicularis), the lower lid tightened and
        # the cheek mass lifted a little by the zygomaticus, as ARKit's captures show it
        f"cheekSquint{s}": {f"orbicularis_oculi_{side}": 1.0, f"orbicularis_oculi_palpebral_{side}": 0.35,
                            f"zygomaticus_major_{side}": 0.2},
        # the sneer of ARKit's captures: the upper lip and the nose wing raised (the levator
        # labii superioris alaeque nasi), the cheek pushed up toward the eye with them (the
        # orbital orbicularis, the zygomaticus a little) and the inner brow drawn down (the
        # corrugator, the procerus: the bunny lines)
        f"noseSneer{s}": {f"levator_labii_superioris_{side}": 1.0, "procerus": 0.35,
                          f"orbicularis_oculi_{side}": 1.0, f"corrugator_{side}": 0.6,
                          f"zygomaticus_major_{side}": 0.3},
        # the closed mouth slid toward one side, the lips as a whole, held together by the
        # orbicularis oris and drawn by that side's risorius and zygomaticus
        f"mouth{s}": {f"mouth_shift_{side}": 1.0, "orbicularis_oris": 0.6, f"risorius_{side}": 0.4,
                      f"zygomaticus_major_{side}": 0.3},
    }


_ARKIT: dict[str, _Map] = {
    **_sided("left"),
    **_sided("right"),
    "browInnerUp": _AU["AU1"],
    "jawOpen": {"jaw": 1.0},
    # the mandible slid (lateral pterygoids): forward, or swung toward the subject's side
    "jawForward": {"jaw_forward": 1.0},
    "jawLeft": {"jaw_left": 1.0},
    "jawRight": {"jaw_right": 1.0},
    # the lips meeting over an open jaw (to be used with jawOpen)
    "mouthClose": {"orbicularis_oris_close": 1.0},
    "mouthFunnel": {"orbicularis_oris_funnel": 1.0},
    "mouthPucker": {"incisivus": 1.0},
    "mouthRollLower": {"orbicularis_oris_roll_lower": 1.0},
    "mouthRollUpper": {"orbicularis_oris_roll_upper": 1.0},
    # the lower lip pushed up as a whole, the chin's skin with it (the marginal orbicularis
    # with the mentalis pushing from below; ``lips.SHRUG_LOWER``)
    "mouthShrugLower": {"orbicularis_oris_shrug_lower": 1.0},
    "mouthShrugUpper": {"orbicularis_oris_shrug_upper": 1.0},
    "cheekPuff": {"cheek_puff": 1.0},
    "tongueOut": {"tongue_out": 1.0},
    "_neutral": {},
}
assert set(_ARKIT) == set(ARKIT_BLENDSHAPES) | {"_neutral"}

IGNORED_CONTROLS: Mapping[str, str] = MappingProxyType(
    {
        "_neutral": "MediaPipe's neutral score: the rest face, nothing to drive",
    }
)
"""Names accepted but without effect -> why."""

NEEDS_FIELD: Mapping[str, str] = MappingProxyType(
    {
        "tongue_out": "the rig has no tongue part (build_rig(..., parts={'tongue': indices})), so tongueOut "
                      "has no tongue to move",
    }
)
"""Actuators whose field only a rig with the right part has -> what is missing without it."""


def inert_reason(name: str, fields) -> str | None:
    """Why control ``name`` moves nothing on a rig whose displacement fields are named
    ``fields`` (an iterable of ``MuscleField.name``), or None when it drives something there."""
    if name in IGNORED_CONTROLS:
        return IGNORED_CONTROLS[name]
    if name not in CONTROL_MAP:
        raise _unknown(name)
    have = set(fields)
    acts = [a for a, c in CONTROL_MAP[name].items() if c > 0]
    missing = [a for a in acts if a in NEEDS_FIELD and a not in have]
    if acts and len(missing) == len(acts):
        return NEEDS_FIELD[missing[0]]
    return None


# -- emotion presets: Ekman's EMFACS prototypes, as AU intensities ------------------------------
# FACS intensity letters A..E read as 0.2, 0.4, 0.6, 0.8, 1.0 ("5B" = AU5 at 0.4).
PRESET_ACTION_UNITS: Mapping[str, Mapping[str, float]] = MappingProxyType(
    {
        "happiness": {"AU6": 0.8, "AU12": 1.0},
        "sadness": {"AU1": 1.0, "AU4": 0.6, "AU15": 0.8},
        "surprise": {"AU1": 1.0, "AU2": 1.0, "AU5": 0.8, "AU26": 0.6},
        "fear": {"AU1": 1.0, "AU2": 0.6, "AU4": 0.6, "AU5": 1.0, "AU7": 0.2, "AU20": 0.8, "AU26": 0.4},
        "anger": {"AU4": 1.0, "AU5": 0.6, "AU7": 0.8, "AU23": 0.8},
        "disgust": {"AU9": 1.0, "AU15": 0.6, "AU16": 0.6},
    }
)
"""Each basic emotion as FACS action units -> intensity (EMFACS prototypes)."""

PRESETS: tuple[str, ...] = tuple(PRESET_ACTION_UNITS)
"""The six emotion preset names."""

_PRESET: dict[str, _Map] = {
    name: _combine(*((v, _AU[au]) for au, v in aus.items())) for name, aus in PRESET_ACTION_UNITS.items()
}


# -- the table ----------------------------------------------------------------------------------
def _build() -> dict[str, _Map]:
    table: dict[str, _Map] = {a: {a: 1.0} for a in ACTUATORS}
    for group in (_AU, _ARKIT, _PRESET):
        for name, m in group.items():
            if name in table:
                raise RuntimeError(f"control name {name!r} defined twice")
            bad = set(m) - set(ACTUATORS)
            if bad:
                raise RuntimeError(f"control {name!r} maps onto unknown actuators {sorted(bad)}")
            table[name] = dict(m)
    return table


CONTROL_MAP: dict[str, dict[str, float]] = _build()
"""Every accepted control name -> {actuator: coefficient} (a linear map; see module doc)."""

ALL_CONTROLS: tuple[str, ...] = tuple(sorted(CONTROL_MAP))
"""Every accepted control name, sorted."""

_LOWER: dict[str, list[str]] = {}
for _n in ALL_CONTROLS:
    _LOWER.setdefault(_n.lower(), []).append(_n)


def control_kind(name: str) -> str:
    """``"muscle"``, ``"joint"``, ``"action_unit"``, ``"arkit"``, ``"mediapipe"`` or ``"preset"``."""
    if name in MUSCLES:
        return "muscle"
    if name in JOINT_ACTUATORS:
        return "joint"
    if name in _AU:
        return "action_unit"
    if name in ARKIT_BLENDSHAPES:
        return "arkit"
    if name == "_neutral":
        return "mediapipe"
    if name in _PRESET:
        return "preset"
    raise _unknown(name)


def closest_controls(name: str, n: int = 3) -> list[str]:
    """Up to ``n`` accepted names closest to ``name`` (case-insensitive first, then difflib)."""
    key = str(name).lower()
    exact = list(_LOWER.get(key, ()))
    near = difflib.get_close_matches(key, list(_LOWER), n=n, cutoff=0.6)
    out = exact + [c for k in near for c in _LOWER[k] if c not in exact]
    return out[:n]


def _unknown(name) -> ControlError:
    near = closest_controls(name)
    hint = f"; closest known: {', '.join(near)}" if near else ""
    return ControlError(
        f"unknown control {name!r}{hint} (accepted: actuators, FACS AUs, ARKit names, presets; "
        "see shiwa.runtime.controls.ALL_CONTROLS)"
    )


def check_control_value(name: str, value) -> float:
    """``value`` as a float in [0, 1], or ControlError naming the control and the value."""
    if isinstance(value, (bool, str, bytes)) or not hasattr(value, "__float__"):
        raise ControlError(f"control {name!r}: expected a number in [0, 1], got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ControlError(f"control {name!r}: expected a number in [0, 1], got {value!r}") from None
    if not math.isfinite(x) or x < 0.0 or x > 1.0:
        raise ControlError(f"control {name!r}: expected a value in [0, 1], got {x!r}")
    return x


def check_controls(controls) -> dict[str, float]:
    """Validate a controls mapping (known names, values in [0, 1]); return name -> float."""
    if not isinstance(controls, Mapping):
        raise ControlError(
            f"expected a mapping of control names to values in [0, 1], got {type(controls).__name__}"
        )
    out: dict[str, float] = {}
    for name, value in controls.items():
        if not isinstance(name, str):
            raise ControlError(f"expected control names as strings, got {name!r}")
        if name not in CONTROL_MAP:
            raise _unknown(name)
        out[name] = check_control_value(name, value)
    return out


def resolve(controls: Mapping[str, float]) -> dict[str, float]:
    """Actuator activations for named control values.

    Parameters
    ----------
    controls : mapping name -> value in [0, 1]; any name of ``ALL_CONTROLS``

    Returns
    -------
    dict actuator -> activation in (0, 1]: ``clip(sum coefficient * value, 0, 1)`` over the
    names given (``CONTROL_MAP``); actuators that end at 0 are left out.

    Raises
    ------
    ControlError : not a mapping, an unknown name (with the closest known names), or a value
        that is not a finite number in [0, 1].
    """
    acc: dict[str, float] = {}
    for name, value in check_controls(controls).items():
        if value == 0.0:
            continue
        for a, c in CONTROL_MAP[name].items():
            acc[a] = acc.get(a, 0.0) + c * value
    return {a: min(1.0, x) for a, x in acc.items() if x > 0.0}
