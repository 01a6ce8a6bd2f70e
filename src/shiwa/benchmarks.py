"""``shiwa bench``: runs the benchmarks in the repository's ``bench/`` folder.

Each ``bench/bench_<name>.py`` defines ``main(quick: bool = False) -> dict`` which prints its
figures and returns them (``arkit`` measures likeness, not speed). ``--json PATH`` also
writes the results as JSON. Speeds are reported as ratios to baselines measured in the same
process, never as absolute timings alone (these machines are noisy).
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

from .errors import ShiwaError

ORDER = ("homotopy", "face", "animation", "viewer", "arkit", "live", "glb", "track", "capture", "send")


def bench_dir() -> Path:
    """The ``bench/`` folder of the source checkout (the cwd's, else the package's repo)."""
    for base in (Path.cwd(), Path(__file__).resolve().parents[2]):
        if (base / "bench").is_dir():
            return base / "bench"
    raise ShiwaError("expected a 'bench/' folder (run `shiwa bench` from a source checkout), found none")


def run(names=None, *, quick: bool = False) -> dict:
    folder = bench_dir()
    available = [n for n in ORDER if (folder / f"bench_{n}.py").is_file()]
    names = list(names) if names else available
    unknown = [n for n in names if n not in available]
    if unknown:
        raise ShiwaError(f"expected benchmarks among {available}, got {unknown}")
    results = {}
    for name in names:
        spec = importlib.util.spec_from_file_location(f"bench_{name}", folder / f"bench_{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        print(f"== {name} ==", flush=True)
        results[name] = module.main(quick=quick)
    return results


def cli_bench(args) -> int:
    results = run(args.which, quick=args.quick)
    text = json.dumps(results, indent=2, default=float)
    print(text)
    if getattr(args, "json", None):
        from .atomic import write_atomic

        write_atomic(args.json, (text + "\n").encode())
    return 0
