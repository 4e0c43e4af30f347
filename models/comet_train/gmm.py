"""The default Reference-Guided Feedback reference (supplementary C): a GMM over f = p[0:133] of walking clips."""

import argparse
import json
import time
from pathlib import Path

import numpy as np
from sklearn.mixture import GaussianMixture

from . import features as F
from .jsonio import dumps_f32


def clip_rows(clip: dict) -> tuple[int, int]:
    """(first row, frames) of a clips.json entry, whichever spelling of the first-row key it uses."""
    first = next(clip[k] for k in ("first_row", "row", "start_row", "first", "start") if k in clip)
    return int(first), int(clip["frames"])


def walking_rows(clips: list, category: str = "walk", split="train") -> np.ndarray:
    rows = []
    for c in clips:
        s = c.get("split")
        if s not in (split, 0) or category not in str(c.get("category", "")).lower():
            continue
        first, n = clip_rows(c)
        rows.append(np.arange(first, first + n))
    return np.concatenate(rows) if rows else np.zeros(0, dtype=np.int64)


def fit(poses: np.ndarray, rows: np.ndarray, k: int, max_frames: int, seed: int):
    rng = np.random.default_rng(seed)
    if len(rows) > max_frames:
        rows = np.sort(rng.choice(rows, size=max_frames, replace=False))
    f = poses[rows, : F.RGF_DIM].astype(np.float64)
    gmm = GaussianMixture(n_components=k, covariance_type="full", max_iter=1000, random_state=seed)
    gmm.fit(f)
    return gmm, len(rows)


def main(argv=None):
    p = argparse.ArgumentParser(description="Fit the RGF reference GMM on walking frames of the training split.")
    p.add_argument("--data", required=True)
    p.add_argument("--out", default="models/rgf-walk-gmm.json")
    p.add_argument("--k", type=int, default=50)
    p.add_argument("--max-frames", type=int, default=20000)
    p.add_argument("--category", default="walk")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    data = Path(a.data)
    clips = json.loads((data / "clips.json").read_text())
    if isinstance(clips, dict):
        clips = clips.get("clips", [])
    poses = np.load(data / "poses.npy", mmap_mode="r")
    rows = walking_rows(clips, a.category)
    if len(rows) == 0:
        raise SystemExit(f"no training clip has a category containing {a.category!r}")
    t = time.time()
    gmm, n = fit(poses, rows, a.k, a.max_frames, a.seed)
    out = {
        "k": a.k,
        "dim": F.RGF_DIM,
        "weights": gmm.weights_.tolist(),
        "means": gmm.means_.tolist(),
        "covariances": gmm.covariances_.tolist(),
        "source": f"training-split clips whose category contains '{a.category}' (f = p[0:133], "
        f"sklearn GaussianMixture full covariance, max_iter 1000, reg_covar 1e-6, seed {a.seed})",
        "frames": n,
        "converged": bool(gmm.converged_),
        "iterations": int(gmm.n_iter_),
    }
    Path(a.out).write_text(dumps_f32(out))
    print(f"GMM K={a.k} on {n} frames ({len(rows)} walking rows): {gmm.n_iter_} EM iterations, "
          f"converged {gmm.converged_}, {time.time() - t:.0f} s; wrote {a.out}")


if __name__ == "__main__":
    main()
