"""Autoregressive generation with the decoder alone (the runtime loop of Algorithm 1 without feedback)."""

import torch

from . import features as F
from .model import Decoder


# δ channels of the root's trajectory (pelvis XY step, turn): the runtime's `TRAJECTORY_CHANNELS`.
TRAJECTORY_CHANNELS = 3


def guided(step, pose_s, tokens, mask, z, guidance):
    """Intention guidance, as the runtime's `Model::predict_guided`: δ = δ(I) + w·(δ(I) − δ(∅)), with
    w = guidance[0] on the trajectory channels and guidance[1] on the rest; rows without an active token and
    w = (0, 0) are the plain step."""
    w_path, w_pose = guidance
    with_goal = (mask > 0.5).any(-1)
    if (w_path == 0 and w_pose == 0) or not with_goal.any():
        return step(pose_s, tokens, mask, z)
    # The goal-free pass only for the rows it changes (as the runtime, which skips it without a goal); a torch
    # decoder shares the pose MLP between the two passes, as the runtime does.
    rows = with_goal.nonzero(as_tuple=True)[0]
    free_in = (torch.zeros_like(tokens[rows]), torch.zeros_like(mask[rows]), z[rows])
    if isinstance(step, Decoder):
        embedding = step.pose_mlp(pose_s)
        cond = step.from_embedding(embedding, tokens, mask, z)
        free = step.from_embedding(embedding[rows], *free_in)
    else:
        cond = step(pose_s, tokens, mask, z)
        free = step(pose_s[rows], *free_in)
    w = torch.full((cond.shape[-1],), float(w_pose), dtype=cond.dtype, device=cond.device)
    w[:TRAJECTORY_CHANNELS] = float(w_path)
    return cond.index_put((rows,), cond[rows] + w * (cond[rows] - free))


@torch.no_grad()
def rollout(
    decoder,
    stats,
    pose,
    root,
    goals,
    goal_mask,
    steps: int,
    gen: torch.Generator,
    step_fn=None,
    record=False,
    rgf=None,
    guidance=(0.0, 0.0),
):
    """Runs `steps` transitions from pose [B,265] / root [B,3] toward world goals [B,6,3] with goal_mask [B,6]
    (a callable `goal_mask(step)` may switch goals over time). z ~ N(0, I) from `gen` every step.

    `step_fn(pose_std, intention, mask, z) -> delta_std` replaces the torch decoder (e.g. onnxruntime).
    `rgf` (a `Feedback`) applies Reference-Guided Feedback after each update. `guidance` = (w trajectory,
    w pose) of `guided` (the default (0, 0) is the paper's plain step).
    Returns per-step world positions [T+1,B,22,3], roots [T+1,B,3], poses [T+1,B,265] and, with `record`, the
    decoder inputs/outputs of every step.
    """
    positions = [F.world_positions(pose, root)]
    roots, poses, steps_log = [root], [pose], []
    active = torch.ones(pose.shape[0], dtype=torch.bool)
    for i in range(steps):
        m = goal_mask(i) if callable(goal_mask) else goal_mask
        tokens, mask = F.intention(positions[-1], root, goals, m)
        z = torch.randn(pose.shape[0], 64, generator=gen)
        pose_s = stats.pose(pose)
        delta_s = guided(step_fn or decoder, pose_s, tokens, mask, z, guidance)
        if record:
            steps_log.append({"pose": pose_s, "intention": tokens, "mask": mask, "z": z, "delta": delta_s})
        delta = stats.delta_raw(delta_s)
        next_pose, next_root, pos = F.apply_delta(pose, root, delta)
        if rgf is not None:
            delta, active = rgf.correct(delta, next_pose, next_root, goals, m, active)
            next_pose, next_root, pos = F.apply_delta(pose, root, delta)
        pose, root = next_pose, next_root
        positions.append(pos)
        roots.append(root)
        poses.append(pose)
    return torch.stack(positions), torch.stack(roots), torch.stack(poses), steps_log


class Feedback:
    """Reference-Guided Feedback (Algorithm 1, lines 6-13): f = p[0:133] is pulled toward the mean of the
    Mahalanobis-nearest GMM component, f += alpha (mu_k* - f); stops for good once the pelvis XY is within
    `stop_m` of the mean XY of the active goals, and a row without goals is not pulled (the runtime's
    `feedback.rs`: a walking prior only walks a goal-free character off). The correction is added to δ's f
    channels and the update re-run from the previous state (so velocities stay relative to the previous frame)."""

    def __init__(self, gmm: dict, alpha: float = 0.01, stop_m: float = 1.0, dtype=torch.float64, device=None):
        self.means = torch.tensor(gmm["means"], dtype=torch.float64)
        cov = torch.tensor(gmm["covariances"], dtype=torch.float64)
        chol = torch.linalg.cholesky(cov)
        eye = torch.eye(cov.shape[-1], dtype=torch.float64).expand_as(cov)
        self.whiten = torch.linalg.solve_triangular(chol, eye, upper=False)  # C^-1: |C^-1 (f - mu)| = Mahalanobis
        # The factors are computed in float64; training runs them in float32 for speed.
        self.means, self.whiten = self.means.to(dtype=dtype, device=device), self.whiten.to(dtype=dtype, device=device)
        self.alpha, self.stop_m = alpha, stop_m

    def distances2(self, pose):
        """Squared Mahalanobis distance of each pose's f to every component, [B, K]."""
        f = pose[:, : F.RGF_DIM].to(self.means.dtype)
        diff = f[:, None, :] - self.means[None]
        return torch.einsum("kij,bkj->bki", self.whiten, diff).pow(2).sum(-1)

    def correct(self, delta, next_pose, next_root, goals, goal_mask, active):
        f = next_pose[:, : F.RGF_DIM].to(self.means.dtype)
        nearest = self.distances2(next_pose).argmin(-1)
        m = goal_mask.float()
        count = m.sum(-1)
        pulled = active & (count > 0)
        corr = (self.alpha * (self.means[nearest] - f)).float() * pulled[:, None].float()
        delta = delta.clone()
        delta[:, F.DELTA_HEIGHT] += corr[:, 0]
        delta[:, F.DELTA_ROT6D :] += corr[:, 1:]
        mean_xy = (goals[..., :2] * m[..., None]).sum(-2) / count.clamp_min(1.0)[:, None]
        near = (count > 0) & (torch.linalg.vector_norm(next_root[:, :2] - mean_xy, dim=-1) < self.stop_m)
        return delta, active & ~near
