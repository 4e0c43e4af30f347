//! The mixture's tests: queries against hand-computed cases, fits that recover known mixtures, degenerate data,
//! round trips through both file formats.

use super::*;
use crate::rng::Rng;

fn two_d_params() -> GmmParams {
    GmmParams {
        dim: 2,
        weights: vec![0.25, 0.75],
        means: vec![1.0, -1.0, 10.0, 10.0],
        covariances: vec![4.0, 2.0, 2.0, 3.0, 1.0, 0.0, 0.0, 1.0],
    }
}

/// Samples a mixture with the given weights, means and lower Cholesky factors (all row-major).
fn sample(rng: &mut Rng, n: usize, weights: &[f64], means: &[f64], factors: &[f64]) -> Vec<f32> {
    let d = means.len() / weights.len();
    let mut out = Vec::with_capacity(n * d);
    let mut z = vec![0.0f32; d];
    for _ in 0..n {
        let u = f64::from(rng.uniform_f32());
        let mut c = 0;
        let mut cumulative = weights[0];
        while u >= cumulative && c + 1 < weights.len() {
            c += 1;
            cumulative += weights[c];
        }
        rng.fill_normal(&mut z);
        for a in 0..d {
            let offset: f64 = (0..=a).map(|b| factors[c * d * d + a * d + b] * f64::from(z[b])).sum();
            out.push((means[c * d + a] + offset) as f32);
        }
    }
    out
}

#[test]
fn mahalanobis_matches_a_hand_computed_2d_case() {
    let gmm = Gmm::from_params(&two_d_params()).unwrap();
    let mut scratch = gmm.scratch();
    // Σ⁻¹ = [[3, −2], [−2, 4]] / 8, x − μ = (2, 1): 2·2·3/8 − 2·2·1·2/8 + 1·4/8 = 1.
    let distance = gmm.mahalanobis(0, &[3.0, 0.0], &mut scratch).unwrap();
    assert!((distance - 1.0).abs() < 1e-6, "{distance}");
    let log_density = gmm.component_log_density(0, &[3.0, 0.0], &mut scratch).unwrap();
    let expected = -0.5 * (2.0 * LN_2PI + 8.0f64.ln() + 1.0);
    assert!((log_density - expected).abs() < 1e-6, "{log_density} vs {expected}");
    assert!(gmm.mahalanobis(2, &[0.0, 0.0], &mut scratch).is_err());
    let mut all = vec![0.0f32; gmm.components()];
    gmm.distances_sq(&[3.0, 0.0], &mut all, &mut scratch).unwrap();
    for (k, d_sq) in all.iter().enumerate() {
        let d = gmm.mahalanobis(k, &[3.0, 0.0], &mut scratch).unwrap();
        assert!((d_sq - d * d).abs() < 1e-5, "component {k}: {d_sq} vs {}", d * d);
    }
    assert!(gmm.distances_sq(&[3.0, 0.0], &mut all[..1], &mut scratch).is_err(), "one slot for two components");
}

#[test]
fn log_likelihood_is_the_log_sum_of_weighted_densities() {
    let gmm = Gmm::from_params(&two_d_params()).unwrap();
    let mut scratch = gmm.scratch();
    let x = [5.0, 4.0];
    let a = gmm.component_log_density(0, &x, &mut scratch).unwrap();
    let b = gmm.component_log_density(1, &x, &mut scratch).unwrap();
    let expected = (0.25 * a.exp() + 0.75 * b.exp()).ln();
    let got = gmm.log_likelihood(&x, &mut scratch).unwrap();
    assert!((got - expected).abs() < 1e-5, "{got} vs {expected}");
    let mean = gmm.mean_log_likelihood(&[5.0, 4.0, 5.0, 4.0]).unwrap();
    assert!((mean - expected).abs() < 1e-5);
}

