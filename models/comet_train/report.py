"""Prints the training curve of a checkpoint folder (log.jsonl) as a Markdown table."""

import argparse
import json
from pathlib import Path


def table(records: list[dict], every: int = 1) -> str:
    head = (
        "| epoch | minutes | p_ar | val rec (std. δ MSE) | val KL | val pos (cm) | free-run rec | free-run pos (cm) "
        "| one-step foot skate (%) |"
    )
    lines = [head, "|---|---|---|---|---|---|---|---|---|"]
    picked = records[::every]
    if records and picked[-1] is not records[-1]:
        picked.append(records[-1])
    for r in picked:
        # Logs written before the one-step foot skate existed have no such column.
        skate = f"{100.0 * r['val_one_step_foot_skate']:.1f}" if "val_one_step_foot_skate" in r else "–"
        lines.append(
            f"| {r['epoch']:.2f} | {r['minutes']:.1f} | {r['p_ar']:.2f} | {r['val_rec']:.4f} | {r['val_kl']:.2f} | "
            f"{r['val_pos_cm']:.2f} | {r['val_ar_rec']:.4f} | {r['val_ar_pos_cm']:.2f} | {skate} |"
        )
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description="Markdown table of the validation curve.")
    p.add_argument("folder")
    p.add_argument("--every", type=int, default=1)
    a = p.parse_args(argv)
    records = [json.loads(line) for line in (Path(a.folder) / "log.jsonl").read_text().splitlines() if line]
    print(table(records, a.every))


if __name__ == "__main__":
    main()
