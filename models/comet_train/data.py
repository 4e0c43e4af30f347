"""The `comet prep` dataset (models/FORMAT.md, "Dataset"): arrays, statistics, windows and pseudo-goal sampling."""

import json
from pathlib import Path

import numpy as np
import torch

from . import features as F

SPLITS = {"train": 0, "val": 1, "test": 2}

# Foot contact, as the runtime's `contact.rs` labels it: per foot the lower of ankle and toes; a contact starts
# under 4 cm and 0.3 m/s and ends above 7 cm or 0.6 m/s.
FEET = ((7, 10), (8, 11))
CONTACT_ENTER_M, CONTACT_EXIT_M = 0.04, 0.07
CONTACT_ENTER_MPS, CONTACT_EXIT_MPS = 0.3, 0.6


def contact_labels(positions: np.ndarray, segments, fps: float = 30.0) -> np.ndarray:
    """Contacts [rows, 2] (left, right) of world positions [rows, 22, 3], with hysteresis inside each
    (first_row, frames) segment; a segment's first frame decides by height alone."""
    out = np.zeros((len(positions), 2), dtype=bool)
    lowest = np.stack([np.where((positions[:, a, 2] <= positions[:, b, 2])[:, None], positions[:, a], positions[:, b]) for a, b in FEET], 1)
    speed = np.zeros((len(positions), 2), dtype=np.float32)
    speed[1:] = np.linalg.norm(lowest[1:, :, :2] - lowest[:-1, :, :2], axis=-1) * fps
    height = lowest[..., 2]
    for first, frames in segments:
        state = np.zeros(2, dtype=bool)
        for r in range(first, first + frames):
            v = speed[r] if r > first else np.zeros(2, dtype=np.float32)
            h = height[r]
            state = np.where(state, (h <= CONTACT_EXIT_M) & (v <= CONTACT_EXIT_MPS), (h < CONTACT_ENTER_M) & (v < CONTACT_ENTER_MPS))
            out[r] = state
    return out


def constant_delta_channels(d: dict) -> list[int]:
    """δ channels that never vary in the training data (FORMAT.md, "Constant channels"): the stats' explicit
    list, else the channels whose std is prep's placeholder 1."""
    if "delta_constant" in d:
        return [int(i) for i in d["delta_constant"]]
    return [i for i, s in enumerate(d["delta_std"]) if s == 1.0]


class Stats:
    """Per-channel standardisation of p and δ."""

    def __init__(self, d: dict, device="cpu"):
        t = lambda k: torch.tensor(d[k], dtype=torch.float32, device=device)  # noqa: E731
        self.pose_mean, self.pose_std = t("pose_mean"), t("pose_std")
        self.delta_mean, self.delta_std = t("delta_mean"), t("delta_std")
        self.delta_constant = constant_delta_channels(d)
        # De-standardising scale: 0 on constant channels, so they stay at their mean whatever is predicted.
        self.delta_scale = self.delta_std.clone()
        self.delta_scale[self.delta_constant] = 0.0

    def pose(self, p):
        return (p - self.pose_mean) / self.pose_std

    def delta(self, d):
        return (d - self.delta_mean) / self.delta_std

    def delta_raw(self, d_std):
        return d_std * self.delta_scale + self.delta_mean


def upload(a: torch.Tensor, device) -> torch.Tensor:
    """`a` as float32 on `device`; to a GPU from pinned host memory (a direct copy, no pageable staging)."""
    a = a.float()
    if torch.device(device).type == "cuda":
        return a.pin_memory().to(device, non_blocking=True)
    return a.to(device)


STATS_KEYS = ("pose_mean", "pose_std", "delta_mean", "delta_std")
"""The standardisation a model's weights are trained with (`stats.json`, a checkpoint's `stats`)."""


class Dataset:
    def __init__(self, folder, device="cpu"):
        folder = Path(folder)
        self.folder = folder
        load = lambda n: upload(torch.from_numpy(np.ascontiguousarray(np.load(folder / n))), device)  # noqa: E731
        self.poses = load("poses.npy")
        self.deltas = load("deltas.npy")
        self.roots = load("roots.npy")
        self.positions = load("positions.npy")
        self.windows = np.load(folder / "windows.npy").astype(np.int64)
        self.stats_dict = json.loads((folder / "stats.json").read_text())
        self.stats = Stats(self.stats_dict, device)
        clips = folder / "clips.json"
        self.clips = json.loads(clips.read_text()) if clips.exists() else []
        manifest = folder / "manifest.json"
        self.manifest = json.loads(manifest.read_text()) if manifest.exists() else {}
        self.device = device
        segments = [(c["first_row"], c["frames"]) for c in self.clips] or [(0, len(self.poses))]
        self.contacts = torch.from_numpy(contact_labels(self.positions.cpu().numpy(), segments).astype(np.float32)).to(device)

    def use_stats(self, d: dict) -> bool:
        """Standardises with `d` (a model's own stats) instead of the folder's stats.json; whether they differ."""
        differ = any(not np.allclose(d[k], self.stats_dict[k]) for k in STATS_KEYS)
        self.stats_dict = {**self.stats_dict, **{k: d[k] for k in STATS_KEYS}}
        if "delta_constant" in d:
            self.stats_dict["delta_constant"] = d["delta_constant"]
        self.stats = Stats(self.stats_dict, self.device)
        return differ

    def rows(self, split: str) -> np.ndarray:
        """Unique rows covered by the windows of a split."""
        w = self.windows[self.windows[:, 2] == SPLITS[split]]
        if len(w) == 0:
            return np.zeros(0, dtype=np.int64)
        return np.unique(np.concatenate([np.arange(s, s + n) for s, n, _ in w]))

    def starts(self, split: str, steps: int) -> tuple[np.ndarray, np.ndarray]:
        """Rows i from which `steps` transitions stay inside one window, with that window's end (exclusive)."""
        w = self.windows[self.windows[:, 2] == SPLITS[split]]
        starts, ends = [], []
        for s, n, _ in w:
            k = n - steps
            if k > 0:
                starts.append(np.arange(s, s + k))
                ends.append(np.full(k, s + n))
        if not starts:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        return np.concatenate(starts), np.concatenate(ends)


