"""A tiny dataset in the `comet prep` format from random smooth rotations, for tests (never for the model)."""

import json
import math
from pathlib import Path

import numpy as np
import torch

from . import features as F


def axis_angle_matrix(v: torch.Tensor) -> torch.Tensor:
    """Rodrigues: rotation matrices [..., 3, 3] from axis-angle vectors [..., 3]."""
    theta = torch.linalg.vector_norm(v, dim=-1, keepdim=True).clamp_min(1e-12)
    k = v / theta
    kx, ky, kz = k[..., 0], k[..., 1], k[..., 2]
    z = torch.zeros_like(kx)
    kmat = torch.stack([z, -kz, ky, kz, z, -kx, -ky, kx, z], -1).reshape(*v.shape[:-1], 3, 3)
    eye = torch.eye(3, dtype=v.dtype).expand_as(kmat)
    s, c = torch.sin(theta)[..., None], torch.cos(theta)[..., None]
    return eye + s * kmat + (1 - c) * kmat @ kmat


def smooth_clip(frames: int, rng: np.random.Generator, fps: float = 30.0):
    """Local rotations [T,22,3,3] (joint 0 in the world) and pelvis positions [T,3] of a wandering figure."""
    t = torch.arange(frames, dtype=torch.float64) / fps
    freq = torch.from_numpy(rng.uniform(0.3, 1.5, (F.JOINT_COUNT, 3)))
    phase = torch.from_numpy(rng.uniform(0, 2 * math.pi, (F.JOINT_COUNT, 3)))
    amp = torch.from_numpy(rng.uniform(0.05, 0.4, (F.JOINT_COUNT, 3)))
    aa = amp * torch.sin(2 * math.pi * freq * t[:, None, None] + phase)
    turn = float(rng.uniform(-0.5, 0.5))
    yaw = float(rng.uniform(-math.pi, math.pi)) + turn * t
    aa[:, 0, 2] += yaw
    local = axis_angle_matrix(aa)
    speed = float(rng.uniform(0.3, 1.5))
    vx = speed * torch.cos(yaw)
    vy = speed * torch.sin(yaw)
    x = torch.cumsum(vx, 0) / fps + float(rng.uniform(-2, 2))
    y = torch.cumsum(vy, 0) / fps + float(rng.uniform(-2, 2))
    z = 0.9 + 0.03 * torch.sin(2 * math.pi * 1.8 * t)
    return local.float(), torch.stack([x, y, z], -1).float()


def write_dataset(folder, clips: int = 6, frames: int = 90, seed: int = 0, fps: float = 30.0):
    """Writes poses/deltas/roots/positions/windows/clips/stats/manifest like `comet prep` (one window per clip)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    poses, deltas, roots, positions, windows, meta = [], [], [], [], [], []
    row = 0
    for c in range(clips):
        local, pelvis = smooth_clip(frames + 1, rng, fps)
        p, r, x = F.states_from_rotations(local, pelvis, fps)
        p, r, x = p[1:], r[1:], x[1:]
        d = torch.zeros(frames, F.DELTA_DIM)
        d[:-1] = F.delta_between(p[:-1], r[:-1], p[1:], r[1:])
        split = 0 if c < clips - 2 else (1 if c == clips - 2 else 2)
        poses.append(p), deltas.append(d), roots.append(r), positions.append(x)
        windows.append((row, frames, split))
        meta.append({"name": f"synthetic_{c}", "source": "synthetic", "licence": "none", "category": "walk",
                     "style": "normal", "split": ["train", "val", "test"][split], "first_row": row,
                     "frames": frames, "seconds": frames / fps})  # fmt: skip
        row += frames
    cat = lambda xs: torch.cat(xs).numpy().astype(np.float32)  # noqa: E731
    P, D = cat(poses), cat(deltas)
    np.save(folder / "poses.npy", P)
    np.save(folder / "deltas.npy", D)
    np.save(folder / "roots.npy", cat(roots))
    np.save(folder / "positions.npy", cat(positions))
    np.save(folder / "windows.npy", np.array(windows, dtype=np.int64))
    train_rows = np.concatenate([np.arange(s, s + n) for s, n, sp in windows if sp == 0])

    def stats(a):
        a = a[train_rows].astype(np.float64)
        sd = a.std(0)
        return a.mean(0).tolist(), np.where(sd < 1e-4, 1.0, sd).tolist()

    pm, ps = stats(P)
    dm, dsd = stats(D)
    (folder / "stats.json").write_text(json.dumps({"pose_mean": pm, "pose_std": ps, "delta_mean": dm, "delta_std": dsd}))
    (folder / "clips.json").write_text(json.dumps(meta))
    (folder / "manifest.json").write_text(json.dumps({"synthetic": True, "minutes": row / fps / 60}))
    return folder
