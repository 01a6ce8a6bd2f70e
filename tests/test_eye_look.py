"""The cornea drawn clear and the pupil dark on a production eyeball (shiwa.rig.eye_look)."""

from __future__ import annotations

import numpy as np
import pytest

from shiwa.materials import Material, Surface, named_color
from shiwa.rig.eye_look import CORNEA_DEG, PUPIL_DEG, with_cornea


def _ball(radius, centre, n_lat=72, n_lon=32, bulge=0.0, hole_deg=0.0):
    """A UV sphere about +Z (pole at the front), optionally with a bulge at the front (a
    cornea) and a hole round the front pole (a pupil): (vertices, faces)."""
    lat = np.radians(np.linspace(0.0, 180.0, n_lat + 1))[1:-1]
    lat = lat[np.degrees(lat) > hole_deg] if hole_deg else lat
    lon = np.radians(np.linspace(0.0, 360.0, n_lon, endpoint=False))
    t, p = np.meshgrid(lat, lon, indexing="ij")
    r = radius * (1.0 + bulge * np.clip(1.0 - np.degrees(t) / 25.0, 0.0, None))
    ring = np.stack([r * np.sin(t) * np.cos(p), r * np.sin(t) * np.sin(p), r * np.cos(t)], axis=-1).reshape(-1, 3)
    verts = [ring]
    faces = []
    for i in range(len(lat) - 1):
        for j in range(n_lon):
            a, b = i * n_lon + j, i * n_lon + (j + 1) % n_lon
            c, d = a + n_lon, b + n_lon
            faces += [(a, c, b), (b, c, d)]
    back = len(ring)
    verts.append([[0.0, 0.0, -radius]])
    last = (len(lat) - 1) * n_lon
    faces += [(last + j, back, last + (j + 1) % n_lon) for j in range(n_lon)]
    if not hole_deg:
        front = back + 1
        verts.append([[0.0, 0.0, r.max()]])
        faces += [(front, j, (j + 1) % n_lon) for j in range(n_lon)]
    return np.concatenate(verts) + centre, np.array(faces)


def _eye(centre=(0.03, 0.0, 0.0), iris_in_front=False):
    """An outer sclera ball with a corneal bulge over an inner iris ball with a pupil hole."""
    sv, sf = _ball(0.012, centre, bulge=0.06)
    iv, i_f = _ball(0.0105, centre, hole_deg=4.0)
    if iris_in_front:
        iv = iv + (0.0, 0.0, 0.01)
    v = np.concatenate([sv, iv])
    f = np.concatenate([sf, i_f + len(sv)])
    fm = np.concatenate([np.zeros(len(sf), int), np.ones(len(i_f), int)])
    mats = (Material("M_ScleraLeft", (*named_color("sclera"), 1.0), defined=True),
            Material("M_IrisLeft", (*named_color("iris"), 1.0), defined=True))
    return v, Surface(f, None, fm, mats), len(sf)


def _angle(v, f, rows, centre, axis=(0.0, 0.0, 1.0)):
    d = v[f[rows]].mean(axis=1) - np.asarray(centre)
    return np.degrees(np.arccos(d @ np.asarray(axis) / np.linalg.norm(d, axis=1)))


def test_the_sclera_over_the_iris_becomes_a_clear_cornea_and_the_pupil_dark():
    centre = (0.03, 0.0, 0.0)
    v, s, n_sclera = _eye(centre)
    out = with_cornea(s, v)
    names = [m.name for m in out.materials]
    assert names[:2] == ["M_ScleraLeft", "M_IrisLeft"] and set(names[2:]) == {"M_ScleraLeft cornea", "M_IrisLeft pupil"}
    cornea = out.materials[names.index("M_ScleraLeft cornea")]
    assert cornea.blended and cornea.role == "cornea" and cornea.base_color[3] < 0.2
    assert out.materials[names.index("M_IrisLeft pupil")].base_color[:3] == pytest.approx(named_color("pupil"))
    rows = np.flatnonzero(out.face_material == names.index("M_ScleraLeft cornea"))
    assert len(rows) and (rows < n_sclera).all()  # only sclera faces, at the front
    assert _angle(v, s.faces, rows, centre).max() < CORNEA_DEG
    rest = np.flatnonzero(out.face_material == 0)
    assert _angle(v, s.faces, rest, centre).min() >= CORNEA_DEG - 1e-9
    pupil = np.flatnonzero(out.face_material == names.index("M_IrisLeft pupil"))
    ang = _angle(v, s.faces, pupil, centre)
    assert (pupil >= n_sclera).all() and ((ang < PUPIL_DEG) | (ang > 90.0)).all()
    assert ((ang < PUPIL_DEG)).any() and (ang > 90.0).any()  # the ring round the hole and the eye's inside
    iris_left = np.flatnonzero(out.face_material == 1)
    assert len(iris_left) and ((_angle(v, s.faces, iris_left, centre) >= PUPIL_DEG)).all()
    # the faces, their UVs (none here) and the input are as they were
    np.testing.assert_array_equal(out.faces, s.faces)
    np.testing.assert_array_equal(s.face_material, np.concatenate([np.zeros(n_sclera, int), np.ones(len(s.faces) - n_sclera, int)]))


