"""The web viewer's speed, measured in the browser: the per-frame CPU update (timeline sample,
controls -> actuators, morph influences, wrinkle time weights, bone rotations; not the
rasterisation) for the built-in head, target <= 1 ms, and the frame rate under headless
chromium's software WebGL (SwiftShader).

Starts ``shiwa serve`` on a free port and drives Debian's chromium with ``playwright-core``
from ``web/node_modules`` (``make web`` installs it). The baseline is the same frame evaluated
on the CPU in the same page (``RigEvaluator``, the TypeScript reference of the rig's math over
every vertex): the ratio says what the GPU path saves the CPU per frame.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
WEB = REPO / "web"
CHROMIUM = os.environ.get("SHIWA_CHROMIUM", "/usr/bin/chromium")
TARGET_MS = 1.0


def _missing() -> str | None:
    if shutil.which("node") is None:
        return "node is not installed"
    if not Path(CHROMIUM).exists():
        return f"no chromium at {CHROMIUM}"
    if not (WEB / "node_modules" / "playwright-core").is_dir():
        return "web/node_modules is missing (run `make web`)"
    if not (REPO / "src" / "shiwa" / "serve" / "static" / "index.html").is_file():
        return "the viewer is not built (run `make web`)"
    return None


def _start_server() -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "shiwa.cli", "serve", "--port", "0"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
    )
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        if "serving the viewer at " in line:
            return proc, line.split("serving the viewer at ")[1].split()[0]
    proc.terminate()
    raise RuntimeError("shiwa serve did not start")


def main(quick: bool = False) -> dict:
    reason = _missing()
    if reason is not None:
        print(f"viewer benchmark skipped: {reason}")
        return {"skipped": reason}
    seconds = 3 if quick else 10
    proc, url = _start_server()
    try:
        out = subprocess.run(
            ["node", str(REPO / "bench" / "bench_viewer.mjs"), url, str(seconds), str(WEB), CHROMIUM],
            cwd=WEB, capture_output=True, text=True, timeout=300 + seconds,
        )
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    if out.returncode != 0:
        raise RuntimeError(f"the browser measurement failed:\n{out.stderr[-2000:]}")
    r = json.loads(out.stdout.strip().splitlines()[-1])
    r["target_update_ms"] = TARGET_MS
    r["update_within_target"] = bool(r["update_ms_frame_mean"] <= TARGET_MS and r["update_ms_batch_mean"] <= TARGET_MS)
    r["cpu_evaluate_over_update"] = r["cpu_evaluate_ms"] / r["update_ms_batch_mean"] if r["update_ms_batch_mean"] > 0 else float("inf")
    print(
        f"viewer: {r['vertexCount']} vertices, {r['triangles']:.0f} triangles, {r['targets']} morph targets, "
        f"{r['regions']} wrinkle regions (GPU path: {r['shader']})\n"
        f"  per-frame update: {r['update_ms_batch_mean'] * 1000:.1f} us (mean of 3000 back-to-back), "
        f"live loop mean {r['update_ms_frame_mean']:.3f} ms, median {r['update_ms_frame_median']:.3f} ms, "
        f"p95 {r['update_ms_frame_p95']:.3f} ms (clock resolution ~0.1 ms); target <= {TARGET_MS} ms: "
        f"{'met' if r['update_within_target'] else 'MISSED'}\n"
        f"  same frame on the CPU (RigEvaluator, every vertex): {r['cpu_evaluate_ms']:.2f} ms = "
        f"{r['cpu_evaluate_over_update']:.0f} x the update\n"
        f"  frames/s under SwiftShader (800x600): {r['fps']:.1f} over {r['seconds']:.1f} s",
        flush=True,
    )
    return r


if __name__ == "__main__":
    print(json.dumps(main(quick="--quick" in sys.argv), indent=2))
