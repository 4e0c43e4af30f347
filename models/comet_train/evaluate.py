"""Evaluation of a trained model: a long goal-free rollout (stability), pelvis goal reaching (3 m, 8 s) and the
foot skate of one decoder step from the data's walking poses."""

import argparse
import json
import math
from pathlib import Path

import numpy as np
import torch

from . import features as F
from .data import Dataset
from .export import load_model
from .foot_skate import one_step_foot_skate, walking_rows
from .rollout import Feedback, rollout
from .verify import held_out_start


# A pose no person stands or walks in (as wasm/tests/long_generation.rs): the head under 1 m or an ankle over
# 0.7 m (the training data's extremes: 1.06 m, 0.1 % quantile, and 0.64 m, the maximum).
HEAD_MIN_M = 1.0
ANKLE_MAX_M = 0.7
HEAD, ANKLES = F.JOINT_NAMES.index("head"), [F.JOINT_NAMES.index("left_ankle"), F.JOINT_NAMES.index("right_ankle")]


def off_body_share(pos: torch.Tensor) -> float:
    """Share of the frames of pos [..., 22, 3] whose body leaves the heights a standing or walking person
    reaches: one foot can be down while the other leg is raised above the pelvis, which the floor misses."""
    off = (pos[..., HEAD, 2] < HEAD_MIN_M) | (pos[..., ANKLES, 2] > ANKLE_MAX_M).any(-1)
    return float(off.float().mean())


def free_rollout(decoder, ds, row, seconds, trials, seed, rgf=None):
    """`trials` goal-free rollouts of `seconds` from one held-out pose: finiteness, heights, floor contact."""
    steps = int(seconds * 30)
    pose = ds.poses[row : row + 1].repeat(trials, 1)
    root = ds.roots[row : row + 1].repeat(trials, 1)
    goals = torch.zeros(trials, 6, 3)
    mask = torch.zeros(trials, 6)
    gen = torch.Generator().manual_seed(seed)
    pos, roots, poses, _ = rollout(decoder, ds.stats, pose, root, goals, mask, steps, gen, rgf=rgf)
    train_rows = torch.from_numpy(ds.rows("train"))
    h_train = ds.poses[train_rows, F.POSE_HEIGHT]
    heights = poses[..., F.POSE_HEIGHT]
    feet_z = pos[:, :, F.FOOT_JOINTS, 2].amin(-1)  # [T+1, B]
    lowest = pos[..., 2].amin(-1)
    travel = torch.linalg.vector_norm(roots[-1, :, :2] - roots[0, :, :2], dim=-1)
    finite = bool(torch.isfinite(poses).all())
    lo, hi = float(h_train.min()), float(h_train.max())
    return {
        "seconds": seconds,
        "trials": trials,
        "finite": finite,
        "pelvis_height_m": [float(heights.min()), float(heights.max())],
        "training_pelvis_height_m": [lo, hi],
        "pelvis_height_in_training_range": bool(heights.min() >= lo - 0.02 and heights.max() <= hi + 0.02),
        "lowest_foot_z_m": float(feet_z.min()),
        "mean_lowest_joint_z_m": float(lowest.mean()),
        "feet_above_floor": bool(feet_z.min() > -0.05),
        # As the 10-minute run counts it: the lowest foot joint within 5 cm under and 15 cm over the floor.
        "grounded_share": float(((feet_z >= -0.05) & (feet_z <= 0.15)).float().mean()),
        "off_body_share": off_body_share(pos),
        "distance_travelled_m": [float(travel.min()), float(travel.max())],
    }


