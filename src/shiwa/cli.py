"""The ``shiwa`` command. Each subcommand's work lives in the module named beside it; this
file only parses arguments (heavy imports happen inside the subcommand)."""

from __future__ import annotations

import argparse
import sys

from .errors import ShiwaError


def _rig_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--mesh", help="a head mesh (OBJ, PLY, GLB/glTF, STL); default: the built-in head")
    p.add_argument("--landmarks", help="landmarks JSON for --mesh (the format of docs/formats.md)")
    p.add_argument("--quality", choices=("high", "medium", "low"), default=None,
                   help="the built-in head's level of detail, or the vertex spacing a --mesh's wrinkle areas are "
                        "refined to: high (about 1 mm; the default, `serve`'s is medium), medium (2 mm), low")


def _view_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--view", choices=("front", "three-quarter", "side"), default="front")
    p.add_argument("--size", default="768x768", help="WIDTHxHEIGHT or one number (default 768x768)")
    p.add_argument("--paint", action="store_true",
                   help="paint brows, lip colour and upper lash lines where the head has none (as a face tracker "
                        "needs to find them: docs/track.md); off by default")


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="shiwa", description="Facial expressions with wrinkles, by time-varying homotopy.")
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("figures", help="write the paper's figures as PNGs")
    p.add_argument("--out", default="out/figures", help="output folder (default out/figures)")
    p.add_argument("--only", nargs="*", help="figure names, e.g. fig6 fig7 (default: all)")

    p = sub.add_parser("render", help="render one expression to a PNG")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--expression", help="an emotion preset: happiness, sadness, surprise, anger, fear, disgust")
    g.add_argument("--controls", help="NAME=VALUE,... (muscles, AUs, ARKit names, presets)")
    p.add_argument("--out", required=True, help="output PNG")
    _rig_args(p)
    _view_args(p)

    p = sub.add_parser("animate", help="render a timeline or captured performance to MP4 or GIF")
    p.add_argument("source", help="a shiwa timeline (.json) or a capture (Live Link Face CSV, ARKit CSV/JSON)")
    p.add_argument("--out", required=True, help="output .mp4 or .gif")
    p.add_argument("--fps", type=float, default=None,
                   help="frame rate of the video (default: the timeline's or capture's own, else 30)")
    p.add_argument("--max-frames", type=int, default=None,
                   help="refuse to render more frames than this (default 100000)")
    p.add_argument("--time-unit", choices=("s", "ms"), default="s",
                   help="unit of the times in a plain CSV/JSON capture (default s)")
    _rig_args(p)
    _view_args(p)

    from .track.landmarks_cli import HELP as LANDMARKS_HELP

    p = sub.add_parser("landmarks", help="find a head mesh's 18 landmarks by face tracking (no clicks)",
                       description=LANDMARKS_HELP)
    p.add_argument("mesh", help="a head mesh (OBJ, PLY, GLB/glTF, STL), any units and orientation")
    p.add_argument("--out", required=True, help="the landmarks JSON to write (docs/formats.md)")
    p.add_argument("--preview", metavar="PNG", help="also write a picture of the landmarks on the render, to check")
    p.add_argument("--size", type=int, default=512, help="pixels of the frontal renders (default 512)")
    p.add_argument("--compare", metavar="JSON",
                   help="landmarks to compare with (a hand-made file): prints each one's distance in mm at head scale")
    p.add_argument("--no-jitter", action="store_true",
                   help="track the straight-on render only (faster; by default four views a few degrees off too)")

    p = sub.add_parser("check", help="check a head: the parts read from its file, and the controls that fold or "
                                      "crease it at full weight (on the file's own vertices)")
    _rig_args(p)
    p.add_argument("--controls", default="all",
                   help="all (default), presets, arkit, facs, actuators, or NAME,NAME,... (muscles, AUs, ARKit names)")
    p.add_argument("--json", metavar="PATH", help="write the whole report as JSON (the file's vertex indices per control)")
    p.add_argument("--sheet", metavar="PNG", help="also draw the rest face and the six presets")
    p.add_argument("--where", metavar="PNG", help="also draw the four worst controls, the folds and creases in red")
    p.add_argument("--top", type=int, default=12, help="how many failing controls to print (default 12)")
    p.add_argument("--strict", action="store_true", help="exit 1 when any control folds or creases")

    p = sub.add_parser("export", help="export the rig (and an animation) as glTF .glb, or OBJ/PLY frames")
    p.add_argument("--out", required=True, help="output .glb, or a folder for --frames")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--timeline", help="a shiwa timeline JSON to bake")
    g.add_argument("--capture", help="a captured performance to bake")
    p.add_argument("--fps", type=float, default=None,
                   help="sampling rate of the baked animation (default: the timeline's or capture's own, else 30)")
    p.add_argument("--max-frames", type=int, default=None,
                   help="refuse to sample more frames than this (default 100000)")
    p.add_argument("--frames", choices=("obj", "ply"), help="write a frame sequence instead of a .glb")
    p.add_argument("--targets", choices=("rig", "arkit"), default="rig",
                   help="morph targets: the rig's muscles and wrinkle regions with a skin (default), "
                        "or the 52 ARKit blendshapes with joint motion baked in")
    p.add_argument("--compress", action="store_true", help="compress the .glb with EXT_meshopt_compression")
    p.add_argument("--no-viewer-data", action="store_true",
                   help="leave out the per-vertex wrinkle data only shiwa's viewer reads (live n_s)")
    p.add_argument("--lean", action="store_true",
                   help="positions and morph deltas as normalised shorts on a 10 um grid (KHR_mesh_quantization), "
                        "without the viewer's per-vertex wrinkle data: the smallest file for glTF players")
    p.add_argument("--no-wrinkle-maps", action="store_true",
                   help="leave out the wrinkle normal maps and masks (a rig with UVs has them by default)")
    p.add_argument("--map-size", type=int, default=None,
                   help="texels per side of the wrinkle maps and the albedo texture (a power of two, default 1024)")
    p.add_argument("--wrinkle-shading", choices=("both", "maps"), default=None,
                   help="'maps': the wrinkle targets carry no NORMAL deltas, for an engine whose material blends "
                        "the maps (default 'both')")
    p.add_argument("--maps-dir", metavar="DIR",
                   help="also write the wrinkle maps, masks and albedo as PNG files with wrinkle_maps.json")
    _rig_args(p)

    p = sub.add_parser("serve", help="serve the real-time web viewer")
    p.add_argument("--host", default="127.0.0.1", help="bind address (default loopback)")
    p.add_argument("--port", type=int, default=8765)
    p.add_argument("--allow-host", action="append", metavar="NAME",
                   help="a host name the server answers to besides loopback's and the bound address "
                        "(the name behind a reverse proxy); others get 421 (DNS-rebinding guard)")
    p.add_argument("--redis", metavar="URL", help="fan rooms out over Redis pub/sub (redis://HOST:PORT), for several relays")
    p.add_argument("--record", metavar="DIR", help="write each live stream as a capture file in DIR")
    p.add_argument("--no-rig", action="store_true", help="serve the live link and the viewer without preparing a rig")
    p.add_argument("--quiet", action="store_true", help="no access log")
    _rig_args(p)

    from .live.cli import add_live_commands
    from .track.cli import add_track_command

    add_track_command(sub, _rig_args)
    add_live_commands(sub)

    p = sub.add_parser("bench", help="run the benchmarks (speed as ratios to same-process baselines)")
    p.add_argument("which", nargs="*", help="homotopy, face, animation, viewer, arkit, live, glb, track, capture, send (default: all)")
    p.add_argument("--quick", action="store_true", help="smaller sizes, for a smoke run")
    p.add_argument("--json", metavar="PATH", help="also write the results as JSON to PATH")

    p = sub.add_parser("demo", help="the main job: the demo sequence as MP4, GIF and .glb, with the figures")
    p.add_argument("--out", default="out", help="output folder (default out)")

    p = sub.add_parser("testvectors", help="write the Python/TypeScript shared test vectors")
    p.add_argument("--out", required=True)
    return ap


