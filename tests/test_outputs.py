"""Outputs: a destination that cannot be written is refused before any work, with a clear
error; temporaries of a killed run are cleaned up by the next; the video encoder dies with its
parent."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from shiwa.atomic import atomic_path, check_writable, write_atomic
from shiwa.errors import OutputError, ShiwaError


def test_a_directory_a_file_parent_and_a_read_only_folder_are_refused(tmp_path):
    (tmp_path / "adir").mkdir()
    with pytest.raises(OutputError, match="got the directory"):
        check_writable(tmp_path / "adir")
    (tmp_path / "afile").write_text("x")
    with pytest.raises(OutputError, match="is a file, not a folder"):
        check_writable(tmp_path / "afile" / "out.png")
    with pytest.raises(OutputError, match="is a file, not a folder"):
        write_atomic(tmp_path / "afile" / "deeper" / "out.png", b"data")
    assert (tmp_path / "afile").read_text() == "x"
    assert issubclass(OutputError, ShiwaError)


def test_a_read_only_folder_is_refused(tmp_path):
    if os.geteuid() == 0:
        pytest.skip("running as root: permission bits do not stop writes, so the read-only case cannot be shown")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(OutputError, match="not writable"):
            check_writable(ro / "out.png")
    finally:
        ro.chmod(0o700)


def test_a_missing_folder_is_fine_and_made_on_write(tmp_path):
    target = tmp_path / "new" / "deeper" / "out.bin"
    assert check_writable(target) == target
    write_atomic(target, b"abc")
    assert target.read_bytes() == b"abc"


def test_a_write_failing_midway_keeps_the_old_file(tmp_path):
    target = tmp_path / "keep.bin"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("render failed")
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.bin"]


def test_a_killed_runs_temporary_is_removed_by_the_next_write(tmp_path):
    target = tmp_path / "face.mp4"
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / f".face.tmp-{dead.pid}.mp4"
    stale.write_bytes(b"left by a killed run")
    alive = tmp_path / f".face.tmp-{os.getppid()}.mp4"  # a live process's: kept
    alive.write_bytes(b"in progress")
    other = tmp_path / f".other.tmp-{dead.pid}.mp4"  # another target's: not ours to touch
    other.write_bytes(b"x")
    write_atomic(target, b"new")
    assert not stale.exists() and alive.exists() and other.exists()
    assert target.read_bytes() == b"new"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie (exited, not yet reaped) counts as gone
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the encoder's parent-death signal is Linux's")
def test_the_video_encoder_dies_with_a_killed_parent(tmp_path):
    """The parent forks a worker that inherits the encoder's pipe (as a render pool would), so
    the pipe does not close when the parent is killed: only the parent-death signal ends ffmpeg."""
    pytest.importorskip("imageio_ffmpeg")
    script = textwrap.dedent(f"""
        import os, sys, time
        import numpy as np
        from shiwa.render.video import _Mp4Writer
        w = _Mp4Writer(__import__("pathlib").Path({str(tmp_path / "x.mp4")!r}), 30.0)
        w.append(np.zeros((64, 64, 3), np.uint8))
        worker = os.fork()
        if worker == 0:
            time.sleep(30)
            os._exit(0)
        print(w.proc.pid, worker, flush=True)
        time.sleep(60)
    """)
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    child, worker = (int(x) for x in parent.stdout.readline().split())
    try:
        assert _alive(child)
        parent.send_signal(signal.SIGKILL)
        parent.wait()
        deadline = time.monotonic() + 5.0
        while _alive(child) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _alive(child), "ffmpeg outlived its killed parent"
    finally:
        for pid in (worker, child):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def test_a_file_size_limit_is_a_clear_error_and_leaves_no_partial_file(tmp_path):
    """The process may write at most 4 KB a file (RLIMIT_FSIZE); a figure is larger. The write
    fails with EFBIG (Python ignores SIGXFSZ), which must come out as the command's error."""
    import resource

    target = tmp_path / "figs"

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))

    run = subprocess.run([sys.executable, "-m", "shiwa.cli", "figures", "--out", str(target), "--only", "fig6"],
                         capture_output=True, text=True, preexec_fn=limit, timeout=300)
    assert run.returncode == 2, run.stderr[-2000:]
    assert "shiwa figures: error: cannot write" in run.stderr and "Traceback" not in run.stderr
    assert not any(p.suffix == ".png" and not p.name.startswith(".") for p in target.glob("*"))
    assert not list(target.glob(".*tmp*"))
