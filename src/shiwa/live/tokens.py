"""Rooms and their tokens: HMAC-SHA256 over (room, role, expiry) with the server's secret.

A token is ``v1.<role>.<expiry>.<mac>``: role ``s`` (sender) or ``v`` (viewer), expiry in
Unix seconds, ``mac`` the URL-safe base64 of HMAC-SHA256(secret, "shiwa-live/v1|room|role|expiry").
The room is not written in the token, it is in the MAC: a token shown to another room fails
as a tampered one does. Tokens are compared in constant time (``hmac.compare_digest``).

Refusals carry a WebSocket close code and a reason (counted by the relay):
4401 ``missing`` / ``malformed`` / ``bad-signature`` / ``expired``; 4403 ``wrong-role`` (a
viewer token used to send). A sender token may also view.

The secret comes from ``SHIWA_SECRET`` (any string, at least 16 characters) or from the file
``secret`` in the user's config folder (``$XDG_CONFIG_HOME/shiwa``, else ``~/.config/shiwa``),
generated once (32 random bytes) and kept with mode 0600.
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import os
import re
import secrets
import time
from dataclasses import dataclass
from pathlib import Path

from ..errors import ShiwaError

__all__ = [
    "ROLES", "TokenError", "Refusal", "load_secret", "secret_path", "make_token", "verify_token",
    "new_room_id", "check_room_id", "parse_ttl", "create_room",
]

ROLES = {"sender": "s", "viewer": "v"}
ROOM_ID = re.compile(r"^[A-Za-z0-9_-]{8,64}$")
_TOKEN = re.compile(r"^v1\.([sv])\.(\d{1,12})\.([A-Za-z0-9_-]{43})$")
MAX_TTL_S = 366 * 86400


class TokenError(ShiwaError):
    """A room id, token, secret or time-to-live given to shiwa is malformed."""


@dataclass(frozen=True)
class Refusal(Exception):
    """Why a connection was refused: ``code`` (4401/4403) and ``reason`` (counted)."""

    code: int
    reason: str

    def __str__(self) -> str:
        return f"{self.code} {self.reason}"


def secret_path() -> Path:
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "shiwa" / "secret"


def load_secret() -> bytes:
    """The server's secret: ``SHIWA_SECRET``, else the config file (made once, mode 0600)."""
    env = os.environ.get("SHIWA_SECRET")
    if env is not None:
        if len(env) < 16:
            raise TokenError(f"SHIWA_SECRET: expected at least 16 characters, got {len(env)}")
        return env.encode("utf-8")
    path = secret_path()
    if path.is_file():
        data = path.read_bytes().strip()
        if len(data) < 32:
            raise TokenError(f"{path}: expected a secret of at least 32 characters, got {len(data)} (delete the file to make a new one)")
        return data
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    data = secrets.token_hex(32).encode()
    tmp = path.with_name(f".secret.tmp-{os.getpid()}")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data + b"\n")
        try:
            os.link(tmp, path)  # never replaces a secret another process made meanwhile
        except FileExistsError:
            return load_secret()
    finally:
        tmp.unlink(missing_ok=True)
    return data


def check_room_id(room) -> str:
    if not isinstance(room, str) or not ROOM_ID.match(room):
        raise TokenError(f"room: expected 8-64 characters of [A-Za-z0-9_-], got {room!r}")
    return room


def new_room_id() -> str:
    """An unguessable room id (128 random bits, URL-safe)."""
    return secrets.token_urlsafe(16)


def _mac(secret: bytes, room: str, role: str, expiry: int) -> str:
    msg = f"shiwa-live/v1|{room}|{role}|{expiry}".encode()
    return base64.urlsafe_b64encode(hmac.new(secret, msg, hashlib.sha256).digest()).rstrip(b"=").decode()


def make_token(secret: bytes, room: str, role: str, *, expires: int) -> str:
    """A token for ``role`` ("sender" or "viewer") in ``room`` until ``expires`` (Unix s)."""
    check_room_id(room)
    if role not in ROLES:
        raise TokenError(f"role: expected one of {sorted(ROLES)}, got {role!r}")
    if isinstance(expires, bool) or not isinstance(expires, int) or not 0 < expires < 10**12:
        raise TokenError(f"expires: expected Unix seconds, got {expires!r}")
    r = ROLES[role]
    return f"v1.{r}.{expires}.{_mac(secret, room, r, expires)}"


def verify_token(secret: bytes, room: str, token, *, role: str, now: float | None = None) -> str:
    """Check ``token`` for ``role`` in ``room``; return the token's own role, or raise a
    ``Refusal``. A sender token may view; a viewer token may not send."""
    if not token:
        raise Refusal(4401, "missing")
    m = _TOKEN.match(token) if isinstance(token, str) else None
    if m is None or not ROOM_ID.match(room or ""):
        raise Refusal(4401, "malformed")
    r, expiry, mac = m.group(1), int(m.group(2)), m.group(3)
    if not hmac.compare_digest(mac, _mac(secret, room, r, expiry)):
        raise Refusal(4401, "bad-signature")
    if expiry <= (time.time() if now is None else now):
        raise Refusal(4401, "expired")
    own = "sender" if r == "s" else "viewer"
    if role == "sender" and own != "sender":
        raise Refusal(4403, "wrong-role")
    return own


_TTL = re.compile(r"^\s*(\d+(?:\.\d+)?)\s*([smhdw]?)\s*$")
_UNITS = {"": 1, "s": 1, "m": 60, "h": 3600, "d": 86400, "w": 7 * 86400}


def parse_ttl(text) -> int:
    """``"90s"``, ``"30m"``, ``"12h"``, ``"1d"``, ``"2w"`` or plain seconds -> seconds."""
    m = _TTL.match(str(text))
    if m is None:
        raise TokenError(f"ttl: expected a duration such as 90s, 30m, 12h, 1d or 2w, got {text!r}")
    s = int(float(m.group(1)) * _UNITS[m.group(2)])
    if not 0 < s <= MAX_TTL_S:
        raise TokenError(f"ttl: expected between 1 s and 366 days, got {text!r}")
    return s


def create_room(secret: bytes, *, ttl_s: int, base_url: str = "http://127.0.0.1:8765", room: str | None = None,
                now: float | None = None) -> dict:
    """A new room with its tokens and URLs: ``{"room", "sender_token", "viewer_token",
    "sender_url", "viewer_url", "expires"}``."""
    room = new_room_id() if room is None else check_room_id(room)
    expires = int((time.time() if now is None else now) + ttl_s)
    base = base_url.rstrip("/")
    ws = "wss" + base[5:] if base.startswith("https") else "ws" + base[4:] if base.startswith("http") else base
    st, vt = make_token(secret, room, "sender", expires=expires), make_token(secret, room, "viewer", expires=expires)
    return {
        "room": room,
        "sender_token": st,
        "viewer_token": vt,
        "sender_url": f"{ws}/live/{room}",
        "viewer_url": f"{base}/?room={room}&token={vt}",
        "expires": expires,
    }
