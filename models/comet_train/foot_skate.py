"""Foot skate (NOTES.md) of the decoder's own step: from the data's walking poses, does one goal-free step keep
the lowest foot where it is? The naturalness report (`wasm/src/eval/naturalness.rs`) measures the same rule on
whole generated runs."""

import numpy as np
import torch

from . import features as F


FOOT_SKATE_M_PER_FRAME = 0.00667
"""NOTES.md's foot skate at 30 fps: the lowest foot joint sliding further than this in a frame."""
WALKING_M_PER_S = (0.9, 1.4)
"""The pelvis speed band of the naturalness report's walking foot skate (`wasm/src/eval/naturalness.rs`)."""


def walking_rows(ds, split: str, samples: int = 4096, seed: int = 0, band=WALKING_M_PER_S) -> torch.Tensor:
    """Up to `samples` rows of `split` (seeded) whose next frame is in the same window and whose pelvis moves
    at a speed within `band` (m/s) from the row to the next."""
    starts, _ = ds.starts(split, 1)
    rows = torch.from_numpy(starts)
    step = ds.positions[rows + 1, 0, :2].cpu() - ds.positions[rows, 0, :2].cpu()
    speed = torch.linalg.vector_norm(step, dim=-1) * 30.0
    rows = rows[(speed >= band[0]) & (speed < band[1])]
    if len(rows) > samples:
        pick = np.random.default_rng(seed).choice(len(rows), size=samples, replace=False)
        rows = rows[torch.from_numpy(np.sort(pick))]
    return rows


def lowest_foot_skate(prev_pos: torch.Tensor, pos: torch.Tensor) -> tuple[float, float]:
    """NOTES.md's foot skate over a batch of transitions prev_pos → pos ([B,22,3], world): the share whose
    lowest foot joint (lowest in `prev_pos`) slides further than `FOOT_SKATE_M_PER_FRAME`, and the median
    slide in cm."""
    lowest = torch.tensor(F.FOOT_JOINTS, device=pos.device)[prev_pos[:, F.FOOT_JOINTS, 2].argmin(-1)]
    b = torch.arange(len(lowest), device=pos.device)
    slide = torch.linalg.vector_norm(pos[b, lowest, :2] - prev_pos[b, lowest, :2], dim=-1)
    return float((slide > FOOT_SKATE_M_PER_FRAME).float().mean()), float(slide.median() * 100.0)


def one_step_foot_skate(decoder, ds, rows: torch.Tensor, seed: int = 0) -> dict:
    """Foot skate of one goal-free decoder step from the data's own poses at `rows`, beside the data's next
    frame: with z from the prior and with z = 0. A decoder that slides here slides in every rollout, whatever
    the guidance, the feedback or the drift do on top of it."""
    if len(rows) == 0:
        return {"rows": 0}
    st = ds.stats
    pose, root, here, there = ds.poses[rows], ds.roots[rows], ds.positions[rows], ds.positions[rows + 1]
    no_goals = torch.zeros(len(rows), 6, 3, device=pose.device)
    tokens, mask = F.intention(here, root, no_goals, torch.zeros(len(rows), 6, device=pose.device))
    gen = torch.Generator(device=pose.device).manual_seed(seed)
    data_share, data_cm = lowest_foot_skate(here, there)
    out = {"rows": int(len(rows)), "data": data_share, "data_slide_cm_median": data_cm}
    with torch.no_grad():
        for name, scale in (("prior_z", 1.0), ("zero_z", 0.0)):
            z = torch.randn(len(rows), decoder.z_embed.in_features, generator=gen, device=pose.device) * scale
            _, _, pos = F.apply_delta(pose, root, st.delta_raw(decoder(st.pose(pose), tokens, mask, z)))
            share, cm = lowest_foot_skate(here, pos)
            foot_err = torch.linalg.vector_norm(pos[:, F.FOOT_JOINTS] - there[:, F.FOOT_JOINTS], dim=-1)
            out[name] = share
            out[f"{name}_slide_cm_median"] = cm
            out[f"{name}_foot_error_cm_mean"] = float(foot_err.mean() * 100.0)
    return out