#[test]
fn nearest_picks_the_smallest_mahalanobis_distance_not_euclidean() {
    let params = GmmParams {
        dim: 2,
        weights: vec![0.5, 0.5],
        // Component 0 is wide along x, component 1 is tight: at (4, 0) the Euclidean-closer mean is 1's.
        means: vec![0.0, 0.0, 5.0, 0.0],
        covariances: vec![100.0, 0.0, 0.0, 1.0, 0.01, 0.0, 0.0, 0.01],
    };
    let gmm = Gmm::from_params(&params).unwrap();
    let mut scratch = gmm.scratch();
    let (k, distance) = gmm.nearest(&[4.0, 0.0], &mut scratch).unwrap();
    assert_eq!(k, 0);
    assert!((distance - 0.4).abs() < 1e-6, "{distance}");
    let (k, distance) = gmm.nearest(&[5.0, 0.05], &mut scratch).unwrap();
    assert_eq!(k, 1);
    assert!((distance - 0.5).abs() < 1e-5, "{distance}");
    assert_eq!(gmm.nearest(&[f32::NAN, 0.0], &mut scratch), Err(GmmError::NonFiniteInput));
    assert!(matches!(gmm.nearest(&[1.0], &mut scratch), Err(GmmError::ShapeMismatch { .. })));
}

#[test]
fn recovers_a_1d_mixture() {
    let mut rng = Rng::new(5);
    let data = sample(&mut rng, 3000, &[0.3, 0.7], &[-5.0, 3.0], &[1.0, 0.5]);
    let config = FitConfig { components: 2, ..FitConfig::default() };
    let (gmm, report) = Gmm::fit(&data, 1, &config).unwrap();
    assert!(report.converged && !report.short_clip && !report.shrinkage);
    let mut order: Vec<usize> = (0..2).collect();
    order.sort_by(|&a, &b| gmm.means[a].total_cmp(&gmm.means[b]));
    let (low, high) = (order[0], order[1]);
    assert!((gmm.means[low] + 5.0).abs() < 0.1 && (gmm.means[high] - 3.0).abs() < 0.05);
    assert!((gmm.weights[low] - 0.3).abs() < 0.03);
    assert!((gmm.covariances[low] - 1.0).abs() < 0.1 && (gmm.covariances[high] - 0.25).abs() < 0.03);
    // EM never decreases the likelihood.
    for pair in report.log_likelihood_per_iter.windows(2) {
        assert!(pair[1] >= pair[0] - 1e-9, "{pair:?}");
    }
}

#[test]
fn recovers_a_correlated_2d_mixture() {
    let mut rng = Rng::new(9);
    let means = [0.0, 0.0, 6.0, 2.0, -4.0, 5.0];
    let factors = [1.0, 0.0, 0.8, 0.6, 0.5, 0.0, 0.0, 0.5, 1.0, 0.0, -0.9, 0.3];
    let data = sample(&mut rng, 3000, &[0.5, 0.3, 0.2], &means, &factors);
    let config = FitConfig { components: 3, seed: 1, ..FitConfig::default() };
    let (gmm, report) = Gmm::fit(&data, 2, &config).unwrap();
    assert!(report.converged);
    for truth in means.chunks_exact(2) {
        let closest = (0..3)
            .map(|k| {
                let m = gmm.mean(k).unwrap();
                (f64::from(m[0]) - truth[0]).hypot(f64::from(m[1]) - truth[1])
            })
            .fold(f64::INFINITY, f64::min);
        assert!(closest < 0.25, "mean {truth:?} missed by {closest}");
    }
    // The first component's covariance is L Lᵀ = [[1, 0.8], [0.8, 1]].
    let k = (0..3).find(|&k| gmm.mean(k).unwrap()[0].abs() < 0.5).unwrap();
    let c = gmm.covariance(k).unwrap();
    assert!((c[1] - 0.8).abs() < 0.08 && (c[0] - 1.0).abs() < 0.1, "{c:?}");
}

#[test]
fn nan_rows_are_skipped_and_counted() {
    let mut rng = Rng::new(2);
    let mut data = sample(&mut rng, 200, &[1.0], &[0.0, 0.0], &[1.0, 0.0, 0.0, 1.0]);
    data[6] = f32::NAN;
    data[11] = f32::INFINITY;
    let config = FitConfig { components: 2, ..FitConfig::default() };
    let (gmm, report) = Gmm::fit(&data, 2, &config).unwrap();
    assert_eq!((report.rows_used, report.rows_skipped), (198, 2));
    assert!(report.final_log_likelihood.is_finite());
    assert!(gmm.means.iter().chain(&gmm.covariances).all(|v| v.is_finite()));
    let all_nan = [f32::NAN; 4];
    assert_eq!(Gmm::fit(&all_nan, 2, &config).unwrap_err(), GmmError::NoFiniteRows { skipped: 2 });
    assert!(matches!(Gmm::fit(&data[..5], 2, &config), Err(GmmError::RaggedData { .. })));
    assert_eq!(Gmm::fit(&data, 0, &config).unwrap_err(), GmmError::ZeroDimension);
}

