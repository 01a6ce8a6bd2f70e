"""The command line refuses what it cannot honour, before any work, with a clear error and exit
status 2: empty or malformed controls, unwritable outputs, absurd frame counts; and it uses a
timeline's own frame rate."""

import json

import pytest

from shiwa.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    err = capsys.readouterr().err
    return code, err


@pytest.mark.parametrize("argv, message", [
    (("--controls", ""), "at least one item"),
    (("--controls", "AU1=0_5"), "a number after '=' in 'AU1=0_5'"),
    (("--expression", ""), "--expression: expected one of"),
])
def test_render_refuses_empty_or_malformed_controls(capsys, tmp_path, argv, message):
    code, err = run(capsys, "render", *argv, "--out", str(tmp_path / "x.png"))
    assert code == 2 and message in err and err.startswith("shiwa render: error:")
    assert not (tmp_path / "x.png").exists()


def test_render_refuses_an_unwritable_target_before_building_anything(capsys, tmp_path, monkeypatch):
    from shiwa.render import cli

    monkeypatch.setattr(cli, "load_rig", lambda *a, **k: pytest.fail("the rig was built before the output was checked"))
    (tmp_path / "taken.png").mkdir()
    code, err = run(capsys, "render", "--expression", "surprise", "--out", str(tmp_path / "taken.png"))
    assert code == 2 and "got the directory" in err
    (tmp_path / "file").write_text("x")
    code, err = run(capsys, "render", "--expression", "surprise", "--out", str(tmp_path / "file" / "x.png"))
    assert code == 2 and "is a file, not a folder" in err


def _timeline(tmp_path, seconds, fps=None):
    data = {"keyframes": [{"time": 0.0, "controls": {}}, {"time": seconds, "controls": {"AU1": 1.0}}]}
    if fps is not None:
        data["fps"] = fps
    p = tmp_path / "t.json"
    p.write_text(json.dumps(data))
    return p


def test_animate_refuses_millions_of_frames_and_says_how_many(capsys, tmp_path, monkeypatch):
    from shiwa.render import cli

    monkeypatch.setattr(cli, "load_rig", lambda *a, **k: pytest.fail("frames were planned past the limit"))
    src = _timeline(tmp_path, 100_000.0)  # a time typed in milliseconds
    code, err = run(capsys, "animate", str(src), "--out", str(tmp_path / "x.mp4"))
    assert code == 2 and "3,000,001 frames at 30 fps" in err and "--max-frames 100,000" in err
    code, err = run(capsys, "animate", str(_timeline(tmp_path, 2.0)), "--out", str(tmp_path / "x.mp4"),
                    "--fps", "1e9")
    assert code == 2 and "more than --max-frames" in err
    assert not (tmp_path / "x.mp4").exists()


def test_a_timelines_own_fps_is_the_default_and_the_count_is_printed(capsys, tmp_path, monkeypatch):
    from shiwa.render import cli

    seen = {}

    def fake_video(frames, out, *, fps, n_frames):
        seen.update(fps=fps, n=n_frames)
        return out

    monkeypatch.setattr(cli, "load_rig", lambda *a, **k: object())
    monkeypatch.setattr(cli, "render_frames", lambda rig, frames, **k: iter(frames))
    import shiwa.render.video as video

    monkeypatch.setattr(video, "write_video", fake_video)
    src = _timeline(tmp_path, 2.0, fps=12)
    code = main(["animate", str(src), "--out", str(tmp_path / "x.gif")])
    out = capsys.readouterr().out
    assert code == 0 and seen["fps"] == 12 and seen["n"] == 25
    assert "25 frames at 12 fps: 2.1 s of video" in out


def test_a_sparse_bare_list_warns_that_it_is_read_as_a_capture(tmp_path):
    from shiwa.render.cli import load_performance

    p = tmp_path / "keys.json"
    p.write_text(json.dumps([{"time": 0.0, "controls": {"AU1": 0.0}}, {"time": 1.0, "controls": {"AU1": 1.0}},
                             {"time": 2.0, "controls": {"AU1": 0.5}}]))
    with pytest.warns(RuntimeWarning, match=r'read as a captured performance .*"keyframes"'):
        frames = load_performance(p, 10.0)
    assert len(frames) == 21 and frames.fps == 10.0


