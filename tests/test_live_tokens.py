"""Room tokens: each refusal, a valid pair accepted, the secret's file."""

from __future__ import annotations

import os
import stat

import pytest

from shiwa.live import tokens as T

SECRET = b"s" * 32
ROOM = "room-abcdefgh"


def _pair(expires=2_000_000_000):
    return T.make_token(SECRET, ROOM, "sender", expires=expires), T.make_token(SECRET, ROOM, "viewer", expires=expires)


def test_a_valid_pair_is_accepted():
    s, v = _pair()
    assert T.verify_token(SECRET, ROOM, s, role="sender", now=1e9) == "sender"
    assert T.verify_token(SECRET, ROOM, v, role="viewer", now=1e9) == "viewer"
    assert T.verify_token(SECRET, ROOM, s, role="viewer", now=1e9) == "sender"  # a sender may watch


def _refusal(token, *, role="viewer", room=ROOM, secret=SECRET, now=1e9):
    with pytest.raises(T.Refusal) as e:
        T.verify_token(secret, room, token, role=role, now=now)
    return e.value.code, e.value.reason


def test_each_refusal():
    s, v = _pair()
    assert _refusal(None) == (4401, "missing")
    assert _refusal("") == (4401, "missing")
    assert _refusal("not-a-token") == (4401, "malformed")
    assert _refusal(v, room="bad room!") == (4401, "malformed")
    tampered = v[:-1] + ("A" if v[-1] != "A" else "B")
    assert _refusal(tampered) == (4401, "bad-signature")
    assert _refusal(v.replace("v1.v.", "v1.s.")) == (4401, "bad-signature")  # a role changed by hand
    assert _refusal(v, room="other-room-123") == (4401, "bad-signature")
    assert _refusal(v, secret=b"t" * 32) == (4401, "bad-signature")
    assert _refusal(v, now=2_000_000_000) == (4401, "expired")
    assert _refusal(v, role="sender") == (4403, "wrong-role")


def test_create_room_and_ttl():
    r = T.create_room(SECRET, ttl_s=T.parse_ttl("1d"), base_url="https://example.org/", now=1000)
    assert r["expires"] == 1000 + 86400 and len(r["room"]) >= 22
    assert r["sender_url"] == f"wss://example.org/live/{r['room']}"
    assert r["viewer_url"] == f"https://example.org/?room={r['room']}&token={r['viewer_token']}"
    assert T.verify_token(SECRET, r["room"], r["sender_token"], role="sender", now=1001) == "sender"
    assert T.create_room(SECRET, ttl_s=60)["room"] != T.create_room(SECRET, ttl_s=60)["room"]
    assert [T.parse_ttl(x) for x in ("90s", "30m", "12h", "2w", "45")] == [90, 1800, 43200, 1209600, 45]
    for bad in ("5y", "0", "-1d", "400d", "abc"):
        with pytest.raises(T.TokenError, match="ttl"):
            T.parse_ttl(bad)
    with pytest.raises(T.TokenError, match="role"):
        T.make_token(SECRET, ROOM, "admin", expires=10)
    with pytest.raises(T.TokenError, match="room: expected 8-64"):
        T.make_token(SECRET, "short", "viewer", expires=10)


def test_secret_from_environment_or_a_private_file(tmp_path, monkeypatch):
    monkeypatch.setenv("SHIWA_SECRET", "x" * 20)
    assert T.load_secret() == b"x" * 20
    monkeypatch.setenv("SHIWA_SECRET", "short")
    with pytest.raises(T.TokenError, match="at least 16 characters"):
        T.load_secret()
    monkeypatch.delenv("SHIWA_SECRET")
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path))
    first = T.load_secret()
    path = tmp_path / "shiwa" / "secret"
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    assert T.load_secret() == first and len(first) >= 32
    path.write_text("tiny")
    with pytest.raises(T.TokenError, match="at least 32 characters"):
        T.load_secret()