#[test]
fn constant_channels_and_duplicate_frames_stay_finite() {
    // Channel 1 is constant and every frame appears ten times: only reg_covar keeps Σ invertible.
    let mut data = Vec::new();
    for i in 0..30 {
        for _ in 0..10 {
            data.extend_from_slice(&[(i % 3) as f32, 0.5, (i % 3) as f32 * 2.0]);
        }
    }
    let config = FitConfig { components: 5, min_frames_per_component: Some(10), ..FitConfig::default() };
    let (gmm, report) = Gmm::fit(&data, 3, &config).unwrap();
    assert!(report.final_log_likelihood.is_finite(), "{report:?}");
    assert!(gmm.means.iter().chain(&gmm.covariances).all(|v| v.is_finite()));
    let mut scratch = gmm.scratch();
    let (k, distance) = gmm.nearest(&[1.0, 0.5, 2.0], &mut scratch).unwrap();
    assert!(k < gmm.components() && distance.is_finite());
    // A single repeated frame: one point, zero variance everywhere.
    let same = [1.0f32, 2.0, 3.0].repeat(40);
    let (gmm, report) = Gmm::fit(&same, 3, &config).unwrap();
    assert!(report.final_log_likelihood.is_finite());
    assert!(gmm.nearest(&[1.0, 2.0, 3.0], &mut gmm.scratch()).unwrap().1 < 1e-2);
}

#[test]
fn short_clip_caps_components_and_shrinks() {
    // 300 frames × 133 channels with low-rank structure, as a 10-s style clip.
    let (n, d, rank) = (300, 133, 8);
    let mut rng = Rng::new(4);
    let mut basis = vec![0.0f32; rank * d];
    rng.fill_normal(&mut basis);
    let mut latent = vec![0.0f32; rank];
    let mut data = Vec::with_capacity(n * d);
    for frame in 0..n {
        rng.fill_normal(&mut latent);
        let phase = frame as f32 * 0.2;
        for j in 0..d {
            let structured: f32 = (0..rank).map(|r| latent[r] * basis[r * d + j]).sum::<f32>() * 0.1;
            data.push(structured + 0.3 * (phase + j as f32).sin() + 0.01 * rng.normal_f32());
        }
    }
    let started = std::time::Instant::now();
    let (gmm, report) = Gmm::fit(&data, d, &FitConfig::default()).unwrap();
    println!(
        "short clip {n}x{d}, K=50 requested: {:?}, {} iterations, {} components",
        started.elapsed(),
        report.iterations,
        report.components_used
    );
    assert!(report.short_clip && report.shrinkage);
    assert_eq!((report.components_used, report.min_frames_per_component), (1, 268));
    assert!(report.final_log_likelihood.is_finite());
    let config = FitConfig { min_frames_per_component: Some(60), ..FitConfig::default() };
    let started = std::time::Instant::now();
    let (gmm5, report) = Gmm::fit(&data, d, &config).unwrap();
    println!(
        "  with min_frames_per_component = 60: {:?}, {} iterations, {} components",
        started.elapsed(),
        report.iterations,
        report.components_used
    );
    assert_eq!(report.components_requested, 50);
    assert!((2..=5).contains(&report.components_used), "{}", report.components_used);
    assert!(report.final_log_likelihood.is_finite());
    let mut scratch = gmm5.scratch();
    let started = std::time::Instant::now();
    let mut checksum = 0usize;
    for frame in data.chunks_exact(d) {
        let (k, distance) = gmm5.nearest(frame, &mut scratch).unwrap();
        assert!(k < gmm5.components() && distance.is_finite());
        checksum += k;
    }
    println!("  nearest over {n} frames at K = {}: {:?} (checksum {checksum})", gmm5.components(), started.elapsed());
    assert!(gmm.nearest(&data[..d], &mut gmm.scratch()).unwrap().1.is_finite());
}

