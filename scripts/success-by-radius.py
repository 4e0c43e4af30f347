"""Success rates of `comet eval` reports (single- or multi-joint) counted within other radii than the protocols'
10 cm, from each case's closest approach: whether a model's misses are near ones.

    python3 scripts/success-by-radius.py REPORT.json... [--radii 0.1,0.15,0.2]

One Markdown table per report: rows by the number of controlled joints, the mean SR (%) over every (case, joint)
pair at each radius. At 0.1 m it is the report's own Mean column.
"""

import argparse
import json
import sys
from collections import defaultdict


def success_by_radius(report: dict, radii: list[float]) -> dict[int, list[float]]:
    """{joint count: [SR % at each radius]} over every reach of every case."""
    hits = defaultdict(lambda: [0] * len(radii))
    counts = defaultdict(int)
    for case in report.get("cases", []):
        k = len(case["spec"].get("joints", [])) or 1
        for reach in case.get("reaches", []):
            d = reach.get("min_distance_m")
            counts[k] += 1
            if d is None:
                continue
            for i, r in enumerate(radii):
                hits[k][i] += d <= r
    return {k: [100.0 * h / counts[k] for h in hits[k]] for k in sorted(counts)}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("reports", nargs="+")
    p.add_argument("--radii", default="0.1,0.15,0.2", help="comma-separated radii, m")
    a = p.parse_args()
    try:
        radii = [float(r) for r in a.radii.split(",")]
    except ValueError:
        print(f"--radii: not a list of numbers: {a.radii}", file=sys.stderr)
        return 2
    for path in a.reports:
        try:
            report = json.load(open(path))
        except (OSError, json.JSONDecodeError) as e:
            print(f"{path}: {e}", file=sys.stderr)
            return 2
        table = success_by_radius(report, radii)
        if not table:
            print(f"{path}: no cases with reaches (a single- or multi-joint report?)", file=sys.stderr)
            return 2
        g, onset = report.get("guidance", {}), report.get("onset", {}).get("guidance", {})
        print(
            f"**{path}** ({report.get('protocol')}, guidance {g.get('trajectory')} / {g.get('pose')}, onset guidance "
            f"{onset.get('trajectory', 0)} / {onset.get('pose', 0)})\n"
        )
        print("| joints | " + " | ".join(f"SR within {100 * r:g} cm (%)" for r in radii) + " |")
        print("|---|" + "---|" * len(radii))
        for k, row in table.items():
            print(f"| {k} | " + " | ".join(f"{v:.1f}" for v in row) + " |")
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
