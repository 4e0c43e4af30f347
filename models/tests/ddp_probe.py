"""Runs `comet_train.train` in this process, alone or as one torchrun rank, and saves what the run held on this
rank to PROBE_DIR/rank{RANK}.pt: the weights at the first and after the last iteration, each training rollout's
loss and KL, and the drift pool share as first seen and as last left.

Usage: ddp_probe.py PROBE_DIR TRAIN_ARGUMENTS...
"""

import os
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from comet_train import train  # noqa: E402


def run(probe_dir, argv) -> dict:
    seen = {"loss": [], "kl": [], "pool_first": None, "pool_last": None}
    models = []
    originals = train.Comet, train.rollout_losses, train.drift_losses

    class Recorded(originals[0]):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            models.append(self)

    def rollout_losses(*a, **k):
        if torch.is_grad_enabled() and "start" not in seen:
            seen["start"] = {k: v.detach().clone() for k, v in models[0].state_dict().items()}
        out = originals[1](*a, **k)
        if torch.is_grad_enabled():
            seen["loss"].append(float(out["loss"].detach()))
            seen["kl"].append(float(out["kl"].detach()))
        return out

    def drift_losses(model, ds, pool, *a, **k):
        if seen["pool_first"] is None:
            seen["pool_first"] = pool.pose.clone()
        losses, moved = originals[2](model, ds, pool, *a, **k)
        seen["pool_last"] = moved.pose.clone()
        return losses, moved

    train.Comet, train.rollout_losses, train.drift_losses = Recorded, rollout_losses, drift_losses
    try:
        state = train.train(train.parse_args(argv))
    finally:
        train.Comet, train.rollout_losses, train.drift_losses = originals
    seen["model"] = models[0].state_dict()
    seen["state"] = state
    Path(probe_dir).mkdir(parents=True, exist_ok=True)
    torch.save(seen, Path(probe_dir) / f"rank{os.environ.get('RANK', '0')}.pt")
    return seen


if __name__ == "__main__":
    run(sys.argv[1], sys.argv[2:])