#[test]
fn json_and_binary_round_trip() {
    let gmm = Gmm::from_params(&two_d_params()).unwrap();
    let from_json = Gmm::from_json(&gmm.to_json()).unwrap();
    assert_eq!(from_json, gmm);
    let from_bytes = Gmm::from_bytes(&gmm.to_bytes()).unwrap();
    assert_eq!(from_bytes, gmm);
    let numpy_style = r#"{"weights_": [1.0], "means_": [[0.5, 1.5]],
        "covariances_": [[[2.0, 0.5], [0.5, 1.0]]]}"#;
    let loaded = Gmm::from_json(numpy_style).unwrap();
    assert_eq!((loaded.components(), loaded.dim()), (1, 2));
    assert_eq!(loaded.covariance(0).unwrap(), &[2.0, 0.5, 0.5, 1.0]);
    assert_eq!(loaded.mean(0).unwrap(), &[0.5, 1.5]);
    assert!(loaded.mean(1).is_none());
}

#[test]
fn invalid_parameters_are_errors() {
    let bad_shape = r#"{"weights": [1.0], "means": [[0.0, 0.0]], "covariances": [[[1.0, 0.0]]]}"#;
    assert!(matches!(Gmm::from_json(bad_shape), Err(GmmError::ShapeMismatch { .. })));
    let not_pd = r#"{"weights": [1.0], "means": [[0.0, 0.0]], "covariances": [[[1.0, 2.0], [2.0, 1.0]]]}"#;
    assert_eq!(Gmm::from_json(not_pd).unwrap_err(), GmmError::NotPositiveDefinite { component: 0 });
    let negative_weight = r#"{"weights": [-1.0], "means": [[0.0]], "covariances": [[[1.0]]]}"#;
    assert_eq!(Gmm::from_json(negative_weight).unwrap_err(), GmmError::InvalidWeights);
    assert!(matches!(Gmm::from_json("{"), Err(GmmError::Json(_))));
    let empty = r#"{"weights": [], "means": [], "covariances": []}"#;
    assert!(Gmm::from_json(empty).is_err());
    let bytes = Gmm::from_params(&two_d_params()).unwrap().to_bytes();
    assert!(Gmm::from_bytes(&bytes[..bytes.len() - 1]).is_err());
    assert!(Gmm::from_bytes(&bytes[..10]).is_err());
    let mut bad_magic = bytes.clone();
    bad_magic[0] = b'X';
    assert!(Gmm::from_bytes(&bad_magic).is_err());
    let zero_config = FitConfig { components: 0, ..FitConfig::default() };
    assert_eq!(Gmm::fit(&[0.0; 4], 2, &zero_config).unwrap_err(), GmmError::NoComponents);
}

/// Two 2-D components with unit covariances and equal weights, at `(a.x, a.y)` and `(b.x, b.y)`.
fn two_unit_components(a: [f64; 2], b: [f64; 2]) -> Gmm {
    Gmm::from_params(&GmmParams {
        dim: 2,
        weights: vec![0.5, 0.5],
        means: vec![a[0], a[1], b[0], b[1]],
        covariances: vec![1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0],
    })
    .unwrap()
}

/// Two far-apart components.
fn two_far_components() -> Gmm {
    two_unit_components([0.0, 0.0], [100.0, 0.0])
}

#[test]
fn adaptation_moves_a_visited_component_by_n_over_n_plus_r() {
    let prior = two_far_components();
    // 12 frames around (2, 1), all explained by component 0.
    let data: Vec<f32> = (0..12).flat_map(|i| [2.0 + 0.1 * (i % 2) as f32 - 0.05, 1.0]).collect();
    let config = AdaptConfig { relevance_factor: 4.0, iterations: 1, min_frames_kept: 0.0, ..AdaptConfig::default() };
    let (adapted, report) = prior.adapt(&data, &config).unwrap();
    let alpha = 12.0 / 16.0;
    let mean = adapted.mean(0).unwrap();
    assert!((f64::from(mean[0]) - alpha * 2.0).abs() < 1e-4, "{mean:?}");
    assert!((f64::from(mean[1]) - alpha * 1.0).abs() < 1e-4, "{mean:?}");
    // The unvisited component keeps its mean; its weight shrinks toward the clip's (none).
    assert_eq!(adapted.mean(1).unwrap(), prior.mean(1).unwrap());
    // ŵ ∝ α·n_k/n + (1 − α)·w: 0.875 against 0.5.
    assert!((adapted.weights()[0] - 0.875 / 1.375).abs() < 1e-6, "{:?}", adapted.weights());
    assert_eq!(report.components_kept, 2);
    assert!((report.effective_components - 1.0).abs() < 1e-6);
    assert!((report.mean_adaptation - alpha).abs() < 1e-9);
    assert!(report.final_log_likelihood > report.prior_log_likelihood);
    // Dropping components the clip does not visit keeps only component 0.
    let dropping = AdaptConfig { min_frames_kept: 1.0, ..config };
    let (kept, report) = prior.adapt(&data, &dropping).unwrap();
    assert_eq!((kept.components(), report.kept[0].prior_index), (1, 0));
}

