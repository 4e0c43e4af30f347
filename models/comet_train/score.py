"""Scores checkpoints of any recipe on one validation protocol, so that runs trained differently compare.

The trainer validates each run with its own settings (its rollout length, its share of z from the prior), so two
recipes' logs do not measure the same thing. This scores every given checkpoint or snapshot on the same fixed
subset of the held-out split with the same settings: `--steps` teacher-forced and free-running steps, the
teacher-forced pass with z from the prior on `--prior-z-frac` of the rows (1: the decoder as the runtime uses it).

    python -m comet_train.score --data DATA [--steps 10] [--prior-z-frac 1] [--precision bf16] CKPT_OR_RUN...

A run folder stands for its snapshots (`train --keep-snapshots`). Prints one JSON line per checkpoint: its path,
its training minute and the trainer's validation record (`train.validate`). `--precision bf16` runs the networks
under the trainer's bf16 autocast, to measure what that arithmetic alone changes in a model's scores.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch


def checkpoints(paths: list[Path]) -> list[Path]:
    """The files to score: each file as given, each folder's snapshots by training minute."""
    found = []
    for p in paths:
        if p.is_dir():
            snaps = sorted((p / "snapshots").glob("*.pt"), key=lambda s: float(s.stem))
            if not snaps:
                raise SystemExit(f"{p}: no snapshots (train with --keep-snapshots)")
            found.extend(snaps)
        elif p.is_file():
            found.append(p)
        else:
            raise SystemExit(f"{p}: no such checkpoint or run folder")
    return found


def minutes_to(records: list[dict], target: float) -> float | None:
    """Training minutes at which `records` (validation records with `minutes`, oldest first) first reach a
    validation δ MSE of `target`, linear between records; None where they never do."""
    prev = None
    for r in records:
        if r["val_rec"] <= target:
            if prev is None:
                return r["minutes"]
            f = (prev["val_rec"] - target) / (prev["val_rec"] - r["val_rec"])
            return prev["minutes"] + f * (r["minutes"] - prev["minutes"])
        prev = r
    return None


def equal_loss(runs: dict[str, list[dict]]) -> tuple[list[str], dict]:
    """Two runs' records by name: how long each took to reach the other's final δ MSE, as report lines and as
    `minutes_{me}_to_{other}_final` (None where it never did)."""
    (a, ra), (b, rb) = runs.items()
    lines, result = [], {}
    for me, other, mine, theirs in ((a, b, ra, rb), (b, a, rb, ra)):
        target, t_other = theirs[-1]["val_rec"], theirs[-1]["minutes"]
        t = minutes_to(mine, target)
        result[f"minutes_{me}_to_{other}_final"] = t
        if t is None:
            lines.append(f"{me} did not reach {other}'s final {target:.4f} in {mine[-1]['minutes']:.1f} minutes")
        else:
            lines.append(f"{other}'s final δ MSE {target:.4f}: {t_other:.1f} minutes there, {t:.1f} with {me} "
                         f"({t_other / t:.2f}x at equal validation loss)")  # fmt: skip
    return lines, result


def main(argv=None):
    from . import train
    from .data import Dataset
    from .distributed import autocast_networks
    from .model import Comet

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", required=True, help="the prepared dataset (its held-out split is scored)")
    p.add_argument("--steps", type=int, default=10, help="steps of each validation rollout")
    p.add_argument("--prior-z-frac", type=float, default=1.0, help="share of teacher-forced rows with z ~ N(0, I)")
    p.add_argument("--val-samples", type=int, default=1024, help="validation windows")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--precision", choices=("fp32", "bf16"), default="fp32", help="the networks' arithmetic")
    p.add_argument("paths", nargs="+", type=Path, help="checkpoints, snapshots or run folders")
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    flags = ["--data", a.data, "--out", "-", "--steps", str(a.steps), "--prior-z-frac", str(a.prior_z_frac),
             "--val-samples", str(a.val_samples)]  # fmt: skip
    args = train.parse_args(flags)
    ds = Dataset(a.data)
    val = train.validation_subset(ds, args, torch.device("cpu"))
    folder_stats = dict(ds.stats_dict)
    for path in checkpoints(a.paths):
        ck = torch.load(path, map_location="cpu", weights_only=False)
        # Weights standardise as they were trained (a snapshot carries no stats: it was trained on this folder).
        ds.use_stats(ck.get("stats", folder_stats))
        model = Comet(ck["cfg"])
        model.load_state_dict(ck["model"])
        if a.precision == "bf16":
            autocast_networks(model, torch.device("cpu"))
        gen = torch.Generator().manual_seed(args.seed)
        record = train.validate(model, ds, val, args, gen)
        if a.prior_z_frac >= 1.0:
            del record["val_kl"]  # no row draws from the posterior: the KL term is its free-bits floor
        head = {"path": str(path), "minutes": ck["state"]["seconds"] / 60, "precision": a.precision}
        print(json.dumps({**head, **record}), flush=True)


if __name__ == "__main__":
    main()
