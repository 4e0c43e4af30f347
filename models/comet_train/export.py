"""Export of the decoder step to ONNX (opset 20) and of its metadata to comet.json (models/FORMAT.md, "Model file")."""

import argparse
import json
from pathlib import Path

import numpy as np
import onnx
from onnx import helper, numpy_helper
import torch

from . import features as F
from .data import constant_delta_channels
from .model import Comet, decoder_flops_per_frame, parameter_count

OPSET = 20
LICENCE = (
    "Derived from CC BY-NC 4.0 data (Bandai-Namco Research Motion Dataset, Kobayashi et al. 2023) and the CMU "
    "Graphics Lab Motion Capture Database. Non-commercial use only (CC BY-NC 4.0). The data used in this project "
    "was obtained from mocap.cs.cmu.edu. The database was created with funding from NSF EIA-0196217."
)

LAYER_ORDER = [
    "x_pose = pose_mlp.input(pose)  # Linear: y = x @ W^T + b, W [out, in]",
    "for i in 0..mlp_layers/2-1: h = pose_mlp.blocks.i.norm(x_pose); h = gelu(pose_mlp.blocks.i.fc1(h)); "
    "x_pose = x_pose + pose_mlp.blocks.i.fc2(h)  # exact erf GELU; dropout is identity at inference",
    "e_pose = pose_mlp.output(pose_mlp.norm(x_pose))  # [B, d_model]",
    "t_z = z_embed(z); t_i = transformer.intention(intention)  # [B, d], [B, 7, d]",
    "X = concat([t_z, e_pose, t_i], tokens) + slot_encoding  # [B, 9, d], slot_encoding [9, d] below",
    "key_bias = (concat([1, 1, mask]) - 1) * 1e9  # [B, 9]: inactive intention tokens are hidden as keys",
    "for l in 0..transformer_layers: N = transformer.layers.l.norm1(X); "
    "Q = transformer.layers.l.attn.q(N) (only row 0 when l is the last layer); K = ...attn.k(N); V = ...attn.v(N); "
    "split d into heads (head h = channels h*d/heads .. (h+1)*d/heads); "
    "A = softmax(Q K^T / sqrt(d/heads) + key_bias) per head; H = X (row 0 only in the last layer) + "
    "attn.out(concat_heads(A V)); X = H + ffn2(gelu(ffn1(norm2(H))))",
    "delta = head(transformer.norm(X[:, 0]))  # [B, 136] standardised",
]


class DecoderStep(torch.nn.Module):
    def __init__(self, decoder):
        super().__init__()
        self.decoder = decoder

    def forward(self, pose, intention, mask, z):
        return self.decoder(pose, intention, mask, z)


def round_pose_mlp_to_bf16(model: Comet) -> Comet:
    """Rounds the decoder's pose-MLP weight matrices to bfloat16 values (kept as float32), in place.

    The shipped model is this rounded one (FORMAT.md, "Model file"): the MLP holds 90 % of the decoder's
    weights and at batch 1 every one is read once per frame, so the runtime stores these as 16-bit and streams
    half the bytes, computing exactly what onnxruntime computes from the same file. Biases, norms and the
    Transformer stay float32; the rounding moves δ by about 1e-3 standardised units."""
    with torch.no_grad():
        for name, p in model.decoder.pose_mlp.named_parameters():
            if name.endswith("weight") and p.dim() == 2:
                p.copy_(p.to(torch.bfloat16).to(torch.float32))
    return model


def load_model(checkpoint: Path, bf16_mlp: bool = True) -> Comet:
    """The checkpoint's model in eval mode; with `bf16_mlp` (the default) as it is shipped."""
    ck = torch.load(checkpoint, map_location="cpu", weights_only=False)
    model = Comet(ck["cfg"])
    model.load_state_dict(ck["model"])
    model.eval()
    if bf16_mlp:
        round_pose_mlp_to_bf16(model)
    return model, ck


