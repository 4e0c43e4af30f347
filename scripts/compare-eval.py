#!/usr/bin/env python3
"""Markdown comparison of two sets of `comet eval` reports (JSON): the first table of each protocol, every
cell as "A → B" (means). Usage: compare-eval.py A_DIR B_DIR [PROTOCOL ...]; A_DIR/B_DIR hold PROTOCOL.json."""

import json
import sys
from pathlib import Path

PROTOCOLS = ["single-joint", "multi-joint", "sequential", "inbetween"]


def first_table(path: Path):
    report = json.loads(path.read_text())
    return report["tables"][0], report


def mean(cell) -> str:
    """A cell's mean, or a dash where it has none (e.g. the time to reach a goal no case reached)."""
    m = cell.get("mean")
    return "–" if m is None else f"{m:.1f}"


def main(argv):
    if len(argv) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    a_dir, b_dir = Path(argv[0]), Path(argv[1])
    for protocol in argv[2:] or PROTOCOLS:
        a_path, b_path = a_dir / f"{protocol}.json", b_dir / f"{protocol}.json"
        if not (a_path.exists() and b_path.exists()):
            print(f"<!-- {protocol}: a report is missing -->\n")
            continue
        (a, ra), (b, rb) = first_table(a_path), first_table(b_path)
        if a["columns"] != b["columns"]:
            print(f"<!-- {protocol}: the tables' columns differ -->\n")
            continue
        n_a, n_b = ra["cases_run"], rb["cases_run"]
        counts = f"{n_a} cases each" if n_a == n_b else f"{n_a} → {n_b} cases"
        print(f"**{a['title']}** ({counts})\n")
        print("| | " + " | ".join(a["columns"]) + " |")
        print("|---|" + "---|" * len(a["columns"]))
        b_rows = {row["label"]: row for row in b["rows"]}
        for row in a["rows"]:
            other = b_rows.get(row["label"])
            if other is None:
                continue
            cells = [f"{mean(x)} → {mean(y)}" for x, y in zip(row["cells"], other["cells"])]
            print(f"| {row['label']} | " + " | ".join(cells) + " |")
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