#[test]
fn adaptation_splits_a_clip_over_the_components_it_visits() {
    let prior = two_far_components();
    // Pairs of frames alternate between the components: (0.5, 0) twice, then (99, 0.5) and (99, 0.7).
    let data: Vec<f32> = (0..20)
        .flat_map(|i| if (i / 2) % 2 == 0 { [0.5, 0.0] } else { [99.0, if i % 2 == 0 { 0.5 } else { 0.7 }] })
        .collect();
    let strided = AdaptConfig { relevance_factor: 0.0, iterations: 2, max_rows: 10, ..AdaptConfig::default() };
    let (adapted, report) = prior.adapt(&data, &strided).unwrap();
    assert!((report.effective_components - 2.0).abs() < 1e-6, "{}", report.effective_components);
    assert_eq!(report.row_stride, 2);
    // r = 0: each mean is the clip mean of the frames read (stride 2 reads (99, 0.5), never (99, 0.7)).
    assert!((adapted.mean(1).unwrap()[1] - 0.5).abs() < 1e-5);
    assert!((report.kept[0].frames - 10.0).abs() < 1e-6, "each read frame counts for two: {:?}", report.kept);
    let every = AdaptConfig { relevance_factor: 0.0, iterations: 2, ..AdaptConfig::default() };
    let (adapted, report) = prior.adapt(&data, &every).unwrap();
    assert!((adapted.mean(1).unwrap()[1] - 0.6).abs() < 1e-5);
    assert_eq!(report.row_stride, 1);
}

#[test]
fn adaptation_covariances_follow_the_clip_spread_and_bad_input_is_an_error() {
    let prior = two_far_components();
    // Spread ±2 along x around the origin: the adapted variance grows from 1 toward 4.
    let data: Vec<f32> = (0..40).flat_map(|i| [if i % 2 == 0 { 2.0 } else { -2.0 }, 0.0]).collect();
    let config = AdaptConfig { adapt_covariances: true, relevance_factor: 4.0, ..AdaptConfig::default() };
    let (adapted, _) = prior.adapt(&data, &config).unwrap();
    let variance = adapted.covariance(0).unwrap()[0];
    assert!(variance > 3.0 && variance < 4.0, "{variance}");
    assert!(matches!(prior.adapt(&[1.0, 2.0, 3.0], &config), Err(GmmError::RaggedData { .. })));
    assert!(matches!(prior.adapt(&[f32::NAN, 0.0], &config), Err(GmmError::NoFiniteRows { skipped: 1 })));
    assert!(prior.adapt(&[], &config).is_err());
    let (_, report) = prior.adapt(&[f32::NAN, 0.0, 0.0, 0.0], &config).unwrap();
    assert_eq!((report.rows_used, report.rows_skipped), (1, 1));
    let bad = AdaptConfig { relevance_factor: f64::NAN, ..AdaptConfig::default() };
    assert!(matches!(prior.adapt(&data, &bad), Err(GmmError::InvalidConfig(_))));
}

#[test]
fn a_diagonal_fit_has_no_off_diagonal_terms() {
    let mut rng = Rng::new(3);
    let data = sample(&mut rng, 200, &[1.0], &[0.0, 0.0], &[1.0, 0.0, 0.8, 0.6]);
    let config = FitConfig { components: 1, shrinkage: Shrinkage::Diagonal, ..FitConfig::default() };
    let (gmm, _) = Gmm::fit(&data, 2, &config).unwrap();
    let c = gmm.covariance(0).unwrap();
    assert_eq!((c[1], c[2]), (0.0, 0.0));
    assert!(c[0] > 0.5 && c[3] > 0.5, "{c:?}");
}

/// Two components: 10 apart in channel 0 (the "phase"), 50 apart in channel 1 (the "style").
fn phase_and_style_components() -> Gmm {
    two_unit_components([0.0, 0.0], [10.0, 50.0])
}

