"""The paper's figures: written atomically as non-blank PNGs; fig9 hook; error paths."""

import sys
import types
from argparse import Namespace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib", reason="the figures need matplotlib (the render extra)")
PIL = pytest.importorskip("PIL.Image", reason="reading the PNGs back needs Pillow")

from shiwa import ShiwaError  # noqa: E402
from shiwa import figures  # noqa: E402


def _ink(path: Path) -> float:
    img = np.asarray(PIL.open(path).convert("L"), dtype=np.float64)
    return float(np.mean(img < 128))


def test_all_figures_written_and_printed(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(figures, "_fig9", lambda: None)
    rc = figures.cli_figures(Namespace(out=str(tmp_path), only=None))
    assert rc == 0
    printed = capsys.readouterr().out.split()
    names = [f"fig{k}" for k in range(3, 9)]
    assert printed == [str(tmp_path / f"{n}.png") for n in names]
    for n in names:
        p = tmp_path / f"{n}.png"
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        w, h = PIL.open(p).size
        assert w >= 500 and h >= 400
        assert 0.003 < _ink(p) < 0.5, n  # drawn, not blank and not a solid block
    assert not list(tmp_path.glob(".*tmp*"))  # no temporary files left behind


def test_only_and_fig9_hook(tmp_path, monkeypatch):
    calls = []

    def fake_fig9(path):
        calls.append(Path(path))
        Path(path).write_bytes(b"png")
        return Path(path)

    module = types.ModuleType("shiwa.rig.wrinkle_figure")
    module.fig9 = fake_fig9
    monkeypatch.setitem(sys.modules, "shiwa.rig.wrinkle_figure", module)
    assert "fig9" in figures.available_figures()
    paths = figures.write_figures(tmp_path, only=["fig4", "fig9"])
    assert paths == [tmp_path / "fig4.png", tmp_path / "fig9.png"] and calls == [tmp_path / "fig9.png"]


def test_fig9_absent_is_skipped(monkeypatch):
    real = figures.importlib.import_module

    def missing(name):
        if name == "shiwa.rig.wrinkle_figure":
            raise ModuleNotFoundError("no module", name=name)
        return real(name)

    monkeypatch.delitem(sys.modules, "shiwa.rig.wrinkle_figure", raising=False)
    monkeypatch.setattr(figures.importlib, "import_module", missing)
    assert "fig9" not in figures.available_figures()
    with pytest.raises(ShiwaError, match="fig9 needs"):
        figures.write_figures("unused", only=["fig9"])


def test_fig9_broken_dependency_is_not_hidden(monkeypatch):
    def broken(name):
        raise ModuleNotFoundError("no module named 'somedep'", name="somedep")

    monkeypatch.setattr(figures.importlib, "import_module", broken)
    with pytest.raises(ModuleNotFoundError):
        figures.available_figures()


def test_unknown_figure_raises(tmp_path):
    with pytest.raises(ShiwaError, match=r"figure names among .*got \['fig1'\]"):
        figures.write_figures(tmp_path, only=["fig1"])
    assert not any(tmp_path.iterdir())


def test_failed_figure_leaves_old_file(tmp_path, monkeypatch):
    target = tmp_path / "fig4.png"
    target.write_bytes(b"old")

    def boom(*a, **k):
        raise RuntimeError("disk full")

    from matplotlib.figure import Figure

    monkeypatch.setattr(Figure, "savefig", boom)
    with pytest.raises(RuntimeError):
        figures.fig4(target)
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["fig4.png"]


def test_missing_matplotlib_is_named(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    with pytest.raises(ShiwaError, match=r"matplotlib .*shiwa\[render\]"):
        figures.fig4(tmp_path / "fig4.png")
