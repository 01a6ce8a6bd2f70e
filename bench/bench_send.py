""""Send my face" in the browser: frames per second tracked and read under headless chromium's
software WebGL (SwiftShader), its fake camera playing a video of the built-in head rendered by
shiwa (``web/test/browser/face_video.py``, 640 x 480 at 10 frames/s).

Two runs in the same browser: the face redrawn after every reading (the page as a user sees
it), and the baseline ``?face=0`` (tracked, read and sent, the local face not redrawn): their
ratio is what drawing the face costs the tracking on a computer without a GPU. Also the landmark
step's and the solve's own times, measured in the page.

    python bench/bench_send.py [--quick]
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_viewer import CHROMIUM, REPO, WEB, _missing, _start_server  # noqa: E402


def main(quick: bool = False) -> dict:
    reason = _missing()
    if reason is None and not (REPO / "src" / "shiwa" / "serve" / "static" / "track" / "face_landmarks_detector.tflite").is_file():
        reason = "the face models are not in the build (install the track extra, run `make web`)"
    if reason is not None:
        print(f"send benchmark skipped: {reason}")
        return {"skipped": reason}
    seconds = 5 if quick else 15
    with tempfile.TemporaryDirectory() as tmp:
        video = Path(tmp) / "face.y4m"
        subprocess.run([sys.executable, str(WEB / "test" / "browser" / "face_video.py"), str(video), "--fps", "10"],
                       check=True, capture_output=True)
        proc, url = _start_server()
        try:
            out = subprocess.run(["node", str(REPO / "bench" / "bench_send.mjs"), url, str(seconds), str(WEB), CHROMIUM, str(video)],
                                 cwd=WEB, capture_output=True, text=True, timeout=900 + 2 * seconds)
        finally:
            proc.terminate()
            proc.wait(timeout=10)
    if out.returncode != 0:
        raise RuntimeError(f"the browser measurement failed:\n{out.stderr[-2000:]}")
    r = json.loads(out.stdout.strip().splitlines()[-1])
    s, b = r["shown"], r["bare"]
    r["shown_over_bare"] = s["tracked_fps"] / b["tracked_fps"] if b["tracked_fps"] > 0 else float("nan")
    print(
        f"send my face (SwiftShader, camera 640x480 at 10 frames/s):\n"
        f"  face redrawn: {s['tracked_fps']:.1f} frames/s tracked and read, face drawn {s['drawn_fps']:.1f} frames/s, "
        f"landmarks {s['landmarks_ms']:.1f} ms, solve {s['solve_ms']:.2f} ms, face found in {100 * s['found_share']:.0f} %\n"
        f"  baseline ?face=0: {b['tracked_fps']:.1f} frames/s, landmarks {b['landmarks_ms']:.1f} ms, solve {b['solve_ms']:.2f} ms\n"
        f"  redrawn / baseline: {r['shown_over_bare']:.2f}",
        flush=True,
    )
    return r


if __name__ == "__main__":
    print(json.dumps(main(quick="--quick" in sys.argv), indent=2))
