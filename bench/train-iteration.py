"""Trainer throughput on this machine: transitions per second of whole training iterations (rollout, drift pool,
backward, Adam), run through `comet_train.train` itself on a real dataset, for the committed recipe's stages.

    models/.venv/bin/python bench/train-iteration.py --data DATA [--recipe rollout|pool] [--iters 6] [--threads 1] [--batch 512]
    models/.venv/bin/torchrun --nproc-per-node 2 bench/train-iteration.py --data DATA --out DIR [...]  # 2 processes

`rollout` is a stage without the drift pool (batch 512, 20-step free-running rollouts, 75 % prior z, contact and
floor losses); `pool` is the last stage of `models/train-default.sh` (the same rollouts plus a 256-rollout pool that
moves 170 frames without gradients and 10 with them, a third under RGF, the nearest-frame loss). The first
iteration (warm-up) is left out; the last line printed is one JSON object.
"""

import argparse
import contextlib
import io
import json
import os
import platform
import re
import statistics
import sys
import tempfile
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "models"))
from comet_train import train as trainer  # noqa: E402

ROLLOUT = ["--batch", "512", "--steps", "20", "--tf-until", "0", "--ramp-until", "0", "--prior-z-frac", "0.75",
           "--w-floor", "2000", "--rest-start-frac", "0.2", "--w-contact", "1000"]  # fmt: skip
POOL = ["--drift-pool", "256", "--drift-steps", "10", "--drift-skip", "170", "--drift-life-s", "600",
        "--drift-perturb-m", "0.15", "--drift-goal-frac", "0.5", "--drift-guidance", "7", "0.5", "--w-ground", "60",
        "--drift-rgf", str(ROOT / "models" / "rgf-walk-gmm.json"), "--drift-rgf-frac", "0.3", "--w-progress", "2",
        "--progress-mps", "0.6", "--progress-rgf-only", "--w-nearest", "100"]  # fmt: skip


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", required=True, help="dataset folder written by `comet prep`")
    p.add_argument("--recipe", choices=("rollout", "pool"), default="rollout")
    p.add_argument("--iters", type=int, default=6, help="iterations timed after the first")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--batch", type=int, default=512, help="rollouts per iteration (the recipe's 512)")
    p.add_argument("--out", help="checkpoint folder (default: a temporary one; under torchrun, one folder for all)")
    a = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = a.out or tmp
        argv = ["--data", a.data, "--out", out, "--threads", str(a.threads), "--max-iters", str(a.iters + 1),
                "--log-every", "1", "--epochs", "1000", *ROLLOUT, *(POOL if a.recipe == "pool" else []),
                "--batch", str(a.batch)]  # fmt: skip
        log = io.StringIO()
        with contextlib.redirect_stdout(log):
            trainer.train(trainer.parse_args(argv))
    rates = [float(m) for m in re.findall(r"transitions/s (\d+)", log.getvalue())][1:]
    result = {
        "recipe": a.recipe,
        "threads": a.threads,
        "batch": a.batch,
        "processes": int(os.environ.get("WORLD_SIZE", "1")),
        "iterations": len(rates),
        "transitions_per_s_median": statistics.median(rates) if rates else None,
        "transitions_per_s": rates,
        "torch": torch.__version__,
        "cpu": torch.backends.cpu.get_cpu_capability(),
        "machine": platform.machine(),
    }
    if os.environ.get("RANK", "0") == "0":
        print(json.dumps(result))


if __name__ == "__main__":
    main()
