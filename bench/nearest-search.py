"""The nearest-frame search of the trainer's nearest-frame and walking losses (`comet_train.train.nearest_row_rms`):
milliseconds per search of 256 queries in a bank of 60,000 rows of 132 features (the recipe's pool and
`--nearest-bank`), the trainer's way against the earlier one (a separate subtraction over blocks of 512 queries),
and whether both pick the same rows.

    models/.venv/bin/python bench/nearest-search.py [--threads 1] [--queries 256] [--bank 60000] [--repeat 10]
"""

import argparse
import json
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "models"))
from comet_train.train import nearest_row_rms  # noqa: E402


def separate_subtraction(q: torch.Tensor, bank: torch.Tensor, chunk: int = 512) -> torch.Tensor:
    b2 = bank.pow(2).sum(-1)
    return torch.cat([(b2 - 2.0 * c @ bank.T).argmin(-1) for c in q.split(chunk)])


def fused(q: torch.Tensor, bank: torch.Tensor, chunk: int = 128) -> torch.Tensor:
    b2, bank_t = bank.pow(2).sum(-1), bank.T
    return torch.cat([torch.addmm(b2, c, bank_t, alpha=-2.0).argmin(-1) for c in q.split(chunk)])


def millis(f, repeat: int) -> float:
    f()
    start = time.perf_counter()
    for _ in range(repeat):
        f()
    return (time.perf_counter() - start) / repeat * 1000.0


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--queries", type=int, default=256)
    p.add_argument("--bank", type=int, default=60_000)
    p.add_argument("--features", type=int, default=132)
    p.add_argument("--repeat", type=int, default=10)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    gen = torch.Generator().manual_seed(0)
    # Features on the scale of heading-frame joint positions (m): rows near each other, queries near a row.
    bank = 0.3 * torch.randn(a.bank, a.features, generator=gen) + 0.5
    q = bank[torch.randint(0, a.bank, (a.queries,), generator=gen)] + 0.05 * torch.randn(a.queries, a.features, generator=gen)
    with torch.no_grad():
        same = bool(torch.equal(separate_subtraction(q, bank), fused(q, bank)))
        result = {
            "queries": a.queries,
            "bank": a.bank,
            "features": a.features,
            "threads": a.threads,
            "separate_subtraction_ms": round(millis(lambda: separate_subtraction(q, bank), a.repeat), 1),
            "fused_ms": round(millis(lambda: fused(q, bank), a.repeat), 1),
            "trainer_ms": round(millis(lambda: nearest_row_rms(q, bank, a.features // 3), a.repeat), 1),
            "same_rows": same,
            "torch": torch.__version__,
            "cpu": torch.backends.cpu.get_cpu_capability(),
        }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
