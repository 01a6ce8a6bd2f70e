"""``shiwa track --preview``: the input video side by side with the face it re-creates.

Each preview frame is the video frame (scaled to at most ``MAX_HEIGHT`` rows) on the left and
shiwa's render of the rig (the built-in head, or ``--mesh/--landmarks``) with the tracked
controls and head pose on the right, at the same size. A frame with no face (a gap) shows a
blank panel on the right: nothing was tracked there.
"""

from __future__ import annotations

import numpy as np

__all__ = ["MAX_HEIGHT", "PreviewRenderer", "preview_size"]

MAX_HEIGHT = 480
GAP_GREY = 40


def preview_size(size: tuple[int, int], max_height: int = MAX_HEIGHT) -> tuple[int, int]:
    """(width, height) of one panel: the video's size scaled to at most ``max_height`` rows,
    both even (H.264 wants even sizes)."""
    w, h = size
    scale = min(1.0, max_height / h)
    pw, ph = max(2, int(round(w * scale / 2)) * 2), max(2, int(round(h * scale / 2)) * 2)
    return pw, ph


class PreviewRenderer:
    """``frame(image, tracked)`` -> one (H, 2 W, 3) uint8 preview frame.

    rig : the rig to drive (``shiwa.render.cli.load_rig``)
    size : the video's (width, height)
    """

    def __init__(self, rig, size: tuple[int, int], *, max_height: int = MAX_HEIGHT):
        from ..render.cli import rig_camera

        self.rig = rig
        self.size = preview_size(size, max_height)
        self.camera = rig_camera(rig, size=self.size)
        w, h = self.size
        self._gap = np.full((h, w, 3), GAP_GREY, dtype=np.uint8)

    def _scaled(self, image: np.ndarray) -> np.ndarray:
        w, h = self.size
        if image.shape[1] == w and image.shape[0] == h:
            return image
        from PIL import Image

        return np.asarray(Image.fromarray(image).resize((w, h), Image.Resampling.BILINEAR))

    def render(self, tracked) -> np.ndarray:
        """The rig with ``tracked``'s controls and head ((H, W, 3) uint8), or the gap panel."""
        if tracked.controls is None:
            return self._gap
        from ..frame import Frame
        from ..render.cli import render_frames

        frame = Frame({n: v for n, v in tracked.controls.items() if v > 0.0}, head=tracked.head)
        return next(render_frames(self.rig, [frame], size=self.size, camera=self.camera))

    def frame(self, image: np.ndarray, tracked) -> np.ndarray:
        return np.concatenate([self._scaled(image), self.render(tracked)], axis=1)
