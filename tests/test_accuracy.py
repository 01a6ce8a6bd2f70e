"""The accuracy harness's performances (shiwa.track.accuracy.random_sequence)."""

import numpy as np
import pytest

from shiwa.errors import ShiwaError
from shiwa.track.accuracy import EXCLUSIVE_PAIRS, random_sequence


def _pulse_starts(column: np.ndarray) -> int:
    """How many times a control rises from rest (0) to a value."""
    on = column > 0.0
    return int(np.count_nonzero(on[1:] & ~on[:-1]) + on[0])


def test_repeats_moves_every_control_and_the_rest_second_is_still():
    fps, seconds = 10.0, 40.0
    c, heads, names = random_sequence(int((seconds + 1) * fps), fps=fps, repeats=3, active=4.0, seed=3)
    rest = int(fps)
    assert np.all(c[:rest] == 0.0) and np.all(heads[:rest] == 0.0)
    peaks = dict(zip(names, c[rest:].max(axis=0)))
    low = [n for n, p in peaks.items() if p < 0.3 and n != "mouthClose"]
    assert not low  # every pulse peaks at 0.3 or more
    assert peaks["mouthClose"] > 0.0  # capped by jawOpen, so it may peak lower
    starts = np.array([_pulse_starts(c[:, k]) for k in range(len(names))])
    # three pulses each; two of them may overlap and read as one rise
    assert starts.min() >= 1 and starts.max() <= 3
    assert np.mean(starts) > 2.3


def test_repeats_keeps_the_sequence_rules():
    c, _, names = random_sequence(300, fps=10.0, repeats=2, seed=4)
    for a, b in EXCLUSIVE_PAIRS:
        assert not np.any((c[:, names.index(a)] > 0) & (c[:, names.index(b)] > 0)), (a, b)
    assert np.all(c[:, names.index("mouthClose")] <= c[:, names.index("jawOpen")] + 1e-12)
    assert c.min() >= 0.0 and c.max() <= 1.0


def test_repeats_must_be_positive():
    with pytest.raises(ShiwaError, match="repeats"):
        random_sequence(50, repeats=0)
