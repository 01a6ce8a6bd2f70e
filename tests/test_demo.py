"""The demo's pieces that are cheap enough to test: the expression sheet and the sequence."""

import numpy as np
from PIL import Image

from shiwa.anim.timeline import demo_timeline
from shiwa.demo import SHEET, write_expression_sheet
from shiwa.rig.build import default_rig


def test_expression_sheet_has_a_distinct_tile_per_expression(tmp_path):
    tile = 96
    path = write_expression_sheet(default_rig("low"), tmp_path / "sheet.png", tile=tile)
    image = np.asarray(Image.open(path).convert("RGB")).astype(float)
    assert image.shape == (2 * tile, 4 * tile, 3)
    tiles = [image[(k // 4) * tile + 24 : (k // 4 + 1) * tile, (k % 4) * tile : (k % 4 + 1) * tile] for k in range(len(SHEET))]
    for tile_image in tiles:
        assert tile_image.std() > 10.0  # a face was drawn, not an empty tile
    neutral = tiles[0]
    for name, other in zip(SHEET[1:], tiles[1:]):
        assert np.abs(other - neutral).mean() > 0.2, name


def test_demo_sequence_is_about_eight_seconds_and_returns_to_rest():
    timeline = demo_timeline()
    assert 7.0 <= timeline.duration <= 9.0
    frames = timeline.sample(30.0)
    rig = default_rig("low")
    first = rig.evaluate(frames[0].controls)
    last = rig.evaluate(frames[-1].controls)
    np.testing.assert_allclose(first, rig.rest_vertices, atol=1e-12)
    np.testing.assert_allclose(last, rig.rest_vertices, atol=1e-12)
    peak = max(np.abs(rig.evaluate(f.controls) - rig.rest_vertices).max() for f in frames[::10])
    assert peak > 0.003  # the expressions move the face by millimetres
