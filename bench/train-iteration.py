"""Trainer throughput on this machine: transitions per second of whole training iterations (rollout, drift pool,
backward, Adam), run through `comet_train.train` itself on a real dataset, for the recipe of
`models/train-default.sh`.

    models/.venv/bin/python bench/train-iteration.py --data DATA [--recipe rollout|pool] [--iters 6] [--threads 1] [--batch 512] [--precision bf16]
    models/.venv/bin/torchrun --nproc-per-node 2 bench/train-iteration.py --data DATA --out DIR [...]  # 2 processes

`rollout` is the recipe's rollouts past its ramp, all free running (30 steps, 75 % prior z, the contact, floor
and skate losses, rest, onset, still and reach starts); `pool` adds the recipe's drift pool from the first
iteration (256 rollouts that move 10 frames without gradients and 10 with them, 30 % under RGF, with the ground,
nearest-frame, walking, walking-hands, progress, stand, turn and reach losses). The first iteration (warm-up) is
left out; the last line printed is one JSON object.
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

# models/train-default.sh's recipe, less what this script sets itself (data, output, threads, batch, logging,
# length) and its schedules: free running from the first iteration, the drift pool too.
ROLLOUT = ["--steps", "30", "--tf-until", "0", "--ramp-until", "0", "--prior-z-frac", "0.75",
           "--w-contact", "3000", "--w-floor", "2000", "--w-skate", "30000",
           "--extreme-goal-frac", "0.3", "--still-frac", "0.1", "--stand-when-free", "--rest-start-frac", "0.2",
           "--onset-frac", "0.2", "--reach-frac", "0.15", "--hands-when-asked"]  # fmt: skip
POOL = ["--drift-from", "0", "--drift-pool", "256", "--drift-steps", "10", "--drift-skip", "10", "--drift-life-s", "10",
        "--drift-perturb-m", "0.15", "--drift-rest-frac", "0.4",
        "--drift-goal-frac", "0.5", "--drift-wrist-frac", "0.5", "--drift-pose-frac", "0.25",
        "--drift-pose-reach-frac", "0.5", "--wrist-reach-m", "0.3", "--drift-reach-start-frac", "0.2",
        "--drift-long-frac", "0.25", "--drift-long-life-s", "120", "--drift-lost-m", "0.3",
        "--drift-rgf", str(ROOT / "models" / "rgf-walk-gmm.json"), "--drift-rgf-frac", "0.3",
        "--drift-rgf-alpha", "0.1",
        "--w-ground", "500", "--drift-foot-max-m", "0.02", "--w-nearest", "600", "--nearest-velocity-s", "0.2",
        "--nearest-quantile", "0.9",
        "--w-stand", "1", "--w-progress", "2", "--progress-mps", "1.0", "--progress-arrive", "--w-reach", "6",
        "--w-walking", "300", "--reach-within-m", "0.05",
        "--w-turn", "1", "--turn-rps", "1.5", "--turn-from-m", "0.5",
        "--w-walking-hands", "20"]  # fmt: skip


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", required=True, help="dataset folder written by `comet prep`")
    p.add_argument("--recipe", choices=("rollout", "pool"), default="rollout")
    p.add_argument("--iters", type=int, default=6, help="iterations timed after the first")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--batch", type=int, default=512, help="rollouts per iteration (the recipe's 512)")
    p.add_argument("--out", help="checkpoint folder (default: a temporary one; under torchrun, one folder for all)")
    p.add_argument("--precision", choices=("auto", "fp32", "bf16"), default="auto", help="the trainer's --precision")
    a = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = a.out or tmp
        argv = ["--data", a.data, "--out", out, "--threads", str(a.threads), "--max-iters", str(a.iters + 1),
                "--log-every", "1", "--epochs", "1000", *ROLLOUT, *(POOL if a.recipe == "pool" else []),
                "--batch", str(a.batch), "--precision", a.precision]  # fmt: skip
        log = io.StringIO()
        with contextlib.redirect_stdout(log):
            trainer.train(trainer.parse_args(argv))
    rates = [float(m) for m in re.findall(r"transitions/s (\d+)", log.getvalue())][1:]
    result = {
        "recipe": a.recipe,
        "threads": a.threads,
        "batch": a.batch,
        "precision": a.precision,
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