def goal_reaching(decoder, ds, row, trials, seed, distance=3.0, seconds=8.0, radius=0.2, rgf=None, guidance=(0, 0)):
    """Pelvis goal `distance` away in a random direction (at the start pelvis height); success = within
    `radius` (3D) at any frame of `seconds`. `guidance`: intention guidance weights (rollout.guided)."""
    rng = np.random.default_rng(seed)
    pose = ds.poses[row : row + 1].repeat(trials, 1)
    root = ds.roots[row : row + 1].repeat(trials, 1)
    angles = torch.from_numpy(rng.uniform(-math.pi, math.pi, trials).astype(np.float32))
    goals = torch.zeros(trials, 6, 3)
    goals[:, 0, 0] = root[:, 0] + distance * torch.cos(angles)
    goals[:, 0, 1] = root[:, 1] + distance * torch.sin(angles)
    goals[:, 0, 2] = pose[:, F.POSE_HEIGHT]
    mask = torch.zeros(trials, 6)
    mask[:, 0] = 1.0
    gen = torch.Generator().manual_seed(seed)
    pos, _, poses, _ = rollout(
        decoder, ds.stats, pose, root, goals, mask, int(seconds * 30), gen, rgf=rgf, guidance=guidance
    )
    d3 = torch.linalg.vector_norm(pos[:, :, 0] - goals[:, 0], dim=-1).amin(0)
    dxy = torch.linalg.vector_norm(pos[:, :, 0, :2] - goals[:, 0, :2], dim=-1).amin(0)
    return {
        "trials": trials,
        "guidance": list(guidance),
        "distance_m": distance,
        "seconds": seconds,
        "radius_m": radius,
        "success_rate": float((d3 < radius).float().mean()),
        "success_rate_xy": float((dxy < radius).float().mean()),
        "min_distance_m_median": float(d3.median()),
        "min_distance_m_mean": float(d3.mean()),
        "finite": bool(torch.isfinite(poses).all()),
        "off_body_share": off_body_share(pos),
    }


def main(argv=None):
    p = argparse.ArgumentParser(description="Evaluate a checkpoint: 60-s free rollout and 3-m pelvis goals.")
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--data", required=True)
    p.add_argument("--out", default="models/evaluation.json")
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--free-trials", type=int, default=8)
    p.add_argument("--goal-trials", type=int, default=50)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--gmm", default="", help="RGF reference (rgf-walk-gmm.json): also evaluate with feedback")
    p.add_argument("--alpha", type=float, default=0.01)
    p.add_argument(
        "--guidance",
        type=float,
        nargs=2,
        default=(7.0, 0.5),
        metavar=("TRAJECTORY", "POSE"),
        help="intention guidance weights of the runtime's default (engine.rs DEFAULT_GUIDANCE); goal reaching is "
        "reported with them and without (0 0)",
    )
    a = p.parse_args(argv)
    torch.set_num_threads(a.threads)
    model, _ = load_model(Path(a.checkpoint))
    ds = Dataset(a.data)
    row = held_out_start(ds)
    result = {
        "initial_row": row,
        "free_rollout": free_rollout(model.decoder, ds, row, a.seconds, a.free_trials, a.seed),
        "pelvis_goal": goal_reaching(model.decoder, ds, row, a.goal_trials, a.seed),
        "one_step_foot_skate": one_step_foot_skate(model.decoder, ds, walking_rows(ds, "test"), a.seed),
    }
    guidance = tuple(a.guidance)
    if any(guidance):
        result["pelvis_goal_guided"] = goal_reaching(model.decoder, ds, row, a.goal_trials, a.seed, guidance=guidance)
    if a.gmm:
        rgf = Feedback(json.loads(Path(a.gmm).read_text()), a.alpha)
        result["rgf"] = {"alpha": a.alpha, "stop_m": rgf.stop_m}
        result["free_rollout_rgf"] = free_rollout(model.decoder, ds, row, a.seconds, a.free_trials, a.seed, rgf)
        result["pelvis_goal_rgf"] = goal_reaching(model.decoder, ds, row, a.goal_trials, a.seed, rgf=rgf)
        if any(guidance):
            result["pelvis_goal_rgf_guided"] = goal_reaching(
                model.decoder, ds, row, a.goal_trials, a.seed, rgf=rgf, guidance=guidance
            )
    Path(a.out).write_text(json.dumps(result, indent=1))
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
