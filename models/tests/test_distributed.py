"""Two gloo processes under torchrun (loopback) against one process with the same global batch."""

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from comet_train import synthetic

sys.path.insert(0, str(Path(__file__).resolve().parent))
import ddp_probe  # noqa: E402

MODELS = Path(__file__).resolve().parents[1]
# Dropout off and free bits 0: the teacher-forced KL is then a plain batch mean, which two halves reproduce.
RUN = ["--mlp-width", "32", "--mlp-layers", "4", "--batch", "16", "--steps", "4", "--threads", "1",
       "--val-samples", "16", "--log-every", "1", "--epochs", "50", "--dropout", "0", "--free-bits", "0",
       "--drift-pool", "8", "--drift-steps", "2", "--drift-goal-frac", "0.5", "--drift-life-s", "1e6"]  # fmt: skip


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def torchrun(probe_dir: Path, argv: list[str]) -> list[dict]:
    """Runs the probe on two gloo processes and returns each rank's record."""
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nnodes", "1", "--nproc-per-node", "2",
           "--master-addr", "127.0.0.1", "--master-port", str(free_port()),
           str(Path(ddp_probe.__file__)), str(probe_dir), *argv]  # fmt: skip
    env = dict(os.environ, PYTHONPATH=str(MODELS), OMP_NUM_THREADS="1")
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return [torch.load(probe_dir / f"rank{r}.pt", weights_only=False) for r in range(2)]


def same_weights(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return synthetic.write_dataset(tmp_path_factory.mktemp("ddp") / "data", clips=6, frames=60)


def test_two_processes_train_one_model_and_resume(data, tmp_path):
    args = ["--data", str(data), *RUN]
    single = ddp_probe.run(tmp_path / "single", [*args, "--out", str(tmp_path / "one"), "--max-iters", "2"])
    out = tmp_path / "two"
    ranks = torchrun(tmp_path / "first", [*args, "--out", str(out), "--max-iters", "2"])

    # One model: the same start and, with averaged gradients, the same weights after every step.
    assert same_weights(ranks[0]["start"], ranks[1]["start"]) and same_weights(ranks[0]["start"], single["start"])
    assert same_weights(ranks[0]["model"], ranks[1]["model"])
    assert not same_weights(ranks[0]["model"], ranks[0]["start"])

    # Rank r trains on the r-th half of the batch one process draws: at the first iteration (the same weights)
    # the teacher-forced KL of the two halves averages to the single run's to rounding (1e-7 measured), and the
    # loss agrees to 10 % (2.5 % measured): each rank draws its own latent noise, and the controlled-joint term
    # is a ratio over each rank's goal mask.
    kl = (ranks[0]["kl"][0] + ranks[1]["kl"][0]) / 2
    assert kl == pytest.approx(single["kl"][0], rel=1e-5)
    loss = (ranks[0]["loss"][0] + ranks[1]["loss"][0]) / 2
    assert loss == pytest.approx(single["loss"][0], rel=0.1)
    assert ranks[0]["loss"][0] != ranks[1]["loss"][0]

    # Rank 0 wrote one checkpoint holding the whole pool, each rank's share in rank order.
    ck = torch.load(out / "last.pt", weights_only=False)
    assert same_weights(ck["model"], ranks[0]["model"])
    assert ck["state"]["iter"] == 2 and ck["state"]["transitions"] == 2 * 16 * 4
    assert torch.equal(ck["pool"]["pose"], torch.cat([ranks[0]["pool_last"], ranks[1]["pool_last"]]))
    assert not torch.equal(ranks[0]["pool_first"], ranks[1]["pool_first"])

    # A resume restores every rank: the checkpoint's weights, its pool share, and it runs on in step.
    again = torchrun(tmp_path / "second", [*args, "--out", str(out), "--max-iters", "4", "--resume"])
    for r, rank in enumerate(again):
        assert same_weights(rank["start"], ck["model"])
        assert torch.equal(rank["pool_first"], ck["pool"]["pose"][4 * r : 4 * (r + 1)])
        assert len(rank["loss"]) == 2
    assert same_weights(again[0]["model"], again[1]["model"])
    resumed = torch.load(out / "last.pt", weights_only=False)
    assert resumed["state"]["iter"] == 4 and resumed["state"]["transitions"] == 4 * 16 * 4
    assert same_weights(resumed["model"], again[0]["model"])
    log = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    assert [r["iter"] for r in log] == [2, 4] and all(np.isfinite(r["val_rec"]) for r in log)
    assert json.loads((out / "args.json").read_text())["resume"] is True


def test_a_batch_that_does_not_split_over_the_processes_is_refused():
    from comet_train.distributed import Ranks

    ranks = Ranks("cpu")
    ranks.world, ranks.rank = 3, 1
    assert ranks.share(12) == slice(4, 8)
    with pytest.raises(SystemExit, match="does not split evenly"):
        ranks.share(16)


def test_precision_auto_is_bf16_only_where_the_hardware_multiplies_it(monkeypatch):
    from comet_train import distributed

    cpu, cuda = torch.device("cpu"), torch.device("cuda")
    assert distributed.uses_bf16("bf16", cpu) and not distributed.uses_bf16("fp32", cpu)
    assert distributed.uses_bf16("auto", cuda) and not distributed.uses_bf16("fp32", cuda)
    for native in (False, True):
        monkeypatch.setattr(distributed, "native_bf16_cpu", lambda: native)
        assert distributed.uses_bf16("auto", cpu) is native


def test_bf16_autocast_hands_back_float32_and_leaves_the_weights_alone():
    from comet_train.distributed import autocast_bf16
    from comet_train.model import Comet

    torch.manual_seed(0)
    model = Comet()
    before = {k: v.clone() for k, v in model.state_dict().items()}
    pose, tokens = torch.randn(4, 265), torch.randn(4, 7, 3)
    mask = torch.ones(4, 7)
    model.eval()
    with torch.no_grad():
        reference = model.decoder(pose, tokens, mask, torch.zeros(4, 64))
    autocast_bf16(model.decoder, torch.device("cpu"))
    with torch.no_grad():
        out = model.decoder(pose, tokens, mask, torch.zeros(4, 64))
    assert out.dtype == torch.float32
    # bf16 keeps 8 bits of mantissa: the step agrees with float32 to about a hundredth of the output's spread.
    assert (out - reference).abs().max() < 0.05 * reference.std()
    assert all(torch.equal(before[k], v) for k, v in model.state_dict().items())
