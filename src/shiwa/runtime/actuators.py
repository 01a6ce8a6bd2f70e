"""The rig's actuators: the muscle-level channels every control name resolves to.

Every control accepted by ``FaceRig.evaluate`` (muscle names, FACS action units, ARKit /
MediaPipe blendshape names, emotion presets) is turned into activations of these actuators,
each in [0, 1] (``shiwa.runtime.controls.resolve``). Left and right are the subject's own.

- Linear and sphincter muscles (Waters), the lips' own actions and the skeleton-following
  fields (jaw slid forward / sideways, lips closed over the open jaw, lids following the gaze,
  the tongue) drive sparse displacement fields (morph targets).
- ``jaw`` (opening), ``eyelid_*`` (closure), ``levator_palpebrae_*`` (upper lid raised) and
  the ``eye_look_*`` gaze channels drive joint rotations (skinning), because rotations are
  not linear morphs.
- Wrinkle regions are driven by weighted sums of muscle activations (``WrinkleField.drivers``).
"""

from __future__ import annotations

MUSCLES: tuple[str, ...] = (
    "frontalis_inner_left",
    "frontalis_inner_right",
    "frontalis_outer_left",
    "frontalis_outer_right",
    "corrugator_left",
    "corrugator_right",
    "procerus",
    "orbicularis_oculi_left",
    "orbicularis_oculi_right",
    "orbicularis_oculi_palpebral_left",
    "orbicularis_oculi_palpebral_right",
    "levator_labii_superioris_left",
    "levator_labii_superioris_right",
    "zygomaticus_major_left",
    "zygomaticus_major_right",
    "risorius_left",
    "risorius_right",
    "depressor_anguli_oris_left",
    "depressor_anguli_oris_right",
    "orbicularis_oris",
    "mentalis",
    # the lips' own actions (shiwa.rig.lips)
    "incisivus",
    "orbicularis_oris_funnel",
    "orbicularis_oris_roll_upper",
    "orbicularis_oris_roll_lower",
    "orbicularis_oris_shrug_upper",
    "orbicularis_oris_shrug_lower",
    "depressor_labii_inferioris_left",
    "depressor_labii_inferioris_right",
    "buccinator_left",
    "buccinator_right",
    "cheek_puff",
    "mouth_shift_left",
    "mouth_shift_right",
    "orbicularis_oris_press_left",
    "orbicularis_oris_press_right",
    # fields that follow the skeleton (shiwa.rig.follow)
    "jaw_forward",
    "jaw_left",
    "jaw_right",
    "orbicularis_oris_close",
    "lid_follow_up_left",
    "lid_follow_down_left",
    "lid_follow_in_left",
    "lid_follow_out_left",
    "lid_follow_up_right",
    "lid_follow_down_right",
    "lid_follow_in_right",
    "lid_follow_out_right",
    "tongue_out",
)
"""Actuators that drive displacement fields (one morph target each): the Waters muscles
(``shiwa.rig.muscles``), the lips' own actions (``shiwa.rig.lips``) and the fields that follow
the skeleton (``shiwa.rig.follow``: the jaw slid, the lips closed over the open jaw, the lids
following the gaze, the tongue put out; ``tongue_out`` exists only on a rig with a tongue)."""

JOINT_ACTUATORS: tuple[str, ...] = (
    "jaw",
    "eyelid_left",
    "eyelid_right",
    "eye_look_in_left",
    "eye_look_out_left",
    "eye_look_up_left",
    "eye_look_down_left",
    "eye_look_in_right",
    "eye_look_out_right",
    "eye_look_up_right",
    "eye_look_down_right",
    "levator_palpebrae_left",
    "levator_palpebrae_right",
)
"""Actuators that rotate joints: jaw opening, eyelid closure, gaze, upper-lid raising
(``levator_palpebrae_*``: the lids open wider than at rest, as in surprise and fear)."""

ACTUATORS: tuple[str, ...] = MUSCLES + JOINT_ACTUATORS

JOINTS: tuple[str, ...] = (
    "head",
    "jaw",
    "eye_left",
    "eye_right",
    "lid_upper_left",
    "lid_upper_right",
)
"""Skeleton joints; ``head`` is the root, the others are its children."""


def mirror_name(name: str) -> str:
    """The subject's-other-side name (``..._left`` <-> ``..._right``); unchanged if unsided."""
    if name.endswith("_left"):
        return name[: -len("_left")] + "_right"
    if name.endswith("_right"):
        return name[: -len("_right")] + "_left"
    return name


def check_activations(activations) -> dict[str, float]:
    """``activations`` as actuator name -> float in [0, 1], or a ``ControlError`` naming the
    first unknown name (with the closest ones), or value that is not a number in [0, 1]."""
    import difflib
    import math
    from collections.abc import Mapping

    from ..errors import ControlError

    if not isinstance(activations, Mapping):
        raise ControlError(f"expected a mapping of actuator names to activations in [0, 1], got "
                           f"{type(activations).__name__}")
    known = _KNOWN
    out: dict[str, float] = {}
    for name, value in activations.items():
        if name not in known:
            near = difflib.get_close_matches(str(name), ACTUATORS, n=3)
            hint = f" (closest: {', '.join(near)})" if near else ""
            raise ControlError(f"expected actuator names of shiwa.runtime.actuators.ACTUATORS, got {name!r}{hint}; "
                               "control names (ARKit, FACS, presets) go to FaceRig.evaluate")
        if isinstance(value, bool) or not isinstance(value, (int, float)) and not hasattr(value, "__float__"):
            raise ControlError(f"expected actuator {name!r} as a number in [0, 1], got {value!r}")
        x = float(value)
        if not math.isfinite(x) or x < 0.0 or x > 1.0:
            raise ControlError(f"expected actuator {name!r} in [0, 1], got {x!r}")
        out[name] = x
    return out


_KNOWN = frozenset(ACTUATORS)
