"""JSON input read the same way everywhere (landmarks, timelines, captures): a text that is not
UTF-8, is not JSON, or is nested deeper than the parser can follow gets a clear shiwa error
naming the file, never a ``UnicodeDecodeError`` or a ``RecursionError``."""

from __future__ import annotations

import json
from pathlib import Path

from .errors import ShiwaError

__all__ = ["parse_json", "read_json_text"]


def read_json_text(path, *, error: type[ShiwaError] = ShiwaError, what: str = "JSON") -> str:
    """The text of ``path`` (UTF-8, a byte-order mark allowed), or ``error`` saying why not."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise error(f"could not read {what} file {str(p)!r}: {exc.strerror or exc}") from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(f"{p.name}: expected UTF-8 text, got a byte 0x{raw[exc.start]:02x} that is not UTF-8 "
                    f"at offset {exc.start}") from None


def parse_json(text: str, name: str, *, error: type[ShiwaError] = ShiwaError):
    """``json.loads(text)``, or ``error`` naming ``name`` and where the text goes wrong."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise error(f"{name}: not valid JSON (line {e.lineno}, column {e.colno}: {e.msg})") from None
    except RecursionError:
        # shiwa's formats nest a few levels; this is a damaged or hostile file
        raise error(f"{name}: expected JSON nested a few levels deep, got arrays or objects nested "
                    "deeper than the JSON parser can follow") from None
