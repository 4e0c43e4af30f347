"""Weight averaging of a run's snapshots (stochastic weight averaging, Izmailov et al. 2018).

The drift-pool losses move the decoder between failure modes from one 5-minute checkpoint to the next; the mean
of the weights over a stretch of the run is steadier than any one checkpoint (models/README.md, stage 10).

    python -m comet_train.average --run OUT --from-minutes A --to-minutes B --out CKPT

averages every `OUT/snapshots/*.pt` (written by `train --keep-snapshots`) whose training minute lies in [A, B].
With `--data DATA` the averaged weights are also scored on the trainer's validation subset (the run's
`args.json`), so the exported `comet.json` reports the shipped weights, not the last snapshot's.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch


def snapshots(run: Path, from_minutes: float, to_minutes: float) -> list[Path]:
    """The run's snapshots whose training minute lies in [from_minutes, to_minutes], oldest first."""
    found = []
    for path in (run / "snapshots").glob("*.pt"):
        try:
            minutes = float(path.stem)
        except ValueError:
            continue
        if from_minutes <= minutes <= to_minutes:
            found.append((minutes, path))
    return [p for _, p in sorted(found)]


def average(paths: list[Path]) -> dict:
    """A checkpoint whose floating-point weights are the mean of the given checkpoints' (accumulated in float64);
    the rest (integer buffers, `state`, `cfg`) comes from the last one. No optimiser state: it is for export."""
    if not paths:
        raise ValueError("no snapshots to average")
    cks = [torch.load(p, map_location="cpu", weights_only=False) for p in paths]
    last = cks[-1]
    keys = set(last["model"])
    for p, ck in zip(paths, cks):
        if set(ck["model"]) != keys or ck["cfg"] != last["cfg"]:
            raise ValueError(f"{p} is not a snapshot of the same model")
    weights = {}
    for k, v in last["model"].items():
        if v.is_floating_point():
            weights[k] = (sum(ck["model"][k].double() for ck in cks) / len(cks)).to(v.dtype)
        else:
            weights[k] = v
    state = dict(last["state"])
    state["averaged"] = [p.stem for p in paths]
    return {"model": weights, "state": state, "cfg": last["cfg"]}


def validate(ck: dict, run: Path, data: Path) -> dict:
    """The trainer's validation numbers for `ck`'s weights (float32, as during training), on the run's
    validation subset with its `args.json` (a fresh z generator, seeded as the run was)."""
    from . import train
    from .data import Dataset
    from .model import Comet

    args = argparse.Namespace(**json.loads((run / "args.json").read_text()))
    ds = Dataset(data)
    model = Comet(ck["cfg"])
    model.load_state_dict(ck["model"])
    gen = torch.Generator().manual_seed(args.seed)
    return train.validate(model, ds, train.validation_subset(ds, args, torch.device("cpu")), args, gen)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", required=True, type=Path, help="the training run's output folder")
    p.add_argument("--from-minutes", type=float, required=True)
    p.add_argument("--to-minutes", type=float, required=True)
    p.add_argument("--out", required=True, type=Path, help="the averaged checkpoint (for export and verify)")
    p.add_argument("--data", type=Path, help="the prepared dataset: validate the averaged weights on it")
    args = p.parse_args(argv)
    paths = snapshots(args.run, args.from_minutes, args.to_minutes)
    try:
        ck = average(paths)
    except ValueError as e:
        raise SystemExit(f"{args.run}: {e} between {args.from_minutes} and {args.to_minutes} minutes") from e
    if args.data is not None:
        ck["state"]["averaged_validation"] = validate(ck, args.run, args.data)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    torch.save(ck, args.out)
    print(f"averaged {len(paths)} snapshots ({paths[0].stem} to {paths[-1].stem} minutes) into {args.out}")
    if args.data is not None:
        print("validation of the averaged weights " + json.dumps(ck["state"]["averaged_validation"]))


if __name__ == "__main__":
    main()
