//! The GMM fit against scikit-learn's `GaussianMixture(covariance_type='full')` from the same initial parameters
//! (fixture written by `scripts/gmm_golden.py`, which documents how the data are replayed from PCG32).

use comet::gmm::{FitConfig, Gmm, GmmParams, Shrinkage};
use comet::rng::Rng;
use serde::Deserialize;

#[derive(Deserialize)]
struct Fixture {
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Case {
    name: String,
    seed: u64,
    n: usize,
    dim: usize,
    latent_dim: usize,
    noise_sd: f64,
    cum_weights: Vec<f64>,
    means: Vec<Vec<f64>>,
    factors: Vec<Vec<Vec<f64>>>,
    init: Init,
    first_row: Vec<f64>,
    sklearn: Sklearn,
}

#[derive(Deserialize)]
struct Init {
    weights: Vec<f64>,
    means: Vec<Vec<f64>>,
    cov_diag: Vec<Vec<f64>>,
}

#[derive(Deserialize)]
struct Sklearn {
    weights: Vec<f64>,
    means: Vec<Vec<f64>>,
    lower_bound: f64,
    score: f64,
    n_iter: usize,
    converged: bool,
}

fn irwin_hall(rng: &mut Rng) -> f64 {
    let mut total = 0.0;
    for _ in 0..12 {
        total += f64::from(rng.uniform_f32());
    }
    total - 6.0
}

/// Replays the generator of `scripts/gmm_golden.py` (same draws, same summation order).
fn generate(case: &Case) -> Vec<f32> {
    let mut rng = Rng::new(case.seed);
    let mut data = Vec::with_capacity(case.n * case.dim);
    let mut z = vec![0.0f64; case.latent_dim];
    let mut x = vec![0.0f64; case.dim];
    for _ in 0..case.n {
        let u = f64::from(rng.uniform_f32());
        let c = case.cum_weights.iter().position(|&w| u < w).unwrap_or(case.cum_weights.len() - 1);
        for zr in z.iter_mut() {
            *zr = irwin_hall(&mut rng);
        }
        for (j, xj) in x.iter_mut().enumerate() {
            let mut acc = 0.0;
            for (f, zr) in case.factors[c][j].iter().zip(&z) {
                acc += f * zr;
            }
            *xj = case.means[c][j] + acc;
        }
        if case.noise_sd > 0.0 {
            for xj in x.iter_mut() {
                *xj += case.noise_sd * irwin_hall(&mut rng);
            }
        }
        data.extend(x.iter().map(|&v| v as f32));
    }
    data
}

fn fixture() -> Fixture {
    let text = include_str!("fixtures/gmm_sklearn.json");
    serde_json::from_str(text).expect("fixture parses")
}

#[test]
fn fit_from_sklearn_init_matches_sklearn() {
    let fixture = fixture();
    assert_eq!(fixture.cases.len(), 2);
    for case in &fixture.cases {
        let d = case.dim;
        let data = generate(case);
        // The replay must reproduce the script's data (up to float32 rounding of f64 sums taken in other orders).
        for (ours, theirs) in data[..d].iter().zip(&case.first_row) {
            assert!((f64::from(*ours) - theirs).abs() <= 1e-6 * theirs.abs().max(1.0), "{}: first row", case.name);
        }
        let k = case.init.weights.len();
        let mut covariances = vec![0.0; k * d * d];
        for (c, diag) in case.init.cov_diag.iter().enumerate() {
            for (j, &v) in diag.iter().enumerate() {
                covariances[c * d * d + j * d + j] = v;
            }
        }
        let init =
            GmmParams { dim: d, weights: case.init.weights.clone(), means: case.init.means.concat(), covariances };
        let config = FitConfig { shrinkage: Shrinkage::Never, ..FitConfig::default() };
        let (gmm, report) = Gmm::fit_from_init(&data, &init, &config).expect("fit");
        let sk = &case.sklearn;
        let f32_score = gmm.mean_log_likelihood(&data).expect("score");
        println!(
            "{}: ours lower_bound {:.6} score {:.6} (f32 model {:.6}), {} iterations; sklearn {:.6} / {:.6}, {} iterations",
            case.name,
            report.log_likelihood_per_iter.last().copied().unwrap_or(f64::NAN),
            report.final_log_likelihood,
            f32_score,
            report.iterations,
            sk.lower_bound,
            sk.score,
            sk.n_iter
        );
        assert!(report.converged && sk.converged, "{}", case.name);
        assert_eq!(report.iterations, sk.n_iter, "{}: EM iterations", case.name);
        let tolerance = 0.01 * sk.score.abs();
        let lower_bound = report.log_likelihood_per_iter.last().copied().unwrap_or(f64::NAN);
        assert!((lower_bound - sk.lower_bound).abs() < tolerance, "{}: lower bound", case.name);
        assert!((report.final_log_likelihood - sk.score).abs() < tolerance, "{}: score", case.name);
        assert!((f32_score - sk.score).abs() < tolerance, "{}: f32 model score", case.name);
        // Same init, same updates: the components stay in the same order.
        let spread = case.means.iter().flatten().map(|v| v.abs()).fold(0.0, f64::max).max(1.0);
        for c in 0..k {
            assert!((f64::from(gmm.weights()[c]) - sk.weights[c]).abs() < 0.01, "{}: weight {c}", case.name);
            let mean = gmm.mean(c).expect("component");
            for (ours, theirs) in mean.iter().zip(&sk.means[c]) {
                assert!(
                    (f64::from(*ours) - theirs).abs() < 0.01 * spread,
                    "{}: mean {c}: {ours} vs {theirs}",
                    case.name
                );
            }
        }
    }
}

#[test]
fn loads_sklearn_style_json_and_evaluates_it() {
    // The trainer writes weights_, means_, covariances_ with numpy's tolist(); feed the fixture's first case back
    // through that path with the fitted means and an identity covariance, and check nearest() on its own means.
    let fixture = fixture();
    let case = &fixture.cases[0];
    let d = case.dim;
    let identity: Vec<Vec<f64>> = (0..d).map(|i| (0..d).map(|j| f64::from(u8::from(i == j))).collect()).collect();
    let document = serde_json::json!({
        "weights_": case.sklearn.weights,
        "means_": case.sklearn.means,
        "covariances_": vec![identity; case.sklearn.weights.len()],
    });
    let gmm = Gmm::from_json(&document.to_string()).expect("loads");
    let mut scratch = gmm.scratch();
    for c in 0..gmm.components() {
        let mean = gmm.mean(c).expect("component").to_vec();
        let (k, distance) = gmm.nearest(&mean, &mut scratch).expect("nearest");
        assert_eq!(k, c);
        assert!(distance < 1e-4);
    }
}
