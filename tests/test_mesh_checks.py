"""The shared normals check used by the renderer and the wrinkle fitting."""

import numpy as np
import pytest

from shiwa.errors import MeshError
from shiwa.mesh import check_normals


def test_check_normals_accepts_one_finite_normal_per_vertex():
    n = check_normals([[0, 0, 1], [0, 2, 0]], 2)
    assert n.dtype == np.float64
    np.testing.assert_array_equal(n, [[0, 0, 1], [0, 2, 0]])


@pytest.mark.parametrize(
    "normals, message",
    [(np.zeros((3, 3)), "normals of shape \\(2, 3\\)"), (np.zeros((2, 2)), "normals of shape"),
     ([[0, 0, np.nan], [0, 0, 1]], "finite normals")],
)
def test_check_normals_names_what_came(normals, message):
    with pytest.raises(MeshError, match=message):
        check_normals(normals, 2)
