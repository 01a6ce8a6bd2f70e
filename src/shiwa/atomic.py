"""Writing outputs so that a failure never leaves a half-written or destroyed file:
everything goes to a temporary file beside the target and is renamed into place.

Temporary files are named ``.{stem}.tmp-{pid}{suffix}``. One left behind by a process that was
killed (SIGKILL leaves no chance to clean up) is removed the next time shiwa writes that target,
once no process of that id is alive. ``check_writable`` tells before any work whether a target
can be written at all, so a long render never fails at its last step.
"""

from __future__ import annotations

import contextlib
import os
import re
from collections.abc import Iterator
from pathlib import Path

from .errors import OutputError

__all__ = ["atomic_path", "write_atomic", "check_writable"]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True


def _remove_stale(path: Path, suffix: str) -> None:
    """Remove ``.{stem}.tmp-{pid}{suffix}`` files beside ``path`` whose process is gone."""
    pattern = re.compile(re.escape(f".{path.stem}.tmp-") + r"(\d+)" + re.escape(suffix) + "$")
    try:
        entries = list(path.parent.iterdir())
    except OSError:
        return
    for entry in entries:
        m = pattern.match(entry.name)
        if m and int(m[1]) != os.getpid() and not _alive(int(m[1])):
            with contextlib.suppress(OSError):
                entry.unlink()


def check_writable(path, *, what: str = "output") -> Path:
    """``path`` itself if a file can be written there, else ``OutputError`` saying why: the
    target is a directory, its parent is a file, or the folder is not writable."""
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"expected a file path for the {what}, got the directory {str(path)!r}")
    parent = path.parent
    probe = parent
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise OutputError(f"cannot write the {what} {str(path)!r}: {str(probe)!r} is a file, not a folder")
    if probe.exists() and not os.access(probe, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write the {what} {str(path)!r}: the folder {str(probe)!r} is not writable")
    if path.exists() and not os.access(path, os.W_OK) and not os.access(parent, os.W_OK):
        raise OutputError(f"cannot write the {what} {str(path)!r}: permission denied")
    return path


@contextlib.contextmanager
def atomic_path(path, *, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    ``suffix`` (default: the target's) is kept so that writers that pick a format from the
    file name (imageio, Pillow) still see it. On any exception the temporary file is removed
    and the target is left as it was. An ``OSError`` (no space, no permission, a directory in
    the way) comes out as ``OutputError`` naming the target.
    """
    path = Path(path)
    check_writable(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot write {str(path)!r}: {exc.strerror or exc}") from None
    suffix = path.suffix if suffix is None else suffix
    _remove_stale(path, suffix)
    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}{suffix}")
    try:
        try:
            yield tmp
            os.replace(tmp, path)
        except OSError as exc:
            raise OutputError(f"cannot write {str(path)!r}: {exc.strerror or exc}") from None
    finally:
        with contextlib.suppress(OSError):
            if tmp.exists():
                tmp.unlink()


def write_atomic(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; return the path."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)