# A wrist this much above its start height within a window has risen (--hands-when-asked).
RAISE_M = 0.3


def rising_wrists(ds: Dataset, start: np.ndarray, end: np.ndarray, raise_m: float = RAISE_M) -> np.ndarray:
    """[B, 2] (left, right wrist): whether the wrist rises `raise_m` or more above its height at `start` before
    `end`."""
    # Each window's rows, its last repeated up to the longest window (a repeat leaves the maximum as it is).
    length = max(int((end - start).max(initial=0)), 1)
    rows = np.minimum(start[:, None] + np.arange(length)[None], np.maximum(end, start + 1)[:, None] - 1)
    z = ds.positions[torch.from_numpy(rows), 20:22, 2]  # [B, length, 2]
    rise = (z.amax(1) - z[:, 0]).cpu().numpy()
    return (rise >= raise_m) & (end > start)[:, None]


def sample_goals(ds: Dataset, start: np.ndarray, end: np.ndarray, steps: int, rng: np.random.Generator, cfg: dict):
    """Pseudo-goals (supplementary A.1): for each sample a random future frame j of its window and a random
    subset of the controllable joints whose positions at j are the goals. A pelvis goal prefers a frame whose
    pelvis is at least `pelvis_min_m` away (a few tries); otherwise, with probability `near_pelvis_p`, the near
    frame is kept, else the pelvis goal is dropped. Returns goals [B,6,3] (world) and mask [B,6]."""
    b = len(start)
    lo = start + steps
    span = np.maximum(end - lo, 1)
    tries = cfg.get("goal_tries", 4)
    js = lo[:, None] + (rng.random((b, tries)) * span[:, None]).astype(np.int64)
    js = np.minimum(js, end[:, None] - 1)
    pelvis0 = ds.positions[torch.from_numpy(start), 0, :2].cpu().numpy()
    pelvis_j = ds.positions[torch.from_numpy(js.reshape(-1)), 0, :2].cpu().numpy().reshape(b, tries, 2)
    far = np.linalg.norm(pelvis_j - pelvis0[:, None], axis=-1) >= cfg.get("pelvis_min_m", 1.5)
    first_far = np.where(far.any(1), far.argmax(1), 0)
    j = js[np.arange(b), first_far]
    has_far = far.any(1)
    mask = rng.random((b, 6)) < cfg.get("joint_p", 0.5)
    keep_near = rng.random(b) < cfg.get("near_pelvis_p", 0.3)
    mask[:, 0] &= has_far | keep_near
    # A share of the samples aims a wrist at the window's highest or lowest point, so that raised hands and low
    # reaches are asked for as often as the protocols ask for them (a random future frame rarely is one).
    extreme = rng.random(b) < cfg.get("extreme_frac", 0.0)
    for i in np.flatnonzero(extreme & (end > lo)):
        wrist = 20 + int(rng.integers(0, 2))
        z = ds.positions[lo[i] : end[i], wrist, 2]
        j[i] = lo[i] + int(z.argmax() if rng.random() < 0.5 else z.argmin())
        mask[i, 4 + (wrist - 20)] = True
    mask &= (rng.random(b) >= cfg.get("no_goal_p", 0.1))[:, None]
    mask &= (end - lo > 0)[:, None]
    if cfg.get("stand_when_free", False):
        # No goal means "stay": a sample left without goals whose pelvis leaves `still_m` of its start within the
        # window keeps its pelvis goal, so that the bare model never learns to walk off without one.
        free = np.flatnonzero(~mask.any(1) & (end - lo > 0))
        if len(free):
            pel0 = ds.positions[torch.from_numpy(start[free]), 0, :2].cpu().numpy()
            moves = np.zeros(len(free), dtype=bool)
            for n, i in enumerate(free):
                path = ds.positions[start[i] : end[i], 0, :2].cpu().numpy()
                moves[n] = np.linalg.norm(path - pel0[n], axis=-1).max() > cfg.get("still_m", 0.25)
            mask[free[moves], 0] = True
    if cfg.get("free_rows") is not None:
        # Rows that stand still get no goal (--still-frac), whatever was drawn for them.
        mask[cfg["free_rows"]] = False
    if cfg.get("hands_when_asked", False):
        # Hands rise when asked: a sample whose wrist rises within the window has that wrist's goal, so that a
        # hand never rises in training without one (from a raise-hands clip's start, a pelvis goal alone raised
        # the hands and the walker stood).
        mask[:, 4:6] |= rising_wrists(ds, start, end, cfg.get("raise_m", RAISE_M))
    goals = ds.positions[torch.from_numpy(j)][:, F.CONTROLLABLE_JOINTS]
    return goals, torch.from_numpy(mask.astype(np.float32)).to(goals.device)
