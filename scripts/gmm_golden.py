#!/usr/bin/env python3
"""Writes wasm/tests/fixtures/gmm_sklearn.json: scikit-learn GaussianMixture fits that wasm/tests/gmm_sklearn.rs
must reproduce from the same initial parameters.

To keep the fixture small the data are not stored: each case stores a recipe that the Rust test replays with the
crate's PCG32 (re-implemented below, checked against the reference demo's first outputs). Per row, in this order:
  u = uniform()                      -> component c = first index with u < cum_weights[c] (else the last)
  z[r] = sum of 12 uniforms - 6      for r in 0..latent_dim (an Irwin-Hall approximate normal, exact in f64)
  x[j] = means[c][j] + sum_r factors[c][j][r] * z[r], summed in r order
  if noise_sd > 0: x[j] += noise_sd * (sum of 12 uniforms - 6)   for j in 0..dim
  x is then rounded to float32 (the crate fits float32 features).
uniform() is (next_u32 >> 8) * 2^-24, so every draw is exact in both languages.

Usage (numpy and scikit-learn in any virtual environment):
  python3 scripts/gmm_golden.py [output.json]
"""

import json
import sys
from pathlib import Path

import numpy as np
import sklearn
from sklearn.mixture import GaussianMixture

MASK64 = (1 << 64) - 1


class Pcg32:
    """PCG32 XSH-RR, as wasm/src/rng.rs (default stream 54)."""

    def __init__(self, seed, stream=54):
        self.increment = ((stream << 1) | 1) & MASK64
        self.state = 0
        self._step()
        self.state = (self.state + seed) & MASK64
        self._step()

    def _step(self):
        self.state = (self.state * 6364136223846793005 + self.increment) & MASK64

    def next_u32(self):
        old = self.state
        self._step()
        xorshifted = (((old >> 18) ^ old) >> 27) & 0xFFFFFFFF
        rotation = old >> 59
        return ((xorshifted >> rotation) | (xorshifted << ((-rotation) & 31))) & 0xFFFFFFFF

    def uniform(self):
        return (self.next_u32() >> 8) * 2.0**-24

    def irwin_hall(self):
        total = 0.0
        for _ in range(12):
            total += self.uniform()
        return total - 6.0


def generate(recipe):
    rng = Pcg32(recipe["seed"])
    n, dim, latent = recipe["n"], recipe["dim"], recipe["latent_dim"]
    cum, means, factors = recipe["cum_weights"], recipe["means"], recipe["factors"]
    noise_sd = recipe["noise_sd"]
    rows = []
    for _ in range(n):
        u = rng.uniform()
        c = next((i for i, w in enumerate(cum) if u < w), len(cum) - 1)
        z = [rng.irwin_hall() for _ in range(latent)]
        x = []
        for j in range(dim):
            acc = 0.0
            for r in range(latent):
                acc += factors[c][j][r] * z[r]
            x.append(means[c][j] + acc)
        if noise_sd > 0.0:
            for j in range(dim):
                x[j] += noise_sd * rng.irwin_hall()
        rows.append(x)
    return np.asarray(rows, dtype=np.float64).astype(np.float32).astype(np.float64)


def rounded(array, decimals=6):
    return np.round(np.asarray(array, dtype=np.float64), decimals).tolist()


def make_case(name, seed, n, dim, latent_dim, true_k, fit_k, noise_sd, spread, np_rng):
    weights = np_rng.dirichlet(np.full(true_k, 4.0))
    cum = np.cumsum(weights)
    cum[-1] = 1.0
    means = np_rng.normal(0.0, spread, size=(true_k, dim))
    if latent_dim == dim:
        factors = np.tril(np_rng.normal(0.0, 0.4, size=(true_k, dim, dim)))
        factors[:, np.arange(dim), np.arange(dim)] = np.abs(factors[:, np.arange(dim), np.arange(dim)]) + 0.3
    else:
        # One shared low-rank basis: poses of one style vary along a few directions.
        basis = np_rng.normal(0.0, 0.3, size=(dim, latent_dim))
        factors = np.stack([basis * (1.0 + 0.2 * k) for k in range(true_k)])
    recipe = {
        "name": name,
        "seed": seed,
        "n": n,
        "dim": dim,
        "latent_dim": latent_dim,
        "noise_sd": noise_sd,
        "cum_weights": rounded(cum, 9),
        "means": rounded(means),
        "factors": rounded(factors),
    }
    x = generate(recipe)
    # Initial parameters: fit_k data rows as means, equal weights, the data's per-channel variance.
    init_rows = np_rng.choice(n, size=fit_k, replace=False)
    init_means = x[init_rows]
    init_var = np.tile(x.var(axis=0) + 1e-3, (fit_k, 1))
    init_weights = np.full(fit_k, 1.0 / fit_k)
    gm = GaussianMixture(
        n_components=fit_k,
        covariance_type="full",
        max_iter=1000,
        tol=1e-3,
        reg_covar=1e-6,
        weights_init=init_weights,
        means_init=init_means,
        precisions_init=np.stack([np.diag(1.0 / v) for v in init_var]),
    )
    gm.fit(x)
    recipe["init"] = {
        "weights": init_weights.tolist(),
        "means": init_means.tolist(),
        "cov_diag": init_var.tolist(),
    }
    recipe["first_row"] = x[0].tolist()
    recipe["sklearn"] = {
        "weights": gm.weights_.tolist(),
        "means": gm.means_.tolist(),
        "lower_bound": float(gm.lower_bound_),
        "score": float(gm.score(x)),
        "n_iter": int(gm.n_iter_),
        "converged": bool(gm.converged_),
    }
    print(
        f"{name}: n={n} d={dim} K={fit_k} score={gm.score(x):.6f} lower_bound={gm.lower_bound_:.6f} "
        f"n_iter={gm.n_iter_} converged={gm.converged_}"
    )
    return recipe


def main():
    check = Pcg32(42, 54)
    assert [check.next_u32() for _ in range(3)] == [0xA15C02B7, 0x7B47F409, 0xBA1D3330]
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[1] / "wasm/tests/fixtures/gmm_sklearn.json"
    np_rng = np.random.default_rng(20251214)
    cases = [
        make_case("mixture_2000x12", seed=1, n=2000, dim=12, latent_dim=12, true_k=4, fit_k=4,
                  noise_sd=0.0, spread=2.0, np_rng=np_rng),
        make_case("lowrank_300x133", seed=2, n=300, dim=133, latent_dim=8, true_k=2, fit_k=2,
                  noise_sd=0.05, spread=0.5, np_rng=np_rng),
    ]
    document = {
        "generator": "scripts/gmm_golden.py",
        "sklearn_version": sklearn.__version__,
        "numpy_version": np.__version__,
        "fit": {"covariance_type": "full", "max_iter": 1000, "tol": 1e-3, "reg_covar": 1e-6},
        "cases": cases,
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(document, separators=(",", ":")) + "\n")
    print(f"wrote {out} ({out.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
