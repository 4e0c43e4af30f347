"""Training-step throughput of the Table-1 network on this machine: one forward + backward of the encoder and
decoder per transition (the work a rollout step repeats), by batch, in float32 and under bf16 autocast; the Adam
step, for-each against fused; optionally `torch.compile`; and the raw matrix products the pose MLP is made of.

    models/.venv/bin/python bench/train-step.py [--threads 2] [--compile]

The last line printed is one JSON object.
"""

import argparse
import contextlib
import json
import platform
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "models"))
from comet_train.model import Comet  # noqa: E402


def inputs(batch: int):
    g = torch.Generator().manual_seed(0)
    mask = (torch.rand(batch, 7, generator=g) > 0.5).float()
    mask[:, 6] = 1
    return (torch.randn(batch, 265, generator=g), torch.randn(batch, 136, generator=g),
            torch.randn(batch, 7, 3, generator=g), mask)


def step_fn(encoder, decoder, batch: int, bf16: bool):
    pose, delta, tokens, mask = inputs(batch)
    ctx = (lambda: torch.autocast("cpu", dtype=torch.bfloat16)) if bf16 else contextlib.nullcontext

    def step():
        with ctx():
            mu, logvar = encoder(pose, delta, tokens, mask)
            z = mu + torch.randn_like(mu) * (0.5 * logvar).exp()
            out = decoder(pose, tokens, mask, z)
        kl = (mu.float().pow(2) + logvar.float().exp() - logvar.float()).mean()
        (out.float().pow(2).mean() + 1e-2 * kl).backward()

    return step


def seconds(fn, reps: int) -> float:
    for _ in range(2):
        fn()
    t = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t) / reps


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--batches", type=int, nargs="+", default=[256, 1024, 4096])
    p.add_argument("--compile", action="store_true", help="also time torch.compile'd networks (minutes to compile)")
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    model = Comet()
    result = {"torch": torch.__version__, "cpu_capability": torch.backends.cpu.get_cpu_capability(),
              "machine": platform.processor() or platform.machine(), "threads": a.threads, "steps": []}
    for batch in a.batches:
        for bf16 in (False, True):
            s = seconds(step_fn(model.encoder, model.decoder, batch, bf16), max(1, 1024 // batch))
            row = {"batch": batch, "precision": "bf16 autocast" if bf16 else "fp32", "ms": s * 1e3,
                   "transitions_per_s": batch / s}
            result["steps"].append(row)
            print(f"batch {batch:5d} {row['precision']:13s} {row['ms']:8.1f} ms  {row['transitions_per_s']:7.0f} transitions/s",
                  flush=True)
    if a.compile:
        t = time.perf_counter()
        encoder, decoder = torch.compile(model.encoder), torch.compile(model.decoder)
        step = step_fn(encoder, decoder, 256, False)
        step()
        result["compile_s"] = time.perf_counter() - t
        s = seconds(step, 8)
        result["compiled_256"] = {"ms": s * 1e3, "transitions_per_s": 256 / s}
        print(f"batch   256 fp32 compiled {s * 1e3:8.1f} ms  {256 / s:7.0f} transitions/s "
              f"(compile {result['compile_s']:.0f} s)", flush=True)
    params = list(model.parameters())
    for name, kwargs in (("foreach", {}), ("fused", {"fused": True})):
        opt = torch.optim.Adam(params, lr=1e-4, **kwargs)
        for q in params:
            q.grad = torch.zeros_like(q)
        s = seconds(opt.step, 10)
        result[f"adam_{name}_ms"] = s * 1e3
        print(f"Adam ({name}) step: {s * 1e3:.1f} ms", flush=True)
    result["matmul_gflops"] = {}
    for m, k, n in ((2048, 256, 256), (8192, 1024, 1024)):
        # Without a bf16 matrix unit the large bf16 product takes minutes: only the small one is timed then.
        for dtype in (torch.float32, torch.bfloat16) if m * k * n <= 2048 * 256 * 256 else (torch.float32,):
            x, y = torch.randn(m, k, dtype=dtype), torch.randn(k, n, dtype=dtype)
            s = seconds(lambda: x @ y, 4)
            key = f"{m}x{k}x{n} {str(dtype).removeprefix('torch.')}"
            result["matmul_gflops"][key] = 2 * m * k * n / s / 1e9
            print(f"matmul {key}: {result['matmul_gflops'][key]:.0f} GFLOP/s", flush=True)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
