"""The live link's commands: ``shiwa room create``, ``shiwa send``, ``shiwa relay-vmc``."""

from __future__ import annotations

import asyncio
import json
import sys

from ..errors import ShiwaError

__all__ = ["add_live_commands", "run_live_command"]

DEFAULT_URL = "http://127.0.0.1:8765"


def add_live_commands(sub) -> None:
    p = sub.add_parser("room", help="live rooms: `shiwa room create` prints a room id and its tokens")
    rs = p.add_subparsers(dest="room_command", required=True)
    c = rs.add_parser("create", help="a new room with a sender token and a viewer token")
    c.add_argument("--ttl", default="1d", help="how long the tokens are valid: 90s, 30m, 12h, 1d, 2w (default 1d)")
    c.add_argument("--url", default=DEFAULT_URL, help=f"the server's base URL, for the printed URLs (default {DEFAULT_URL})")
    c.add_argument("--json", action="store_true", help="print {room, sender_token, viewer_token, sender_url, viewer_url} as JSON")

    p = sub.add_parser("send", help="send a stream into a live room: a capture/timeline file, Live Link Face, VMC, or a face tracked in a video or camera")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("source", nargs="?", help="a capture (.csv, .json) or a shiwa timeline (.json) to replay")
    g.add_argument("--live-link", action="store_true", help="receive Live Link Face (UDP) and forward it")
    g.add_argument("--vmc", action="store_true", help="receive VMC (OSC over UDP) and forward it")
    g.add_argument("--video", metavar="FILE", help="track the face in a video (played at its own rate) and send it")
    g.add_argument("--camera", nargs="?", const="/dev/video0", metavar="DEVICE",
                   help="track the face a camera sees and send it (default /dev/video0)")
    p.add_argument("--url", required=True, help="the room's WebSocket URL, ws://HOST:PORT/live/ROOM")
    p.add_argument("--token", required=True, help="the room's sender token")
    p.add_argument("--port", type=int, help="UDP port to listen on (Live Link Face 11111, VMC 39539)")
    p.add_argument("--bind", default="0.0.0.0", help="UDP address to listen on (default all)")
    p.add_argument("--loop", action="store_true", help="replay the file again and again")
    p.add_argument("--fps", type=float, default=60.0, help="sampling rate of a timeline (default 60)")
    p.add_argument("--speed", type=float, default=1.0, help="replay speed factor (default 1)")
    p.add_argument("--calibrate", type=float, default=1.0, metavar="SECONDS",
                   help="--video/--camera: seconds of a resting face that set the neutral, before sending (default 1; 0: none)")
    p.add_argument("--no-filter", action="store_true", help="--video/--camera: send the solver's values unfiltered")
    from ..track.cli import add_fov_argument, add_turns_argument

    add_turns_argument(p)
    add_fov_argument(p)

    p = sub.add_parser("relay-vmc", help="drive a VMC-speaking avatar app from a live room")
    p.add_argument("room", help="the room id")
    p.add_argument("--to", required=True, help="the app's VMC address, HOST:PORT")
    p.add_argument("--url", default="ws://127.0.0.1:8765", help="the relay (default ws://127.0.0.1:8765)")
    p.add_argument("--token", required=True, help="the room's viewer token")


def run_live_command(args) -> int:
    if args.command == "room":
        return _room(args)
    try:
        if args.command == "send":
            return asyncio.run(_send(args))
        return asyncio.run(_relay_vmc(args))
    except KeyboardInterrupt:
        return 0


def _room(args) -> int:
    from .tokens import create_room, load_secret, parse_ttl

    room = create_room(load_secret(), ttl_s=parse_ttl(args.ttl), base_url=args.url)
    if args.json:
        print(json.dumps({k: room[k] for k in ("room", "sender_token", "viewer_token", "sender_url", "viewer_url")}))
    else:
        print(f"room          {room['room']}")
        print(f"sender token  {room['sender_token']}")
        print(f"viewer token  {room['viewer_token']}")
        print(f"send with     shiwa send FILE --url {room['sender_url']} --token {room['sender_token']}")
        print(f"watch at      {room['viewer_url']}")
    return 0


def _check_port(port, default: int) -> int:
    port = default if port is None else port
    if not 0 <= port <= 65535:
        raise ShiwaError(f"--port: expected a UDP port in [0, 65535], got {port}")
    return port


