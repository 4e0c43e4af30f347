"""Data-parallel training over processes started by `torchrun` (models/README.md, "Training on several GPUs").

`--batch` is the global batch: every rank draws the same global sample from the shared seed and trains on its
slice of it, so the recipe (lr, schedules, epochs) does not depend on the number of processes. Gradients are
averaged with one all-reduce after backward rather than by a DistributedDataParallel wrapper, because an
iteration calls the encoder and the decoder many times (rollout steps, the drift pool) outside any
single forward. Decisions that read the clock (time budgets, warm-up, checkpoints) use rank 0's clock, so every
rank takes them at the same iteration. Without torchrun (or with one process) none of this runs a collective.
"""

import atexit
import os
import sys
import time
from dataclasses import fields, replace

import numpy as np
import torch
import torch.distributed as dist


class Ranks:
    """This process's place in the run (rank, world size, device) and the few collectives training needs."""

    def __init__(self, device: str):
        self.world = int(os.environ.get("WORLD_SIZE", "1"))
        self.rank = int(os.environ.get("RANK", "0"))
        self.local_rank = int(os.environ.get("LOCAL_RANK", "0"))
        cuda = device.startswith("cuda") and torch.cuda.is_available()
        if self.world > 1 and cuda:
            # One GPU per process: the local rank picks it.
            torch.cuda.set_device(self.local_rank)
            self.device = torch.device("cuda", self.local_rank)
        else:
            self.device = torch.device(device if device != "cuda" or cuda else "cpu")
        self.control = None
        if self.world > 1:
            backend = "nccl" if self.device.type == "cuda" else "gloo"
            if not dist.is_initialized():
                dist.init_process_group(backend)
                atexit.register(dist.destroy_process_group)
            # Clock and log values are CPU scalars: with NCCL they go through a gloo group instead.
            self.control = dist.new_group(backend="gloo") if backend == "nccl" else None
            if self.rank != 0:
                sys.stdout = open(os.devnull, "w")  # progress lines come from rank 0 alone
            print(f"{self.world} processes ({backend}), rank 0 on {self.device}", flush=True)

    @property
    def main(self) -> bool:
        """Rank 0: the one process that writes checkpoints, logs and snapshots."""
        return self.rank == 0

    def share(self, n: int, what: str = "--batch") -> slice:
        """This rank's slice of `n` items split evenly over the ranks."""
        if n % self.world:
            raise SystemExit(f"{what} {n} does not split evenly over {self.world} processes")
        k = n // self.world
        return slice(self.rank * k, (self.rank + 1) * k)

    def seed(self, base: int) -> int:
        """A seed of this rank's own: `base` on rank 0 (so one process runs as without torchrun), else derived."""
        if self.rank == 0:
            return base
        return int(np.random.SeedSequence([base, self.rank]).generate_state(1)[0])

    def own_rng(self, shared: np.random.Generator, base: int) -> np.random.Generator:
        """A stream for this rank's own draws (its drift-pool share); with one process the shared stream itself."""
        if self.world == 1:
            return shared
        return np.random.default_rng([base, self.rank])

    def now(self) -> float:
        """Rank 0's wall clock, seconds."""
        t = time.time()
        if self.world == 1:
            return t
        t = torch.tensor([t], dtype=torch.float64)
        dist.broadcast(t, 0, group=self.control)
        return float(t)

    def agree(self, value, what: str):
        """Stops the run unless every rank holds the same `value`."""
        if self.world == 1:
            return
        got = [None] * self.world
        dist.all_gather_object(got, value, group=self.control)
        if any(v != got[0] for v in got):
            raise SystemExit(f"the processes disagree on {what}: {got}")

    def barrier(self):
        if self.world > 1:
            dist.barrier(group=self.control)

    def average_gradients(self, params):
        """Replaces each trainable parameter's gradient by its mean over the ranks (one flat all-reduce). A
        parameter without a gradient on this rank counts as zero, so every rank reduces the same buffer."""
        if self.world == 1:
            return
        params = [p for p in params if p.requires_grad]
        if not params:
            return
        flat = torch.cat([(p.grad if p.grad is not None else torch.zeros_like(p)).reshape(-1) for p in params])
        dist.all_reduce(flat)
        flat /= self.world
        offset = 0
        for p in params:
            p.grad = flat[offset : offset + p.numel()].view_as(p)
            offset += p.numel()

    def mean(self, values: dict) -> dict:
        """The mean over the ranks of a dict of numbers (the same keys on every rank)."""
        if self.world == 1:
            return values
        keys = sorted(values)
        t = torch.tensor([float(values[k]) for k in keys], dtype=torch.float64)
        dist.all_reduce(t, group=self.control)
        return {k: v / self.world for k, v in zip(keys, t.tolist())}

    def split(self, rows):
        """This rank's share of a dataclass of per-row tensors [P, ...] (fields that are None stay None)."""
        if self.world == 1:
            return rows
        tensors = {f.name: getattr(rows, f.name) for f in fields(rows) if getattr(rows, f.name) is not None}
        s = self.share(next(iter(tensors.values())).shape[0], "--drift-pool")
        return replace(rows, **{k: t[s].clone() for k, t in tensors.items()})

    def gather(self, rows):
        """The whole of a dataclass that `split` shared out, on every rank (rank order)."""
        if self.world == 1:
            return rows
        whole = {}
        for f in fields(rows):
            t = getattr(rows, f.name)
            if t is None:
                continue
            send = (t.to(torch.uint8) if t.dtype == torch.bool else t).contiguous()
            parts = [torch.empty_like(send) for _ in range(self.world)]
            dist.all_gather(parts, send)
            whole[f.name] = torch.cat(parts).to(t.dtype)
        return replace(rows, **whole)


def native_bf16_cpu() -> bool:
    """Whether this CPU multiplies bf16 matrices in hardware (AVX512_BF16 or AMX). Elsewhere bf16 products are
    emulated and 5-7x slower than float32 (docs/benchmarks.md, "Training step")."""
    probes = ("_is_avx512_bf16_supported", "_is_amx_tile_supported")
    return any(getattr(torch.cpu, name, lambda: False)() for name in probes)


def uses_bf16(precision: str, device: torch.device) -> bool:
    """`--precision auto` is bf16 autocast on CUDA and on a CPU with bf16 matrix hardware, float32 elsewhere."""
    if precision != "auto":
        return precision == "bf16"
    return device.type == "cuda" or (device.type == "cpu" and native_bf16_cpu())


def autocast_bf16(module: torch.nn.Module, device: torch.device):
    """Runs `module`'s forward under bf16 autocast and hands back float32, so the pose update, forward kinematics
    and the losses around the network stay in float32. The weights and the state dict are unchanged."""
    inner = module.forward

    def forward(*args, **kwargs):
        with torch.autocast(device_type=device.type, dtype=torch.bfloat16):
            out = inner(*args, **kwargs)
        if isinstance(out, tuple):
            return tuple(o.float() for o in out)
        return out.float()

    module.forward = forward


def autocast_networks(model: torch.nn.Module, device: torch.device):
    """Both networks of a `Comet` under `autocast_bf16`."""
    autocast_bf16(model.encoder, device)
    autocast_bf16(model.decoder, device)