def test_the_cornea_follows_the_bulge_of_an_eye_looking_aside():
    # the same eye turned 20 degrees about +Y: its cornea is about its own axis, not +Z
    v, s, n_sclera = _eye((0.0, 0.0, 0.0))
    a = np.radians(20.0)
    rot = np.array([[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]])
    v = v @ rot.T
    out = with_cornea(s, v)
    cornea = np.flatnonzero(out.face_material == [m.name for m in out.materials].index("M_ScleraLeft cornea"))
    axis = rot @ (0.0, 0.0, 1.0)
    assert _angle(v, s.faces, cornea, (0.0, 0.0, 0.0), axis).max() < CORNEA_DEG
    assert _angle(v, s.faces, cornea, (0.0, 0.0, 0.0)).max() > CORNEA_DEG  # +Z alone would have cut it elsewhere


def test_an_iris_in_front_of_its_sclera_or_a_head_without_eyes_is_left_alone():
    v, s, _ = _eye(iris_in_front=True)
    assert with_cornea(s, v) is s
    plain = Surface(s.faces, None, s.face_material, (Material("skin"), Material("lips")))
    assert with_cornea(plain, v) is plain
    assert with_cornea(Surface(s.faces), v).face_material is None


def test_a_textured_iris_keeps_its_own_pupil():
    from pathlib import Path

    v, s, _ = _eye()
    textured = Material("M_IrisLeft", (1.0, 1.0, 1.0, 1.0), texture=Path(__file__), defined=True)
    s = Surface(s.faces, None, s.face_material, (s.materials[0], textured))
    out = with_cornea(s, v)
    names = [m.name for m in out.materials]
    assert "M_ScleraLeft cornea" in names and "M_IrisLeft pupil" not in names


def test_untextured_lash_cards_become_a_veil_and_textured_ones_stay():
    from pathlib import Path

    from shiwa.rig.eye_look import LASH_ALPHA, with_lash_veil

    f = np.array([[0, 1, 2], [1, 3, 2], [2, 3, 4]])
    mats = (Material("M_Face"), Material("M_EyeLashes", (*named_color("lash"), 1.0), defined=True),
            Material("Lashes_textured", texture=Path(__file__), defined=True))
    s = Surface(f, None, np.array([0, 1, 2]), mats)
    out = with_lash_veil(s)
    assert out.materials[0] == mats[0] and out.materials[2] == mats[2]
    lash = out.materials[1]
    assert lash.blended and lash.base_color == pytest.approx((*named_color("lash"), LASH_ALPHA))
    np.testing.assert_array_equal(out.face_material, s.face_material)
    plain = Surface(f, None, np.array([0, 0, 0]), (Material("skin"),))
    assert with_lash_veil(plain) is plain and with_lash_veil(Surface(f)).face_material is None


def test_pictures_of_a_rig_draw_its_eyes_and_the_rig_keeps_the_files_materials():
    from shiwa.render.cli import drawn_surface

    class Rig:  # what drawn_surface reads of a rig
        pass

    v, s, _ = _eye()
    rig = Rig()
    rig.surface, rig.rest_vertices = s, v
    drawn = drawn_surface(rig)
    assert "M_ScleraLeft cornea" in [m.name for m in drawn.materials]
    assert [m.name for m in rig.surface.materials] == ["M_ScleraLeft", "M_IrisLeft"]
    rig.surface = None
    assert drawn_surface(rig) is None