async def _send(args) -> int:
    from .client import LiveSender

    if args.source is not None:
        from .replay import load_replay, replay

        perf = load_replay(args.source, fps=args.fps)
        sender = LiveSender(args.url, args.token, perf.names, head=perf.head is not None)
        await sender.start()
        print(f"shiwa send: {perf.label}: {len(perf.times)} frames, {len(perf.names)} names, {perf.duration:.2f} s"
              f"{' (looping)' if args.loop else ''} -> {_shown(args.url)}", file=sys.stderr, flush=True)
        try:
            n = await replay(perf, sender, loop=args.loop, speed=args.speed)
        finally:
            await sender.close()
        print(f"shiwa send: sent {sender.sent} of {n} frames ({sender.dropped} dropped while disconnected)", file=sys.stderr)
        return _delivered(sender, args.url)
    if args.video is not None or args.camera is not None:
        return await _send_tracked(args)
    loop = asyncio.get_running_loop()
    if args.live_link:
        from .livelink import FORWARDED_NAMES, LiveLinkForwarder

        sender = LiveSender(args.url, args.token, FORWARDED_NAMES, head=True, gaze=True)
        factory, port, what = (lambda: LiveLinkForwarder(sender)), _check_port(args.port, 11111), "Live Link Face"
    else:
        from ..runtime.controls import ARKIT_BLENDSHAPES
        from .vmc import VmcForwarder

        sender = LiveSender(args.url, args.token, ARKIT_BLENDSHAPES)
        factory, port, what = (lambda: VmcForwarder(sender)), _check_port(args.port, 39539), "VMC"
    await sender.start()
    try:
        transport, proto = await loop.create_datagram_endpoint(factory, local_addr=(args.bind, port))
    except OSError as e:
        await sender.close()
        raise ShiwaError(f"expected to listen for {what} on UDP {args.bind}:{port}, but the system refused: {e.strerror or e}") from None
    print(f"shiwa send: listening for {what} on UDP {args.bind}:{transport.get_extra_info('sockname')[1]} -> {_shown(args.url)}", file=sys.stderr, flush=True)
    try:
        while True:
            for _ in range(20):  # a refusal ends the forwarding (LatestOnly keeps it): say why
                await asyncio.sleep(0.25)
                if sender.error is not None:
                    raise sender.error
            print(f"shiwa send: {proto.counts}", file=sys.stderr, flush=True)
    finally:
        transport.close()
        await sender.close()


def _delivered(sender, url: str) -> int:
    """0 once the stream reached the relay; a stream that never connected is an error, not a
    quiet success (the relay was down, or the URL names no relay)."""
    if sender.connects == 0:
        from .client import LiveError

        raise LiveError(f"expected the relay at {_shown(url)} to take the stream, but it never answered: nothing was sent")
    return 0


def _shown(url: str) -> str:
    """The URL as logs show it: without its query, so a token given in it stays out of them."""
    from urllib.parse import urlsplit

    return urlsplit(url)._replace(query="").geturl()


async def _send_tracked(args) -> int:
    from ..runtime.controls import ARKIT_BLENDSHAPES
    from ..track.cli import CAMERA_FOV_Y, check_fov, load_solver
    from ..track.session import check_seconds
    from ..track.tracker import FaceTracker
    from ..track.video import Camera, LatestFrames, VideoFile
    from .client import LiveSender, with_token

    with_token(args.url, args.token)  # a malformed URL fails before the camera opens
    calibrate = check_seconds(args.calibrate)
    turns = check_seconds(args.calibrate_turns, "--calibrate-turns")
    if turns > 0 and calibrate == 0:
        raise ShiwaError("--calibrate-turns: expected a neutral to measure the turns from (--calibrate > 0), got --calibrate 0")
    fov = args.fov if args.fov is not None or args.video is not None else CAMERA_FOV_Y
    if fov is not None:
        check_fov(fov)
    if args.video is not None:
        source = VideoFile(args.video)
        stream = source.frames(realtime=True)
    else:
        source = Camera(args.camera)
        stream = source.frames()
    with FaceTracker(video=True, iris=True) as tracker:
        solver = load_solver(fov)
        sender = LiveSender(args.url, args.token, ARKIT_BLENDSHAPES, head=True)
        await sender.start()
        print(f"shiwa send: tracking {source.label} ({source.size[0]}x{source.size[1]}, {source.fps:g} fps) -> {_shown(args.url)}",
              file=sys.stderr, flush=True)
        from ..track.send import send_tracked

        try:
            with LatestFrames(stream) as frames:
                counts = await send_tracked(frames, sender, tracker, solver, calibrate=calibrate, turns=turns,
                                            filtered=not args.no_filter, label=source.label)
        finally:
            await sender.close()
    print(f"shiwa send: sent {sender.sent} faces of {counts['read']} frames ({counts['skipped']} skipped while tracking, "
          f"{counts['face_lost']} without a face, {sender.dropped} dropped while disconnected)", file=sys.stderr)
    return _delivered(sender, args.url)


async def _relay_vmc(args) -> int:
    import socket

    from .client import watch
    from .tokens import check_room_id
    from .vmc import VmcRelay, parse_destination

    host, port = parse_destination(args.to)
    room = check_room_id(args.room)
    base = args.url.rstrip("/")
    url = base if "/live/" in base else f"{base}/live/{room}"
    relay = VmcRelay()
    sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_DGRAM)
    sock.setblocking(False)

    def on_message(data: bytes) -> None:
        dgram = relay.message(data)
        if dgram is not None:
            try:
                sock.sendto(dgram, (host, port))
            except OSError:
                relay.counts["send_errors"] = relay.counts.get("send_errors", 0) + 1

    print(f"shiwa relay-vmc: {url} -> VMC at {host}:{port}", file=sys.stderr, flush=True)
    try:
        await watch(url, args.token, on_message)
    finally:
        sock.close()
    return 0

