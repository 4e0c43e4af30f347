"""The encoder as a compact file (float16 state dict, about 2.3 MB), so that a fine-tune from the shipped model
needs no warm-up: `comet.onnx` carries the decoder, this file the encoder that was trained with it.

    python -m comet_train.encoder_file --checkpoint CKPT/last.pt --out models/encoder.pt
    python -m comet_train.from_onnx --onnx models/comet.onnx --encoder models/encoder.pt --out CKPT
"""

import argparse
from pathlib import Path

import torch

FORMAT = "comet-encoder-fp16-v1"


def save(checkpoint: dict, out: Path) -> int:
    """Writes the checkpoint's encoder weights as float16; returns the parameter count."""
    enc = {k[len("encoder.") :]: v.detach().to(torch.float16).cpu() for k, v in checkpoint["model"].items() if k.startswith("encoder.")}
    if not enc:
        raise ValueError("the checkpoint has no encoder weights")
    torch.save({"format": FORMAT, "cfg": checkpoint.get("cfg"), "encoder": enc}, out)
    return sum(v.numel() for v in enc.values())


def load(path: Path, encoder: torch.nn.Module, cfg: dict | None = None) -> None:
    """Loads a file written by `save` into `encoder` (float32), checking the format and the architecture."""
    try:
        data = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as e:  # torch raises pickle, zip and runtime errors alike for a file of another kind
        raise ValueError(f"{path} is not a {FORMAT} file ({e})") from e
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"{path} is not a {FORMAT} file")
    if cfg is not None and data.get("cfg") is not None and data["cfg"] != cfg:
        raise ValueError(f"{path} was trained with another architecture: {data['cfg']} vs {cfg}")
    own = encoder.state_dict()
    weights = data["encoder"]
    if set(weights) != set(own) or any(weights[k].shape != own[k].shape for k in own):
        raise ValueError(f"{path}: its tensors do not match the encoder's names and shapes")
    encoder.load_state_dict({k: v.float() for k, v in weights.items()})


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", required=True, type=Path, help="a training checkpoint (last.pt, or an averaged one)")
    p.add_argument("--out", required=True, type=Path)
    a = p.parse_args(argv)
    try:
        n = save(torch.load(a.checkpoint, map_location="cpu", weights_only=False), a.out)
    except (OSError, ValueError, KeyError) as e:
        raise SystemExit(f"cannot write the encoder: {e}") from e
    print(f"wrote {a.out}: {n} encoder parameters as float16")


if __name__ == "__main__":
    main()
