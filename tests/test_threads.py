"""One rig evaluated from several threads at once gives each thread the serial result."""

from concurrent.futures import ThreadPoolExecutor

import numpy as np

import shiwa

CONTROLS = [{"surprise": 1.0}, {"happiness": 0.8, "jawOpen": 0.4}, {"anger": 1.0}, {"AU1": 0.5, "eyeBlinkLeft": 1.0},
            {"fear": 1.0}, {}, {"disgust": 0.7}, {"sadness": 1.0, "jawOpen": 1.0}]


def test_threads_share_one_rig_without_corrupting_frames():
    rig = shiwa.default_rig("low")
    serial = [rig.evaluate_with_normals(c) for c in CONTROLS]
    jobs = [k % len(CONTROLS) for k in range(160)]

    def run(k):
        x, n = rig.evaluate_with_normals(CONTROLS[k])
        return k, x, n

    with ThreadPoolExecutor(max_workers=4) as pool:
        results = list(pool.map(run, jobs))
    worst_x = max(float(np.abs(x - serial[k][0]).max()) for k, x, _ in results)
    worst_n = max(float(np.abs(n - serial[k][1]).max()) for k, _, n in results)
    assert worst_x == 0.0 and worst_n == 0.0, (worst_x, worst_n)


def test_threads_evaluating_positions_only_match_the_serial_result():
    rig = shiwa.default_rig("low")
    serial = [rig.evaluate(c) for c in CONTROLS]
    with ThreadPoolExecutor(max_workers=4) as pool:
        results = list(pool.map(lambda k: (k, rig.evaluate(CONTROLS[k])), [k % len(CONTROLS) for k in range(200)]))
    assert all(np.array_equal(x, serial[k]) for k, x in results)


def test_what_a_rig_exposes_is_read_only():
    import pytest

    rig = shiwa.default_rig("low")
    before = rig.evaluate({"surprise": 1.0}).copy()
    arrays = [rig.rest_vertices, rig.faces, rig.rest_normals, rig.order, rig.muscle_fields[0].displacement,
              rig.wrinkle_regions[0].normal, rig.skeleton.weights, rig.skeleton.pivots,
              next(iter(rig.landmarks.values())), next(iter(rig.parts.values())), rig.transform.rotation]
    for a in arrays:
        with pytest.raises(ValueError, match="read-only"):
            a[0] = a[0] + 1
    with pytest.raises(TypeError):
        rig.landmarks["nose_tip"] = np.zeros(3)
    np.testing.assert_array_equal(rig.evaluate({"surprise": 1.0}), before)


def test_evaluate_actuators_checks_names_and_ranges_as_evaluate_does():
    import math

    import pytest

    from shiwa.errors import ControlError

    rig = shiwa.default_rig("low")
    for bad, message in (({"jaw": 5.0}, r"'jaw' in \[0, 1\], got 5.0"), ({"jaw": -0.1}, r"in \[0, 1\]"),
                         ({"jaw": math.nan}, r"in \[0, 1\], got nan"), ({"jaww": 0.5}, "closest: jaw"),
                         ({"jawOpen": 0.5}, "control names .* go to FaceRig.evaluate"),
                         ({"jaw": True}, "as a number"), ([("jaw", 1.0)], "a mapping")):
        with pytest.raises(ControlError, match=message):
            rig.evaluate_actuators(bad)
        with pytest.raises(ControlError, match=message):
            rig.evaluate_actuators_with_normals(bad)
    np.testing.assert_array_equal(rig.evaluate_actuators({"jaw": 0.5}), rig.evaluate({"jawOpen": 0.5}))