def test_an_unknown_region_in_a_timeline_is_an_error_where_it_meets_the_rig(tmp_path):
    from shiwa.anim.timeline import timeline_from_dict
    from shiwa.errors import ExportError
    from shiwa.export.gltf import export_gltf
    from shiwa.export.testvectors import synthetic_runtime

    rt = synthetic_runtime()
    regions = [w.name for w in rt.wrinkles]
    typo = timeline_from_dict({"keyframes": [{"time": 0.0, "controls": {}, "n_s": {regions[0] + "x": 0.5}},
                                             {"time": 1.0, "controls": {}}]})
    with pytest.raises(ExportError, match=rf"frame 0: expected n_s keys among the wrinkle regions .*did you mean '{regions[0]}'"):
        export_gltf(rt, tmp_path / "x.glb", animation=typo)
    assert not (tmp_path / "x.glb").exists()
    good = timeline_from_dict({"keyframes": [{"time": 0.0, "controls": {}, "n_s": {regions[0]: 0.5}},
                                             {"time": 1.0, "controls": {}, "n_s": {regions[0]: 0.5}}]})
    assert export_gltf(rt, tmp_path / "y.glb", animation=good).is_file()


def test_export_takes_the_timelines_own_fps_and_refuses_millions_of_frames(capsys, tmp_path, monkeypatch):
    from shiwa.export import cli as export_cli

    monkeypatch.setattr(export_cli, "rig_from_args", lambda *a: pytest.fail("the rig was built before the checks"))
    code = main(["export", "--timeline", str(_timeline(tmp_path, 100_000.0)), "--out", str(tmp_path / "x.glb")])
    assert code == 2 and "3,000,001 frames at 30 fps" in capsys.readouterr().err
    (tmp_path / "dir.glb").mkdir()
    code = main(["export", "--out", str(tmp_path / "dir.glb")])
    assert code == 2 and "got the directory" in capsys.readouterr().err


def test_quality_picks_the_builtin_heads_level_of_detail(monkeypatch, tmp_path):
    """--quality reaches the rig: export builds the built-in head at the level asked, and an
    unknown level is refused by the parser before any work."""
    from shiwa.export import cli as export_cli

    class Built(Exception):
        pass

    def built(mesh, landmarks, quality=None):
        raise Built(quality)

    monkeypatch.setattr(export_cli, "rig_from_args", built)
    with pytest.raises(Built) as got:
        main(["export", "--out", str(tmp_path / "x.glb"), "--quality", "medium"])
    assert got.value.args == ("medium",)
    with pytest.raises(Built) as got:
        main(["export", "--out", str(tmp_path / "x.glb")])
    assert got.value.args == (None,)  # rig_from_args' default: "high"
    with pytest.raises(SystemExit) as exc:
        main(["export", "--out", str(tmp_path / "x.glb"), "--quality", "ultra"])
    assert exc.value.code == 2
    assert not (tmp_path / "x.glb").exists()


def test_a_mesh_without_landmarks_is_rigged_with_found_landmarks(monkeypatch, tmp_path):
    """--mesh alone: render, export and the track preview build the rig with landmarks=None, so
    ``build_rig`` finds them by face tracking (and warns that it did); --landmarks alone is
    refused before any work."""
    from shiwa.export import cli as export_cli
    from shiwa.render import cli as render_cli
    from shiwa.rig import build

    calls = []

    class Built(Exception):
        pass

    def fake_build_rig(mesh, landmarks=None, **kw):
        calls.append((mesh, landmarks, kw.get("quality")))
        raise Built

    monkeypatch.setattr(build, "build_rig", fake_build_rig)
    with pytest.raises(Built):
        render_cli.load_rig("head.obj", None)
    with pytest.raises(Built):
        export_cli.rig_from_args("head.obj", None, "low")
    assert calls == [("head.obj", None, "high"), ("head.obj", None, "low")]
    assert main(["render", "--landmarks", str(tmp_path / "lm.json"), "--out", str(tmp_path / "x.png")]) == 2
    assert main(["export", "--landmarks", str(tmp_path / "lm.json"), "--out", str(tmp_path / "x.glb")]) == 2
    assert not any(tmp_path.iterdir())


def test_warnings_reach_the_terminal_as_one_line_naming_the_command(monkeypatch, tmp_path, capsys):
    import warnings

    from shiwa import figures

    def run(args):
        warnings.warn("the landmarks were found by face tracking", UserWarning, stacklevel=2)
        return 0

    monkeypatch.setattr(figures, "cli_figures", run)
    assert main(["figures", "--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    assert err == "shiwa figures: warning: the landmarks were found by face tracking\n"
