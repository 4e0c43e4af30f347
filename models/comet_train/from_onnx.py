"""A training checkpoint from a shipped model file (models/FORMAT.md, "Model file"): fine-tune without the run.

The exported ONNX file holds the decoder step only, with every parameter as an initializer named as in PyTorch
(`export.rename_initializers`), and `comet.json` beside it holds the architecture. This rebuilds a `last.pt` that
`train --resume` continues: the decoder exactly as shipped (its pose-MLP weights already bfloat16 values), a freshly
initialised encoder (the file does not carry it), a fresh optimiser, and the training clock of `comet.json`.

    python -m comet_train.from_onnx --onnx models/comet.onnx --out CKPT

The encoder must then learn to explain the data to the fixed decoder before the decoder may move:
`train --resume --encoder-warmup-minutes M` trains only the encoder for its first M minutes.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import onnx
import torch
from onnx import numpy_helper

from . import encoder_file
from .data import STATS_KEYS
from .model import DEFAULT_CONFIG, Comet


class ModelFileError(ValueError):
    """The ONNX file or its comet.json does not describe a decoder this trainer can rebuild."""


def model_config(meta: dict) -> dict:
    """The model configuration recorded in comet.json's `architecture` (only the keys the model takes)."""
    arch = meta.get("architecture")
    if not isinstance(arch, dict):
        raise ModelFileError("comet.json has no architecture")
    missing = [k for k in DEFAULT_CONFIG if k not in arch]
    if missing:
        raise ModelFileError(f"comet.json's architecture lacks {missing}")
    return {k: arch[k] for k in DEFAULT_CONFIG}


def decoder_weights(onnx_path: Path, model: Comet) -> dict[str, torch.Tensor]:
    """The decoder's parameters and buffers read from the ONNX initializers of the same names, shape-checked."""
    try:
        graph = onnx.load(str(onnx_path)).graph
    except Exception as e:  # protobuf's DecodeError and friends: not an ONNX file
        raise ModelFileError(f"{onnx_path} is not an ONNX model: {e}") from e
    inits = {i.name: i for i in graph.initializer}
    weights, problems = {}, []
    for name, t in model.decoder.state_dict().items():
        init = inits.get(name)
        if init is None:
            problems.append(f"{name}: no initializer")
            continue
        arr = numpy_helper.to_array(init)
        if tuple(arr.shape) != tuple(t.shape):
            problems.append(f"{name}: shape {tuple(arr.shape)}, expected {tuple(t.shape)}")
            continue
        weights[name] = torch.from_numpy(arr.copy()).to(t.dtype)
    if problems:
        raise ModelFileError(f"{onnx_path} does not match the architecture: " + "; ".join(problems[:5]))
    return weights


def checkpoint(onnx_path: Path, meta: dict, seed: int = 0, encoder: Path | None = None) -> dict:
    """A `last.pt` dictionary: the file's decoder, the encoder of `encoder` (an `encoder_file`) or a fresh one
    (seeded), Adam's empty state."""
    torch.manual_seed(seed)
    model = Comet(model_config(meta))
    model.decoder.load_state_dict(decoder_weights(onnx_path, model))
    if encoder is not None:
        encoder_file.load(encoder, model.encoder, model.cfg)
    opt = torch.optim.Adam(model.parameters())  # train sets the learning rate every iteration
    training = meta.get("training") or {}
    state = {
        "iter": int(training.get("iterations") or 0),
        "transitions": int(training.get("transitions") or 0),
        "seconds": 60.0 * float(training.get("minutes") or 0.0),
        "history": [],
        "from_model_file": {"onnx": onnx_path.name, "minutes": training.get("minutes")},
    }
    # The model file's standardisation goes with its weights (train keeps it on resume).
    stats = meta.get("stats", {})
    ck = {"model": model.state_dict(), "opt": opt.state_dict(), "state": state, "cfg": model.cfg}
    if all(k in stats for k in STATS_KEYS):
        ck["stats"] = {k: stats[k] for k in STATS_KEYS + ("delta_constant",) if k in stats}
    return ck


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--onnx", required=True, type=Path, help="the exported decoder (comet.json beside it)")
    p.add_argument("--meta", type=Path, help="its metadata; default: comet.json beside the ONNX file")
    p.add_argument("--out", required=True, type=Path, help="the run folder to write last.pt into")
    p.add_argument("--seed", type=int, default=0, help="seeds the fresh encoder")
    p.add_argument("--encoder", type=Path, help="the encoder trained with this decoder (python -m comet_train.encoder_file); no warm-up needed")
    a = p.parse_args(argv)
    meta_path = a.meta or a.onnx.parent / "comet.json"
    if (a.out / "last.pt").exists():
        raise SystemExit(f"{a.out / 'last.pt'} exists; refusing to overwrite a run")
    try:
        meta = json.loads(meta_path.read_text())
        ck = checkpoint(a.onnx, meta, a.seed, a.encoder)
    except (OSError, json.JSONDecodeError, ModelFileError, ValueError) as e:
        raise SystemExit(f"cannot rebuild a checkpoint: {e}") from e
    a.out.mkdir(parents=True, exist_ok=True)
    torch.save(ck, a.out / "last.pt")
    which = f"the encoder of {a.encoder}" if a.encoder else "a fresh encoder"
    print(f"wrote {a.out / 'last.pt'}: the decoder of {a.onnx}, {which}, at {ck['state']['seconds'] / 60:.1f} training minutes")


if __name__ == "__main__":
    main()
