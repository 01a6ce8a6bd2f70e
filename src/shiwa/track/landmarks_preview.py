"""A picture of placed landmarks for the user to check: the straight-on render the face was
tracked in, each of the 18 landmarks drawn where it lies on the mesh (projected back into the
picture) as a numbered dot, and a legend of the numbers' names beside the render."""

from __future__ import annotations

import numpy as np

__all__ = ["preview_image"]

#: Colours of the markers: midline, subject's left, subject's right (sRGB).
MIDLINE, LEFT, RIGHT = (255, 236, 90), (90, 220, 255), (255, 120, 200)
LEGEND_BACKGROUND = (24, 25, 28)


def _colour(name: str):
    return LEFT if name.endswith("_left") else RIGHT if name.endswith("_right") else MIDLINE


def preview_image(placement, *, reference=None) -> np.ndarray:
    """(H, W + legend, 3) uint8: ``placement.image`` with its landmarks numbered, and a legend.

    reference : optional name -> (3,) points in the mesh's frame (hand-made landmarks), drawn as
        white crosses, so the two can be compared.
    """
    from PIL import Image, ImageDraw, ImageFont

    render = Image.fromarray(np.ascontiguousarray(placement.image))
    w, h = render.size
    size = max(10, round(h / 40))
    try:
        font = ImageFont.load_default(size=size)
        small = ImageFont.load_default(size=max(8, round(size * 0.8)))
    except TypeError:  # Pillow < 10.1 has one size only
        font = small = ImageFont.load_default()
    legend_w = 12 * size
    image = Image.new("RGB", (w + legend_w, h), LEGEND_BACKGROUND)
    image.paste(render, (0, 0))
    draw = ImageDraw.Draw(image)
    r = max(2, round(w / 200))
    names = list(placement.landmarks)
    xy, _ = placement.camera.project(np.stack([placement.landmarks[n] for n in names]), (w, h))
    if reference is not None:
        ref = [n for n in names if n in reference]
        rxy, _ = placement.camera.project(np.stack([np.asarray(reference[n], dtype=np.float64) for n in ref]), (w, h))
        for x, y in rxy:
            draw.line([(x - 2 * r, y - 2 * r), (x + 2 * r, y + 2 * r)], fill=(255, 255, 255), width=1)
            draw.line([(x - 2 * r, y + 2 * r), (x + 2 * r, y - 2 * r)], fill=(255, 255, 255), width=1)
    for k, (name, (x, y)) in enumerate(zip(names, xy), start=1):
        colour = _colour(name)
        draw.ellipse([x - r, y - r, x + r, y + r], fill=colour, outline=(0, 0, 0))
        # numbers outward from the midline, above for the brows, below for the rest
        side = 1 if name.endswith("_left") else -1 if name.endswith("_right") else 0
        dy = -2.2 * r if name.startswith(("brow", "forehead", "glabella")) else 2.2 * r
        anchor = ("l" if side > 0 else "r" if side < 0 else "m") + ("b" if dy < 0 else "t")
        draw.text((x + side * r, y + dy), str(k), fill=colour, font=small, anchor=anchor, stroke_width=2,
                  stroke_fill=(0, 0, 0))
    line = (h - 2 * size) / (len(names) + 2)
    draw.text((w + size, size), "landmarks", fill=(230, 230, 230), font=font)
    for k, name in enumerate(names, start=1):
        draw.text((w + size, size + line * (k + 1)), f"{k:2d} {name}", fill=_colour(name), font=small)
    if reference is not None:
        draw.text((w + size, size + line * (len(names) + 1.6)), " x  reference", fill=(255, 255, 255), font=small)
    return np.asarray(image)
