"""Control names -> actuator activations (shiwa.runtime.controls)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shiwa.errors import ControlError
from shiwa.runtime import controls as C
from shiwa.runtime.actuators import ACTUATORS, MUSCLES, mirror_name

REQUIRED_AUS = [
    "AU1", "AU2", "AU4", "AU5", "AU6", "AU7", "AU9", "AU10", "AU12", "AU15", "AU17",
    "AU20", "AU23", "AU25", "AU26", "AU27", "AU43", "AU45",
]  # fmt: skip

# The 52 names as Apple's ARFaceAnchor.BlendShapeLocation spells them, typed out independently.
ARKIT_52 = """
browDownLeft browDownRight browInnerUp browOuterUpLeft browOuterUpRight cheekPuff
cheekSquintLeft cheekSquintRight eyeBlinkLeft eyeBlinkRight eyeLookDownLeft eyeLookDownRight
eyeLookInLeft eyeLookInRight eyeLookOutLeft eyeLookOutRight eyeLookUpLeft eyeLookUpRight
eyeSquintLeft eyeSquintRight eyeWideLeft eyeWideRight jawForward jawLeft jawOpen jawRight
mouthClose mouthDimpleLeft mouthDimpleRight mouthFrownLeft mouthFrownRight mouthFunnel mouthLeft
mouthLowerDownLeft mouthLowerDownRight mouthPressLeft mouthPressRight mouthPucker mouthRight
mouthRollLower mouthRollUpper mouthShrugLower mouthShrugUpper mouthSmileLeft mouthSmileRight
mouthStretchLeft mouthStretchRight mouthUpperUpLeft mouthUpperUpRight noseSneerLeft
noseSneerRight tongueOut
""".split()


def test_arkit_list_is_the_52_names():
    assert len(ARKIT_52) == 52
    assert sorted(C.ARKIT_BLENDSHAPES) == sorted(ARKIT_52)
    assert len(C.MEDIAPIPE_BLENDSHAPES) == 52
    assert C.MEDIAPIPE_BLENDSHAPES[0] == "_neutral"
    assert "tongueOut" not in C.MEDIAPIPE_BLENDSHAPES


@pytest.mark.parametrize("name", REQUIRED_AUS + ARKIT_52 + list(ACTUATORS) + list(C.PRESETS) + ["_neutral"])
def test_every_required_name_is_accepted(name):
    assert name in C.CONTROL_MAP
    assert name in C.ALL_CONTROLS
    out = C.resolve({name: 1.0})
    assert set(out) <= set(ACTUATORS)
    if name in C.IGNORED_CONTROLS:
        assert out == {}
    else:
        assert out, f"{name} drives nothing"
        assert all(0.0 < v <= 1.0 for v in out.values())


def test_table_is_linear_onto_actuators():
    assert list(C.ALL_CONTROLS) == sorted(C.ALL_CONTROLS)
    assert set(C.ALL_CONTROLS) == set(C.CONTROL_MAP)
    for name, m in C.CONTROL_MAP.items():
        assert set(m) <= set(ACTUATORS), name
        for coef in m.values():
            assert math.isfinite(coef) and coef > 0.0, name
    for a in ACTUATORS:
        assert C.CONTROL_MAP[a] == {a: 1.0}
    for name in C.IGNORED_CONTROLS:
        assert C.CONTROL_MAP[name] == {}


@pytest.mark.parametrize(
    "au, expected",
    [
        ("AU1", {"frontalis_inner_left", "frontalis_inner_right"}),
        ("AU2", {"frontalis_outer_left", "frontalis_outer_right"}),
        ("AU4", {"corrugator_left", "corrugator_right", "procerus"}),
        ("AU6", {"orbicularis_oculi_left", "orbicularis_oculi_right"}),
        ("AU9", {"levator_labii_superioris_left", "levator_labii_superioris_right", "procerus"}),
        ("AU10", {"levator_labii_superioris_left", "levator_labii_superioris_right"}),
        ("AU12", {"zygomaticus_major_left", "zygomaticus_major_right"}),
        ("AU15", {"depressor_anguli_oris_left", "depressor_anguli_oris_right"}),
        ("AU17", {"mentalis"}),
        ("AU20", {"risorius_left", "risorius_right"}),
        ("AU23", {"orbicularis_oris"}),
        ("AU43", {"eyelid_left", "eyelid_right"}),
        ("AU45", {"eyelid_left", "eyelid_right"}),
        ("AU5", {"levator_palpebrae_left", "levator_palpebrae_right"}),
        ("AU5L", {"levator_palpebrae_left"}),
        ("eyeWideRight", {"levator_palpebrae_right"}),
    ],
)
def test_action_units_drive_their_muscles(au, expected):
    assert set(C.resolve({au: 1.0})) == expected


def test_surprise_and_fear_widen_the_eyes():
    for preset in ("surprise", "fear"):
        out = C.resolve({preset: 1.0})
        for side in ("left", "right"):
            assert out.get(f"levator_palpebrae_{side}", 0.0) >= 0.5, preset
    for name in ("AU5", "AU5L", "AU5R", "eyeWideLeft", "eyeWideRight"):
        assert name not in C.IGNORED_CONTROLS


def test_jaw_aus_open_increasingly():
    jaw = [C.resolve({au: 1.0})["jaw"] for au in ("AU25", "AU26", "AU27")]
    assert jaw[0] < jaw[1] < jaw[2] == 1.0


def test_sided_variants_sum_to_bilateral():
    for au in C.ACTION_UNITS:
        if au + "L" in C.CONTROL_MAP and au + "R" in C.CONTROL_MAP:
            both = C.resolve({au: 0.7})
            halves = C.resolve({au + "L": 0.7, au + "R": 0.7})
            assert halves.keys() == both.keys(), au
            for a in both:
                assert halves[a] == pytest.approx(both[a], abs=1e-12), (au, a)


def test_arkit_left_is_subjects_left():
    assert set(C.resolve({"mouthSmileLeft": 1.0})) == {"zygomaticus_major_left", "buccinator_left",
                                                        "levator_labii_superioris_left", "orbicularis_oculi_left"}
    assert C.resolve({"eyeBlinkRight": 1.0}) == {"eyelid_right": 1.0, "orbicularis_oculi_palpebral_right": 0.3}
    assert C.resolve({"browOuterUpLeft": 1.0}) == {"frontalis_outer_left": 1.0}
    assert set(C.resolve({"eyeLookInLeft": 1.0})) == {"eye_look_in_left", "lid_follow_in_left"}


def test_left_and_right_names_are_mirrors():
    for name in C.ALL_CONTROLS:
        if name.endswith("Left"):
            other = name[: -len("Left")] + "Right"
        elif name.startswith("AU") and name.endswith("L"):
            other = name[:-1] + "R"
        else:
            continue
        mirrored = {mirror_name(a): c for a, c in C.CONTROL_MAP[name].items()}
        assert mirrored == C.CONTROL_MAP[other], name


@pytest.mark.parametrize(
    "preset, must, must_not",
    [
        ("happiness", {"zygomaticus_major_left", "zygomaticus_major_right", "orbicularis_oculi_left"}, {"corrugator_left", "frontalis_inner_left"}),
        ("sadness", {"frontalis_inner_left", "corrugator_right", "depressor_anguli_oris_left"}, {"zygomaticus_major_left", "frontalis_outer_left"}),
        ("surprise", {"frontalis_inner_left", "frontalis_outer_right", "jaw"}, {"corrugator_left", "procerus"}),
        ("fear", {"frontalis_inner_left", "corrugator_left", "risorius_right", "jaw"}, {"zygomaticus_major_left"}),
        ("anger", {"corrugator_left", "corrugator_right", "procerus", "orbicularis_oris", "eyelid_left"}, {"frontalis_inner_left", "zygomaticus_major_left"}),
        ("disgust", {"levator_labii_superioris_left", "procerus", "depressor_anguli_oris_right"}, {"frontalis_outer_left", "zygomaticus_major_left"}),
    ],
)  # fmt: skip
def test_presets_reach_the_right_muscles(preset, must, must_not):
    out = C.resolve({preset: 1.0})
    assert must <= set(out), sorted(set(must) - set(out))
    assert not (must_not & set(out)), sorted(must_not & set(out))


def test_presets_are_the_au_expansion():
    for preset, aus in C.PRESET_ACTION_UNITS.items():
        got = C.resolve({preset: 0.5})
        want = C.resolve({au: 0.5 * v for au, v in aus.items()})
        assert got.keys() == want.keys(), preset
        for a in want:
            assert got[a] == pytest.approx(want[a], abs=1e-12), (preset, a)


def test_sums_then_clips():
    out = C.resolve({"AU4": 1.0, "AU9": 1.0, "procerus": 0.2})
    assert out["procerus"] == 1.0  # 0.6 + 0.7 + 0.2 > 1
    out = C.resolve({"AU4": 0.5, "procerus": 0.1})
    assert out["procerus"] == pytest.approx(0.6 * 0.5 + 0.1)


def test_zero_controls_give_nothing():
    assert C.resolve({}) == {}
    assert C.resolve({"AU12": 0.0, "anger": 0}) == {}


@settings(max_examples=60, deadline=None)
@given(st.dictionaries(st.sampled_from(C.ALL_CONTROLS), st.floats(0.0, 1.0), max_size=8))
def test_resolve_is_linear_then_clipped(controls):
    out = C.resolve(controls)
    for a in ACTUATORS:
        raw = sum(v * C.CONTROL_MAP[n].get(a, 0.0) for n, v in controls.items())
        assert out.get(a, 0.0) == pytest.approx(min(1.0, raw), abs=1e-12)


def test_numpy_scalars_accepted():
    out = C.resolve({"AU12": np.float32(0.5), "jaw": np.int64(1)})
    assert out["zygomaticus_major_left"] == pytest.approx(0.5)
    assert out["jaw"] == 1.0


def test_control_kind():
    assert C.control_kind("procerus") == "muscle"
    assert C.control_kind("jaw") == "joint"
    assert C.control_kind("AU12L") == "action_unit"
    assert C.control_kind("browInnerUp") == "arkit"
    assert C.control_kind("_neutral") == "mediapipe"
    assert C.control_kind("anger") == "preset"
    with pytest.raises(ControlError):
        C.control_kind("smile")


# -- errors ---------------------------------------------------------------------------------------
def test_unknown_name_suggests_closest_case_insensitive():
    with pytest.raises(ControlError, match="browinnerup.*closest known: browInnerUp"):
        C.resolve({"browinnerup": 1.0})


@pytest.mark.parametrize(
    "typo, suggestion",
    [("frontalis_inner_lft", "frontalis_inner_left"), ("happyness", "happiness"), ("mouthSmileLeftt", "mouthSmileLeft"), ("au12", "AU12")],
)
def test_unknown_name_suggestions(typo, suggestion):
    with pytest.raises(ControlError) as e:
        C.resolve({typo: 0.5})
    assert suggestion in str(e.value)
    assert repr(typo) in str(e.value)


def test_unknown_name_without_neighbours():
    with pytest.raises(ControlError, match="unknown control 'zzzzzzzz'"):
        C.resolve({"zzzzzzzz": 0.5})


@pytest.mark.parametrize("value", [-0.01, 1.0001, 2, float("nan"), float("inf"), -float("inf")])
def test_value_out_of_range(value):
    with pytest.raises(ControlError, match=r"control 'AU12': expected a value in \[0, 1\]"):
        C.resolve({"AU12": value})


@pytest.mark.parametrize("value", ["0.5", None, True, [0.5], b"1"])
def test_value_not_a_number(value):
    with pytest.raises(ControlError, match="control 'jawOpen': expected a number"):
        C.resolve({"jawOpen": value})


@pytest.mark.parametrize("bad", [None, [("AU12", 1.0)], "AU12=1", 0.5])
def test_not_a_mapping(bad):
    with pytest.raises(ControlError, match="expected a mapping"):
        C.resolve(bad)


def test_non_string_name():
    with pytest.raises(ControlError, match="names as strings"):
        C.resolve({12: 1.0})


def test_errors_are_value_errors():
    assert issubclass(ControlError, ValueError)
    assert set(MUSCLES) <= set(C.ALL_CONTROLS)


def test_docs_table_matches_the_code():
    from pathlib import Path

    doc = Path(__file__).resolve().parents[1] / "docs" / "controls.md"
    if not doc.is_file():
        pytest.skip("docs/controls.md is not in this checkout")
    rows = {}
    for line in doc.read_text().splitlines():
        if line.startswith("| `"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            rows.setdefault(cells[0].strip("`"), []).extend(cells)

    def fmt(m):
        return ", ".join(f"{a} {c:g}" for a, c in m.items()) if m else "— (ignored)"

    listed = [n for n in C.ALL_CONTROLS if n not in ACTUATORS and not (n[:2] == "AU" and n[-1] in "LR" and not n.startswith("AU46"))]
    for name in listed:
        if name == "_neutral":
            continue
        assert name in rows, f"{name} missing from docs/controls.md"
        assert fmt(C.CONTROL_MAP[name]) in rows[name], name
