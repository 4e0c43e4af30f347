"""Autoregressive generation with the decoder alone (the runtime loop of Algorithm 1 without feedback)."""

import torch

from . import features as F


@torch.no_grad()
def rollout(decoder, stats, pose, root, goals, goal_mask, steps: int, gen: torch.Generator, step_fn=None, record=False):
    """Runs `steps` transitions from pose [B,265] / root [B,3] toward world goals [B,6,3] with goal_mask [B,6]
    (a callable `goal_mask(step)` may switch goals over time). z ~ N(0, I) from `gen` every step.

    `step_fn(pose_std, intention, mask, z) -> delta_std` replaces the torch decoder (e.g. onnxruntime).
    Returns per-step world positions [T+1,B,22,3], roots [T+1,B,3], poses [T+1,B,265] and, with `record`, the
    decoder inputs/outputs of every step.
    """
    positions = [F.world_positions(pose, root)]
    roots, poses, steps_log = [root], [pose], []
    for i in range(steps):
        m = goal_mask(i) if callable(goal_mask) else goal_mask
        tokens, mask = F.intention(positions[-1], root, goals, m)
        z = torch.randn(pose.shape[0], 64, generator=gen)
        pose_s = stats.pose(pose)
        delta_s = step_fn(pose_s, tokens, mask, z) if step_fn else decoder(pose_s, tokens, mask, z)
        if record:
            steps_log.append({"pose": pose_s, "intention": tokens, "mask": mask, "z": z, "delta": delta_s})
        pose, root, pos = F.apply_delta(pose, root, stats.delta_raw(delta_s))
        positions.append(pos)
        roots.append(root)
        poses.append(pose)
    return torch.stack(positions), torch.stack(roots), torch.stack(poses), steps_log