def export_onnx(decoder, path: Path):
    """Exports with plain nodes and renames every initializer that holds a parameter to its PyTorch name."""
    decoder.eval()
    b = 2
    args = (torch.zeros(b, F.POSE_DIM), torch.zeros(b, 7, 3), torch.ones(b, 7), torch.zeros(b, 64))
    batch = torch.export.Dim("batch", min=1, max=4096)
    prog = torch.onnx.export(
        DecoderStep(decoder).eval(),
        args,
        input_names=["pose", "intention", "mask", "z"],
        output_names=["delta"],
        opset_version=OPSET,
        dynamo=True,
        dynamic_shapes={"pose": {0: batch}, "intention": {0: batch}, "mask": {0: batch}, "z": {0: batch}},
        optimize=False,
        verbose=False,
    )
    optimize_keeping_weights(prog.model)
    prog.save(str(path), external_data=False)
    m = onnx.load(str(path))
    rename_initializers(m, decoder)
    strip_debug_metadata(m)
    onnx.checker.check_model(m)
    onnx.save(m, str(path))
    return m


def optimize_keeping_weights(model) -> None:
    """onnxscript's default optimisation without the two steps that would hide weights from a runtime reading
    initializers by name: folding `Transpose(W)` into an anonymous constant, and merging equal initializers
    (e.g. untrained LayerNorm weights)."""
    import onnx_ir as ir
    from onnx_ir.passes import common
    from onnxscript import rewriter
    from onnxscript.optimizer import _constant_folding

    keep = lambda node: False if node.op_type == "Transpose" else None  # noqa: E731
    passes = ir.passes.Sequential(
        common.InlinePass(),
        ir.passes.PassManager(
            [
                _constant_folding.FoldConstantsPass(
                    shape_inference=True, input_size_limit=8192, output_size_limit=262144, should_fold=keep
                ),
                rewriter.RewritePass(rewriter._DEFAULT_REWRITE_RULES),
                common.RemoveUnusedNodesPass(),
                common.RemoveUnusedFunctionsPass(),
                common.RemoveUnusedOpsetsPass(),
            ],
            steps=2,
            early_stop=True,
        ),
        common.RemoveUnusedNodesPass(),
        common.LiftConstantsToInitializersPass(lift_all_constants=True, size_limit=0),
        common.CommonSubexpressionEliminationPass(),
        common.OutputFixPass(),
        common.NameFixPass(),
    )
    passes(model)


def strip_debug_metadata(m):
    """Drops the exporter's per-node debug metadata (stack traces naming source files on the exporting
    machine) and doc strings; the graph and weights are untouched."""
    for node in m.graph.node:
        del node.metadata_props[:]
        node.doc_string = ""
    for value in list(m.graph.input) + list(m.graph.output) + list(m.graph.value_info):
        del value.metadata_props[:]
        value.doc_string = ""
    for function in m.functions:
        for node in function.node:
            del node.metadata_props[:]
            node.doc_string = ""
    m.graph.doc_string = ""
    m.doc_string = ""


def rename_initializers(m, decoder):
    """Initializer names = PyTorch names (`pose_mlp.input.weight`; Linear weights [out, in] as in PyTorch).

    The exporter names initializers after the parameters (prefixed `decoder.`, stripped here), but its optimiser
    folds `Transpose(W)` into anonymous constants; those are put back as the named parameter followed by a
    Transpose node (which runtimes fold at load time). Fails if a parameter cannot be found by name.
    """
    tensors = {n: p.detach().numpy() for n, p in decoder.named_parameters()}
    tensors.update({n: b.detach().numpy() for n, b in decoder.named_buffers()})
    g = m.graph
    rename = {}
    for init in g.initializer:
        name = init.name[len("decoder.") :] if init.name.startswith("decoder.") else init.name
        if name in tensors and name != init.name:
            rename[init.name] = name
    for init in g.initializer:
        if init.name in rename:
            init.name = rename[init.name]
    for node in g.node:
        for i, x in enumerate(node.input):
            if x in rename:
                node.input[i] = rename[x]
    present = {i.name for i in g.initializer}
    transposes, keep = [], []
    for init in g.initializer:
        if init.name in tensors:
            keep.append(init)
            continue
        arr = numpy_helper.to_array(init)
        source = next(
            (n for n, t in tensors.items() if t.ndim == 2 and arr.shape == t.T.shape and np.array_equal(arr, t.T)), None
        )
        if source is None:
            keep.append(init)
            continue
        if source not in present:
            keep.append(numpy_helper.from_array(tensors[source], source))
            present.add(source)
        transposes.append(helper.make_node("Transpose", [source], [init.name], perm=[1, 0], name=f"{source}.T"))
    del g.initializer[:]
    g.initializer.extend(keep)
    for node in reversed(transposes):
        g.node.insert(0, node)
    missing = [n for n, _ in decoder.named_parameters() if n not in present]
    if missing:
        raise RuntimeError(f"parameters without a named initializer: {missing}")