def main(argv: list[str] | None = None) -> int:
    import warnings

    args = parser().parse_args(argv)
    with warnings.catch_warnings():
        warnings.showwarning = lambda message, category, filename, lineno, file=None, line=None: print(
            f"shiwa {args.command}: warning: {message}", file=sys.stderr if file is None else file)
        return _run(args)


def _run(args) -> int:
    try:
        if args.command == "figures":
            from .figures import cli_figures as run
        elif args.command == "render":
            from .render.cli import cli_render as run
        elif args.command == "animate":
            from .render.cli import cli_animate as run
        elif args.command == "landmarks":
            from .track.landmarks_cli import cli_landmarks as run
        elif args.command == "check":
            from .rig.check import cli_check as run
        elif args.command == "export":
            from .export.cli import cli_export as run
        elif args.command == "serve":
            from .serve.server import cli_serve as run
        elif args.command == "track":
            from .track.cli import cli_track as run
        elif args.command in ("room", "send", "relay-vmc"):
            from .live.cli import run_live_command as run
        elif args.command == "bench":
            from .benchmarks import cli_bench as run
        elif args.command == "demo":
            from .demo import cli_demo as run
        elif args.command == "testvectors":
            from .export.testvectors import cli_testvectors as run
        else:  # pragma: no cover - argparse rejects unknown commands
            raise AssertionError(args.command)
        return int(run(args) or 0)
    except ShiwaError as exc:
        print(f"shiwa {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except ImportError as exc:  # the face tracker's missing extra, named in the message
        from .track.tracker import TrackerUnavailable

        if not isinstance(exc, TrackerUnavailable):
            raise
        print(f"shiwa {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
