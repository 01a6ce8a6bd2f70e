"""Rewrite ``KNOWN`` in tests/test_quality.py from measurement.

``KNOWN`` lists, per head, the controls that still fold or crease the skin at weight 1 with
their (folds, creases). It is a strict expected-failure list, so after a rig change it is
measured again, never edited by hand::

    .venv/bin/python tests/measure_known.py          # rewrite the block, print what changed
    .venv/bin/python tests/measure_known.py --check  # only print; exit 1 if it would change

The rigs and reports are test_quality's own (``_rig``, ``_report``), so the list is exactly what
the test measures.
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import test_quality as tq  # noqa: E402

START = "KNOWN = {\n"
END = "}\n\nHEADS = "


def measured() -> dict[str, dict[str, tuple[int, int]]]:
    out = {}
    for head in tq.HEADS:
        rep = tq._report(head)
        out[head] = {r.control: (r.folds, r.creases) for r in sorted(rep.results, key=lambda r: r.control)
                     if r.folds or r.creases}
    return out


def block(known) -> str:
    lines = [START]
    for head, table in known.items():
        rows, row = [], " " * 7
        for c, (f, k) in table.items():
            item = f' "{c}": ({f}, {k}),'
            if len(row) + len(item) > 100:
                rows.append(row)
                row = " " * 7
            row += item
        rows.append(row)
        body = "\n".join(rows)
        lines.append(f'    "{head}": {{\n{body}\n    }},\n')
    return "".join(lines)


def main() -> int:
    path = HERE / "test_quality.py"
    text = path.read_text()
    i, j = text.index(START), text.index(END)
    known = measured()
    old = tq.KNOWN
    for head in known:
        before, after = old.get(head, {}), known[head]
        gone = sorted(set(before) - set(after))
        new = sorted(set(after) - set(before))
        moved = sorted(c for c in set(before) & set(after) if before[c] != after[c])
        print(f"{head}: {len(before)} -> {len(after)} failing controls; passing now: {gone}; "
              f"newly failing: {new}; changed: {[(c, before[c], after[c]) for c in moved]}")
    if "--check" in sys.argv:
        return int(known != old)
    path.write_text(text[:i] + block(known) + text[j:])
    return 0


if __name__ == "__main__":
    sys.exit(main())
