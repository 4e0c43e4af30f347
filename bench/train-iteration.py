"""Trainer throughput on this machine: transitions per second of whole training iterations (rollout, drift pool,
backward, Adam), run through `comet_train.train` itself on a real dataset, for the recipe of
`models/train-default.sh`.

    models/.venv/bin/python bench/train-iteration.py --data DATA [--recipe rollout|pool|stage] [--iters 6] [--threads 1]
        [--batch 512] [--precision bf16] [--models OTHER/models]
    models/.venv/bin/torchrun --nproc-per-node 2 bench/train-iteration.py --data DATA --out DIR [...]  # 2 processes
    models/.venv/bin/python bench/train-iteration.py --data DATA --out CKPT [...] -- --resume --lr 1e-4  # CKPT/last.pt on

`rollout` is the recipe's rollouts past its ramp, all free running (30 steps, 75 % prior z, the contact, floor
and skate losses, rest, onset, still and reach starts); `pool` adds the recipe's drift pool from the first
iteration (256 rollouts that move 10 frames without gradients and 10 with them, 30 % under RGF, with the ground,
nearest-frame, walking, walking-hands, progress, stand, turn and reach losses). `stage` is a rollout stage that
every trainer since commit 3da6ac3 runs (20 free-running steps, 75 % prior z, the contact and floor losses, rest
starts): with `--models` naming another checkout's `models/` folder it times that trainer, so that one machine
compares trainers of different commits. Arguments after `--` go to the trainer: with `--resume` the run continues
`--out`'s `last.pt` (e.g. the shipped model rebuilt by `comet_train.from_onnx`) for `--iters` more iterations and
validates at the end (`--out`'s `log.jsonl`), so that two arithmetics compare after the same work. The first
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
STAGE = ["--steps", "20", "--tf-until", "0", "--ramp-until", "0", "--prior-z-frac", "0.75", "--w-floor", "2000",
         "--rest-start-frac", "0.2", "--w-contact", "1000"]  # fmt: skip


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", required=True, help="dataset folder written by `comet prep`")
    p.add_argument("--recipe", choices=("rollout", "pool", "stage"), default="rollout")
    p.add_argument("--iters", type=int, default=6, help="iterations timed after the first")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--batch", type=int, default=512, help="rollouts per iteration (the recipe's 512)")
    p.add_argument("--out", help="checkpoint folder (default: a temporary one; under torchrun, one folder for all)")
    p.add_argument("--precision", choices=("auto", "fp32", "bf16"), help="the trainer's --precision (default: its own)")
    p.add_argument("--models", type=Path, default=ROOT / "models", help="the models/ folder whose trainer is timed")
    own, train_args = (sys.argv[1:], []) if "--" not in sys.argv else (
        sys.argv[1 : sys.argv.index("--")], sys.argv[sys.argv.index("--") + 1 :])  # fmt: skip
    a = p.parse_args(own)
    sys.path.insert(0, str(a.models.resolve()))
    from comet_train import train as trainer

    recipe = {"rollout": ROLLOUT, "pool": ROLLOUT + POOL, "stage": STAGE}[a.recipe]
    with tempfile.TemporaryDirectory() as tmp:
        out = a.out or tmp
        done = 0  # a resumed run stops `--iters` + 1 iterations after its checkpoint's
        if "--resume" in train_args and (Path(out) / "last.pt").exists():
            done = torch.load(Path(out) / "last.pt", map_location="cpu", weights_only=False)["state"]["iter"]
        argv = ["--data", a.data, "--out", out, "--threads", str(a.threads), "--max-iters", str(done + a.iters + 1),
                "--log-every", "1", "--epochs", "1000", *recipe, "--batch", str(a.batch),
                *(["--precision", a.precision] if a.precision else []), *train_args]  # fmt: skip
        log = io.StringIO()
        with contextlib.redirect_stdout(log):
            trainer.train(trainer.parse_args(argv))
    rates = [float(m) for m in re.findall(r"transitions/s (\d+)", log.getvalue())][1:]
    result = {
        "recipe": a.recipe,
        "threads": a.threads,
        "batch": a.batch,
        "precision": a.precision or "the trainer's default",
        "models": str(a.models),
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