def metadata(model: Comet, stats: dict, training: dict) -> dict:
    cfg = model.cfg
    return {
        "format": "comet-decoder-step",
        "feature_layout_version": F.FEATURE_LAYOUT_VERSION,
        "fps": 30,
        "opset": OPSET,
        "inputs": {
            "pose": [-1, F.POSE_DIM],
            "intention": [-1, F.INTENTION_TOKENS, 3],
            "mask": [-1, F.INTENTION_TOKENS],
            "z": [-1, cfg["latent_dim"]],
        },
        "outputs": {"delta": [-1, F.DELTA_DIM]},
        "intention_tokens": [F.JOINT_NAMES[j] for j in F.CONTROLLABLE_JOINTS] + ["orientation"],
        "architecture": {
            **{k: cfg[k] for k in sorted(cfg)},
            "token_slots": ["z", "pose", *[F.JOINT_NAMES[j] for j in F.CONTROLLABLE_JOINTS], "orientation"],
            "norm": "pre-norm LayerNorm, eps 1e-5",
            "activation": "gelu (exact, erf)",
            "attention_mask_bias": -1e9,
            "decoder_parameters": parameter_count(model.decoder),
            "decoder_flops_per_frame": decoder_flops_per_frame(cfg),
            "pose_mlp_weights": "bfloat16 values stored as float32",
        },
        "layer_order": LAYER_ORDER,
        "slot_encoding": [[round(float(v), 8) for v in row] for row in model.decoder.transformer.slot_encoding],
        "stats": {
            **{k: stats[k] for k in ("pose_mean", "pose_std", "delta_mean", "delta_std")},
            "delta_constant": constant_delta_channels(stats),
        },
        "training": training,
        "licence": LICENCE,
    }


def main(argv=None):
    p = argparse.ArgumentParser(description="Export the decoder step to ONNX and write comet.json beside it.")
    p.add_argument("--checkpoint", required=True, help="last.pt written by train")
    p.add_argument("--data", required=True, help="the dataset folder (stats.json, manifest.json)")
    p.add_argument("--out", default="models/comet.onnx")
    a = p.parse_args(argv)
    model, ck = load_model(Path(a.checkpoint))
    out = Path(a.out)
    export_onnx(model.decoder, out)
    data = Path(a.data)
    # The standardisation the weights were trained with: the checkpoint's, else (older checkpoints) the data's.
    stats = {**json.loads((data / "stats.json").read_text()), **ck.get("stats", {})}
    training = training_summary(ck, data)
    (out.parent / "comet.json").write_text(json.dumps(metadata(model, stats, training), indent=1))
    print(f"wrote {out} and {out.parent / 'comet.json'}")


def training_summary(ck: dict, data: Path) -> dict:
    st = ck.get("state", {})
    hist = st.get("history", [])
    manifest = data / "manifest.json"
    minutes = None
    if manifest.exists():
        minutes = find_minutes(json.loads(manifest.read_text()))
    rows = np.load(data / "poses.npy", mmap_mode="r").shape[0]
    return {
        "iterations": st.get("iter"),
        "transitions": st.get("transitions"),
        "minutes": round(st.get("seconds", 0.0) / 60, 1),
        "epochs": hist[-1]["epoch"] if hist else None,
        # The shipped weights' validation: an average's own (comet_train.average --data) where it has one.
        "final_validation": st.get("averaged_validation") or (hist[-1] if hist else None),
        "data_minutes": minutes,
        "data_rows": int(rows),
        # comet_train.average: the weights are the mean of these snapshots (training minutes); without
        # --data the validation above is the last snapshot's, and says so.
        **({"averaged_snapshots": st["averaged"]} if st.get("averaged") else {}),
        **({"validation_of": "last snapshot"} if st.get("averaged") and not st.get("averaged_validation") else {}),
    }


def find_minutes(manifest: dict):
    """Minutes kept in total and per split (manifest `minutes_per_split`), and per source."""
    per_split = manifest.get("minutes_per_split")
    if not isinstance(per_split, dict):
        return None
    sources = {k: round(v.get("kept_minutes", 0.0), 2) for k, v in manifest.get("per_source", {}).items()}
    return {
        "total": round(sum(per_split.values()), 2),
        "per_split": {k: round(v, 2) for k, v in per_split.items()},
        "per_source": sources,
    }


if __name__ == "__main__":
    main()
