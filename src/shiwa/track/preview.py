"""A picture of placed landmarks for the user to check: the straight-on render the face was
tracked in, each of the 18 landmarks drawn where it lies on the mesh (projected back into the
picture), with its name; the tracked pixel is a small ring when the cast moved the point."""

from __future__ import annotations

import numpy as np

__all__ = ["preview_image"]

#: Colours of the markers: midline, subject's left, subject's right (sRGB).
MIDLINE, LEFT, RIGHT = (255, 236, 90), (90, 220, 255), (255, 120, 200)


def preview_image(placement, *, reference=None) -> np.ndarray:
    """(H, W, 3) uint8: ``placement.image`` with its landmarks and their names drawn.

    reference : optional name -> (3,) points in the mesh's frame (hand-made landmarks), drawn as
        white crosses, so the two can be compared.
    """
    from PIL import Image, ImageDraw, ImageFont

    image = Image.fromarray(np.ascontiguousarray(placement.image))
    draw = ImageDraw.Draw(image)
    w, h = image.size
    r = max(2, round(w / 170))
    try:
        font = ImageFont.load_default(size=max(10, round(w / 55)))
    except TypeError:  # Pillow < 10.1 has one size only
        font = ImageFont.load_default()
    names = list(placement.landmarks)
    xy, _ = placement.camera.project(np.stack([placement.landmarks[n] for n in names]), (w, h))
    if reference is not None:
        ref = [n for n in names if n in reference]
        rxy, _ = placement.camera.project(np.stack([np.asarray(reference[n], dtype=np.float64) for n in ref]), (w, h))
        for x, y in rxy:
            draw.line([(x - r, y - r), (x + r, y + r)], fill=(255, 255, 255), width=1)
            draw.line([(x - r, y + r), (x + r, y - r)], fill=(255, 255, 255), width=1)
    for name, (x, y) in zip(names, xy):
        colour = LEFT if name.endswith("_left") else RIGHT if name.endswith("_right") else MIDLINE
        tracked = placement.pixels.get(name)
        if tracked is not None and np.hypot(*(np.asarray(tracked) - (x, y))) > 1.5:
            tx, ty = tracked
            draw.ellipse([tx - r, ty - r, tx + r, ty + r], outline=colour, width=1)
        draw.ellipse([x - r, y - r, x + r, y + r], fill=colour, outline=(0, 0, 0))
        label = name.replace("_left", " L").replace("_right", " R")
        anchor = "lm" if name.endswith("_left") else "rm" if name.endswith("_right") else "mm"
        dx = 2 * r if anchor == "lm" else -2 * r if anchor == "rm" else 0
        dy = 0 if anchor != "mm" else (-3 * r if name in ("forehead_top", "glabella", "upper_lip") else 3 * r)
        draw.text((x + dx, y + dy), label, fill=colour, font=font, anchor=anchor, stroke_width=2, stroke_fill=(0, 0, 0))
    return np.asarray(image)