#[test]
fn a_selection_picks_the_nearest_component_on_its_channels_and_survives_the_files() {
    let gmm = phase_and_style_components();
    let mut scratch = gmm.scratch();
    // On both channels (9.5, 1) is nearest component 0 (channel 1 dominates) ...
    assert_eq!(gmm.nearest(&[9.5, 1.0], &mut scratch).unwrap().0, 0);
    let selected = gmm.clone().with_selection(&[0]).unwrap();
    assert_eq!(selected.selection_channels(), Some(&[0][..]));
    let mut scratch = selected.scratch();
    // ... on channel 0 alone, component 1, at distance 0.5.
    let (k, distance) = selected.nearest(&[9.5, 1.0], &mut scratch).unwrap();
    assert_eq!(k, 1);
    assert!((distance - 0.5).abs() < 1e-6, "{distance}");
    assert!(selected.nearest(&[f32::NAN, 0.0], &mut scratch).is_err());
    assert!(selected.nearest(&[1.0], &mut scratch).is_err());
    // A default scratch works too (it is sized on first use).
    assert_eq!(selected.nearest(&[9.5, 1.0], &mut GmmScratch::default()).unwrap().0, 1);
    // The marginal keeps the weights and takes μ_S, Σ_SS.
    let marginal = gmm.marginal(&[1]).unwrap();
    assert_eq!((marginal.dim(), marginal.mean(1).unwrap()), (1, &[50.0f32][..]));
    assert!(gmm.marginal(&[]).is_err() && gmm.marginal(&[2]).is_err());
    assert!(gmm.clone().with_selection(&[5]).is_err());
    // Both files keep the selection; a mixture without one still writes version 1.
    assert_eq!(Gmm::from_json(&selected.to_json()).unwrap(), selected);
    let bytes = selected.to_bytes();
    assert_eq!(Gmm::from_bytes(&bytes).unwrap(), selected);
    assert_eq!(u32::from_le_bytes([bytes[4], bytes[5], bytes[6], bytes[7]]), 2);
    assert_eq!(gmm.to_bytes()[4], 1);
    assert!(Gmm::from_bytes(&bytes[..bytes.len() - 4]).is_err(), "a selection shorter than its count");
    let mut bad_channel = bytes.clone();
    let last = bad_channel.len() - 4;
    bad_channel[last..].copy_from_slice(&9u32.to_le_bytes());
    assert!(Gmm::from_bytes(&bad_channel).is_err(), "a channel past the dimension");
    let mut v1_with_tail = gmm.to_bytes();
    v1_with_tail.extend_from_slice(&[0; 4]);
    assert!(Gmm::from_bytes(&v1_with_tail).is_err());
    // Clearing the selection restores the full-channel rule.
    assert_eq!(selected.with_selection(&[]).unwrap(), gmm);
}

#[test]
fn adaptation_assigned_on_some_channels_moves_every_channel_of_the_components_by_phase() {
    let prior = phase_and_style_components();
    // The clip's "phase" (channel 0) alternates between the two components' 0 and 10, with a "style" of 20 in
    // channel 1 that neither component has.
    let data: Vec<f32> = (0..40).flat_map(|i| [if i % 2 == 0 { 0.0 } else { 10.0 }, 20.0]).collect();
    let by_phase =
        AdaptConfig { relevance_factor: 0.0, iterations: 2, assign_channels: Some(&[0]), ..AdaptConfig::default() };
    let (adapted, report) = prior.adapt(&data, &by_phase).unwrap();
    // Half the frames each: both components kept and moved to the clip's style, each at its own phase.
    assert!((report.effective_components - 2.0).abs() < 1e-3, "{}", report.effective_components);
    assert!((adapted.mean(0).unwrap()[1] - 20.0).abs() < 1e-3 && adapted.mean(0).unwrap()[0].abs() < 1e-3);
    assert!((adapted.mean(1).unwrap()[1] - 20.0).abs() < 1e-3 && (adapted.mean(1).unwrap()[0] - 10.0).abs() < 1e-3);
    // On all channels the style decides: every frame lands on component 0 (20 is nearer 0 than 50), whose
    // mean averages the two phases away.
    let on_all = AdaptConfig { assign_channels: None, ..by_phase };
    let (adapted, report) = prior.adapt(&data, &on_all).unwrap();
    assert!((report.effective_components - 1.0).abs() < 1e-3, "{}", report.effective_components);
    assert!((adapted.mean(0).unwrap()[0] - 5.0).abs() < 1e-3);
    let bad = AdaptConfig { assign_channels: Some(&[3]), ..by_phase };
    assert!(prior.adapt(&data, &bad).is_err());
}
