"""Parity of the exported decoder: onnxruntime vs PyTorch along a real autoregressive rollout, written as a golden
file (`models/goldens/decoder.json`) that the Rust and Node tests replay."""

import argparse
import json
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch

from . import features as F
from .data import Dataset
from .export import load_model
from .jsonio import dumps_f32
from .rollout import rollout

TOLERANCE = 1e-5


def held_out_start(ds: Dataset, category: str = "locomotion:walk") -> int:
    """First row of the first test-split clip of `category` (a standing start), else of the first test window
    (validation, then training, if there is no test split)."""
    for c in ds.clips:
        if c.get("split") == "test" and c.get("category") == category and "first_row" in c:
            return int(c["first_row"])
    for split in (2, 1, 0):
        w = ds.windows[ds.windows[:, 2] == split]
        if len(w):
            return int(w[0, 0])
    raise SystemExit("dataset has no windows")


def scenario(ds: Dataset, row: int):
    """Goals for the golden rollout: pelvis 3 m ahead and the right wrist beside it for 100 steps, then the left
    ankle and head only (so masks change), from the held-out pose."""
    pose, root = ds.poses[row : row + 1], ds.roots[row : row + 1]
    yaw = float(root[0, 2])
    ahead = torch.tensor([np.cos(yaw), np.sin(yaw)], dtype=torch.float32)
    side = torch.tensor([-np.sin(yaw), np.cos(yaw)], dtype=torch.float32)
    base = root[0, :2]
    h = float(pose[0, F.POSE_HEIGHT])
    goals = torch.zeros(1, 6, 3)
    goals[0, 0] = torch.cat([base + 3.0 * ahead, torch.tensor([h])])
    goals[0, 1] = torch.cat([base + 2.0 * ahead + 0.1 * side, torch.tensor([0.1])])
    goals[0, 3] = torch.cat([base + 2.0 * ahead, torch.tensor([1.5])])
    goals[0, 5] = torch.cat([base + 3.0 * ahead - 0.3 * side, torch.tensor([1.0])])
    first = torch.tensor([[1.0, 0, 0, 0, 0, 1.0]])
    second = torch.tensor([[0, 1.0, 0, 1.0, 0, 0]])
    return pose, root, goals, (lambda i: first if i < 100 else second)


def run(checkpoint: Path, onnx_path: Path, data: Path, out: Path, steps: int = 200, seed: int = 7) -> float:
    model, _ = load_model(checkpoint)
    ds = Dataset(data)
    row = held_out_start(ds)
    pose, root, goals, mask_at = scenario(ds, row)
    gen = torch.Generator().manual_seed(seed)
    _, roots, _, log = rollout(model.decoder, ds.stats, pose, root, goals, mask_at, steps, gen, record=True)
    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    worst = 0.0
    for s in log:
        feed = {k: s[k].numpy().astype(np.float32) for k in ("pose", "intention", "mask", "z")}
        got = sess.run(["delta"], feed)[0]
        worst = max(worst, float(np.abs(got - s["delta"].numpy()).max()))
    golden = {
        "fps": 30,
        "opset": 20,
        "feature_layout_version": F.FEATURE_LAYOUT_VERSION,
        "source_row": row,
        "seed": seed,
        "tolerance": TOLERANCE,
        "max_abs_diff_ort_torch": worst,
        "initial": {"pose": pose[0].tolist(), "root": root[0].tolist()},
        "goals": goals[0].tolist(),
        "steps": [
            {
                "pose": s["pose"][0].tolist(),
                "intention": s["intention"][0].tolist(),
                "mask": s["mask"][0].tolist(),
                "z": s["z"][0].tolist(),
                "delta": s["delta"][0].tolist(),
                "root_after": roots[i + 1, 0].tolist(),
            }
            for i, s in enumerate(log)
        ],
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(dumps_f32(golden))
    assert worst < TOLERANCE, f"onnxruntime and PyTorch differ by {worst}"
    return worst


def main(argv=None):
    p = argparse.ArgumentParser(description="Check ONNX vs PyTorch on a rollout and write the decoder golden.")
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--onnx", default="models/comet.onnx")
    p.add_argument("--data", required=True)
    p.add_argument("--out", default="models/goldens/decoder.json")
    p.add_argument("--steps", type=int, default=200)
    a = p.parse_args(argv)
    worst = run(Path(a.checkpoint), Path(a.onnx), Path(a.data), Path(a.out), a.steps)
    print(f"onnxruntime vs PyTorch max abs diff {worst:.3g} over {a.steps} steps; wrote {a.out}")


if __name__ == "__main__":
    main()
