"""Goal probes of checkpoints: where the plain decoder step (Algorithm 1, no RGF) takes the body when asked.

From the first frames of held-out clips of one category, each start is sent once to a pelvis goal at every
distance and direction (degrees from its heading, counter-clockwise; at its own pelvis height), and to a
right-wrist goal at every distance ahead and height. A goal counts as reached when its joint comes within 0.1 m
(the protocols' success radius) within `--frames`. This is a trainer-side check of a checkpoint in seconds,
before any export; the evaluation protocols (`comet eval`) measure the shipped model through the engine.

    python -m comet_train.probe --data DATA [--category locomotion:walk] [--starts 24] [--frames 240] CKPT...

Prints a table per checkpoint and, with `--json`, one JSON line each.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import torch

from . import features as F
from .data import Dataset
from .export import load_model
from .rollout import rollout
from .train import SUCCESS_RADIUS_M

PELVIS_SLOT, RIGHT_WRIST_SLOT = 0, 5  # CONTROLLABLE_JOINTS order


def clip_starts(ds: Dataset, split: str, category: str, count: int) -> np.ndarray:
    """The first rows of up to `count` clips of `split` whose category starts with `category`."""
    rows = [c["first_row"] for c in ds.clips if c.get("split") == split and c.get("category", "").startswith(category)]
    if not rows:
        raise ValueError(f"no {split} clip's category starts with {category!r}")
    return np.array(rows[:count], dtype=np.int64)


def _goal_rows(ds, rows, placements, slot):
    """Every start once per placement: poses, roots and goals [n, 6, 3] with one goal joint, `slot`.
    `placements` is a list of (metres ahead, metres to the left, height or None for the pelvis's own)."""
    start = torch.from_numpy(np.tile(rows, len(placements)))
    pose, root = ds.poses[start], ds.roots[start]
    ahead = torch.tensor([p[0] for p in placements], dtype=pose.dtype).repeat_interleave(len(rows))
    left = torch.tensor([p[1] for p in placements], dtype=pose.dtype).repeat_interleave(len(rows))
    height = [p[2] for p in placements]
    c, s = torch.cos(root[:, 2]), torch.sin(root[:, 2])
    goals = torch.zeros(len(start), len(F.CONTROLLABLE_JOINTS), 3, dtype=pose.dtype)
    goals[:, slot, 0] = root[:, 0] + c * ahead - s * left
    goals[:, slot, 1] = root[:, 1] + s * ahead + c * left
    own = F.world_positions(pose, root)[:, 0, 2]
    given = torch.tensor([math.nan if h is None else h for h in height], dtype=pose.dtype).repeat_interleave(len(rows))
    goals[:, slot, 2] = torch.where(torch.isnan(given), own, given)
    mask = torch.zeros(len(start), len(F.CONTROLLABLE_JOINTS), dtype=pose.dtype)
    mask[:, slot] = 1.0
    return pose, root, goals, mask


def _outcomes(positions, goals, slot, starts, placements, frames):
    """Per placement: the share of starts reached, and the median closest distance (m)."""
    joint = F.CONTROLLABLE_JOINTS[slot]
    miss = torch.linalg.vector_norm(positions[: frames + 1, :, joint] - goals[None, :, slot], dim=-1)
    closest = miss.amin(0).reshape(len(placements), starts)
    return [
        {"reached": float((c < SUCCESS_RADIUS_M).float().mean()), "closest_m": float(c.median())}
        for c in closest
    ]


@torch.no_grad()
def probe(
    model,
    ds: Dataset,
    rows: np.ndarray,
    distances_m=(1.6, 2.75, 5.0),
    directions_deg=(0, 45, 90, 135, 180, -135, -90, -45),
    wrist_ahead_m=(0.3, 0.5),
    wrist_heights_m=(1.5,),
    frames: int = 240,
    seed: int = 0,
) -> dict:
    """Pelvis goals by distance and direction, and right-wrist goals ahead by distance and height, from `rows`."""
    pelvis_at = [(d, a) for d in distances_m for a in directions_deg]
    placements = [(d * math.cos(math.radians(a)), d * math.sin(math.radians(a)), None) for d, a in pelvis_at]
    pose, root, goals, mask = _goal_rows(ds, rows, placements, PELVIS_SLOT)
    gen = torch.Generator().manual_seed(seed)
    positions, *_ = rollout(model.decoder, ds.stats, pose, root, goals, mask, frames, gen)
    pelvis = _outcomes(positions, goals, PELVIS_SLOT, len(rows), placements, frames)
    wrist_at = [(f, h) for f in wrist_ahead_m for h in wrist_heights_m]
    placements = [(f, 0.0, h) for f, h in wrist_at]
    pose, root, goals, mask = _goal_rows(ds, rows, placements, RIGHT_WRIST_SLOT)
    positions, *_ = rollout(model.decoder, ds.stats, pose, root, goals, mask, frames, gen)
    wrist = _outcomes(positions, goals, RIGHT_WRIST_SLOT, len(rows), placements, frames)
    return {
        "starts": len(rows),
        "frames": frames,
        "pelvis": [{"distance_m": d, "direction_deg": a, **o} for (d, a), o in zip(pelvis_at, pelvis)],
        "right_wrist": [{"ahead_m": f, "height_m": h, **o} for (f, h), o in zip(wrist_at, wrist)],
    }


def table(result: dict) -> str:
    """The pelvis success rates (%) as distance × direction, and the wrist goals, as text."""
    directions = sorted({r["direction_deg"] for r in result["pelvis"]}, key=lambda a: (a < 0, abs(a)))
    distances = sorted({r["distance_m"] for r in result["pelvis"]})
    cell = {(r["distance_m"], r["direction_deg"]): r for r in result["pelvis"]}
    lines = ["pelvis goal reached (%), by distance (m) and direction (deg from the heading, left positive)"]
    lines.append("        " + "".join(f"{a:>7}" for a in directions))
    for d in distances:
        lines.append(f"{d:>6.2f}  " + "".join(f"{100 * cell[(d, a)]['reached']:>7.0f}" for a in directions))
    for r in result["right_wrist"]:
        lines.append(
            f"right wrist {r['ahead_m']:.2f} m ahead at {r['height_m']:.2f} m: reached {100 * r['reached']:.0f} %, "
            f"closest {100 * r['closest_m']:.1f} cm (median)"
        )
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", type=Path, required=True, help="a `comet prep` folder")
    p.add_argument("--category", default="locomotion:walk", help="clip category prefix of the starts")
    p.add_argument("--split", default="test")
    p.add_argument("--starts", type=int, default=24, help="clip starts (the first of the category's clips)")
    p.add_argument("--frames", type=int, default=240, help="frames to reach a goal in (30 fps)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    p.add_argument("--json", action="store_true", help="also print one JSON line per checkpoint")
    p.add_argument("checkpoints", type=Path, nargs="+")
    args = p.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    ds = Dataset(args.data)
    rows = clip_starts(ds, args.split, args.category, args.starts)
    for ckpt in args.checkpoints:
        model, ck = load_model(ckpt)
        if "stats" in ck:
            ds.use_stats(ck["stats"])
        result = probe(model, ds, rows, frames=args.frames, seed=args.seed)
        result.update(checkpoint=str(ckpt), category=args.category)
        print(f"{ckpt}: {result['starts']} starts of {args.category!r}, {args.frames} frames")
        print(table(result))
        if args.json:
            print(json.dumps(result))


if __name__ == "__main__":
    main()
