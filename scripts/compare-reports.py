"""Markdown tables of two `comet eval` reports of one protocol side by side, each cell "before → after" (means).

    python3 scripts/compare-reports.py BEFORE.json AFTER.json [--tables sr,fs]

For "what moved" between two models, or two settings of one: the reports' own tables, matched by id, row label and
column. A cell only one of them has is shown as "–".
"""

import argparse
import json
import sys


def fmt(cell) -> str:
    if not cell or cell.get("mean") is None:
        return "–"
    return f"{cell['mean']:.1f}"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("before")
    p.add_argument("after")
    p.add_argument("--tables", help="comma-separated table ids (default: every table of AFTER)")
    a = p.parse_args()
    before, after = (json.load(open(path)) for path in (a.before, a.after))
    if before.get("protocol") != after.get("protocol"):
        print(f"the reports are of different protocols: {before.get('protocol')} and {after.get('protocol')}", file=sys.stderr)
        return 2
    wanted = a.tables.split(",") if a.tables else [t["id"] for t in after.get("tables", [])]
    old_tables = {t["id"]: t for t in before.get("tables", [])}
    for table in after.get("tables", []):
        if table["id"] not in wanted:
            continue
        old = old_tables.get(table["id"], {"columns": [], "rows": []})
        old_rows = {r["label"]: dict(zip(old["columns"], r["cells"])) for r in old["rows"]}
        cases = f" ({before.get('cases_run', '?')} → {after.get('cases_run', '?')} cases)"
        print(f"**{table.get('title', table['id'])}**{cases}\n")
        print("| | " + " | ".join(table["columns"]) + " |")
        print("|---|" + "---|" * len(table["columns"]))
        for row in table["rows"]:
            was = old_rows.get(row["label"], {})
            cells = [f"{fmt(was.get(c))} → {fmt(cell)}" for c, cell in zip(table["columns"], row["cells"])]
            print(f"| {row['label']} | " + " | ".join(cells) + " |")
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
