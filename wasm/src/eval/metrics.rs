//! Metrics of supplementary D, defined as in WANDR's evaluator (`../shared/seed/NOTES.md`): success rate (SR,
//! within 10 cm at any frame), distance to goal (DTG, minimum over time), foot skate (FS, the lowest foot joint
//! sliding more than 0.667 cm per frame at 30 fps) and the GMD/OmniControl skating ratio.
//!
//! With a skeleton instead of a mesh, "the lowest point of the body" is the lowest of the four foot joints
//! (ankles and toes), per frame.
//!
//! In-betweening (Harvey et al. 2020, supplementary D.4): keyframe error, L2P (global positions normalised per
//! channel), L2Q (global quaternions) and NPSS (power-spectrum similarity, Gopalakrishnan et al. 2019).

use glam::{Quat, Vec3};

use crate::contact;
use crate::skeleton::{CanonicalJoint, FOOT_JOINTS, JOINT_COUNT};

pub const SUCCESS_RADIUS_M: f32 = 0.10;
/// 0.667 cm per frame at 30 fps, i.e. 0.2 m/s.
pub const FOOT_SKATE_M_PER_FRAME_AT_30FPS: f32 = 0.00667;
pub const SKATING_HEIGHT_M: f32 = 0.05;
pub const SKATING_SPEED_M_PER_S: f32 = 0.5;

/// Reaching metrics of one controlled joint over one clip.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reach {
    pub success: bool,
    pub min_distance_m: f32,
    /// First frame within the success radius.
    pub first_success_frame: Option<usize>,
}

/// SR and DTG of `joint` toward `goal` over `frames` (each `JOINT_COUNT` world positions). Non-finite frames
/// never count as reaching.
pub fn reach(frames: &[[Vec3; JOINT_COUNT]], joint: CanonicalJoint, goal: Vec3) -> Reach {
    let mut min_distance_m = f32::INFINITY;
    let mut first_success_frame = None;
    for (t, f) in frames.iter().enumerate() {
        let d = f[joint.index()].distance(goal);
        if d.is_finite() {
            min_distance_m = min_distance_m.min(d);
            if d <= SUCCESS_RADIUS_M && first_success_frame.is_none() {
                first_success_frame = Some(t);
            }
        }
    }
    Reach { success: first_success_frame.is_some(), min_distance_m, first_success_frame }
}

/// FS: the fraction of frame transitions in which the lowest foot joint (chosen at the later frame) moves more
/// than 0.667 cm horizontally, the threshold scaled from 30 fps to `fps`.
pub fn foot_skate(frames: &[[Vec3; JOINT_COUNT]], fps: f32) -> f32 {
    if frames.len() < 2 {
        return 0.0;
    }
    let threshold = FOOT_SKATE_M_PER_FRAME_AT_30FPS * 30.0 / fps;
    let sliding = frames
        .windows(2)
        .filter(|w| {
            let j = contact::lowest_foot_joint(&w[1]).0;
            (w[1][j] - w[0][j]).truncate().length() > threshold
        })
        .count();
    sliding as f32 / (frames.len() - 1) as f32
}

/// The GMD skating ratio: a foot joint below 5 cm in two consecutive frames while its horizontal speed exceeds
/// 0.5 m/s both in that frame and as a 5-frame moving average; the fraction of frames where any foot skates.
pub fn skating_ratio(frames: &[[Vec3; JOINT_COUNT]], fps: f32) -> f32 {
    if frames.len() < 2 {
        return 0.0;
    }
    let n = frames.len() - 1;
    let mut skating = vec![false; n];
    for j in FOOT_JOINTS {
        let j = j.index();
        let speed: Vec<f32> = frames.windows(2).map(|w| (w[1][j] - w[0][j]).truncate().length() * fps).collect();
        for t in 0..n {
            let low = frames[t][j].z < SKATING_HEIGHT_M && frames[t + 1][j].z < SKATING_HEIGHT_M;
            let lo = t.saturating_sub(2);
            let hi = (t + 3).min(n);
            let average = speed[lo..hi].iter().sum::<f32>() / (hi - lo) as f32;
            if low && speed[t] > SKATING_SPEED_M_PER_S && average > SKATING_SPEED_M_PER_S {
                skating[t] = true;
            }
        }
    }
    skating.iter().filter(|&&s| s).count() as f32 / n as f32
}

/// Mean distance of the 22 joints between two frames, metres (the keyframe error at the last frame).
pub fn mean_joint_error_m(generated: &[Vec3; JOINT_COUNT], truth: &[Vec3; JOINT_COUNT]) -> f32 {
    generated.iter().zip(truth).map(|(g, t)| g.distance(*t)).sum::<f32>() / JOINT_COUNT as f32
}

/// L2P: per frame, the L2 norm over all 66 channels of the position difference, each channel divided by its
/// standard deviation `std_m` (joint-major, xyz); the mean over frames. Frames are paired up to the shorter.
pub fn l2p(generated: &[[Vec3; JOINT_COUNT]], truth: &[[Vec3; JOINT_COUNT]], std_m: &[f32; JOINT_COUNT * 3]) -> f64 {
    let n = generated.len().min(truth.len());
    if n == 0 {
        return f64::NAN;
    }
    let mut total = 0.0f64;
    for (g, t) in generated.iter().zip(truth) {
        let mut sum_sq = 0.0f64;
        for j in 0..JOINT_COUNT {
            let d = (g[j] - t[j]).to_array();
            for c in 0..3 {
                let s = std_m[j * 3 + c].max(1e-6) as f64;
                sum_sq += (d[c] as f64 / s).powi(2);
            }
        }
        total += sum_sq.sqrt();
    }
    total / n as f64
}

/// L2Q: per frame, the L2 norm over the 22 joints' global quaternions (4 components each) of their difference,
/// each generated quaternion taken in the hemisphere of its ground truth (q and −q are one rotation); the mean
/// over frames.
pub fn l2q(generated: &[[Quat; JOINT_COUNT]], truth: &[[Quat; JOINT_COUNT]]) -> f64 {
    let n = generated.len().min(truth.len());
    if n == 0 {
        return f64::NAN;
    }
    let mut total = 0.0f64;
    for (g, t) in generated.iter().zip(truth) {
        let mut sum_sq = 0.0f64;
        for j in 0..JOINT_COUNT {
            let q = if g[j].dot(t[j]) < 0.0 { -g[j] } else { g[j] };
            sum_sq += (q - t[j]).length_squared() as f64;
        }
        total += sum_sq.sqrt();
    }
    total / n as f64
}

/// The 88 NPSS channels of a sequence of global rotations: each joint's quaternion (x, y, z, w), made
/// continuous in time (a quaternion is flipped when it points away from the previous frame's), frame-major.
pub fn quaternion_channels(rotations: &[[Quat; JOINT_COUNT]]) -> Vec<f32> {
    let mut out = Vec::with_capacity(rotations.len() * JOINT_COUNT * 4);
    let mut previous = [Quat::IDENTITY; JOINT_COUNT];
    for (t, frame) in rotations.iter().enumerate() {
        for j in 0..JOINT_COUNT {
            let q = if t > 0 && frame[j].dot(previous[j]) < 0.0 { -frame[j] } else { frame[j] };
            previous[j] = q;
            out.extend_from_slice(&q.to_array());
        }
    }
    out
}

/// One sequence's share of NPSS: Σ_c w_c·EMD_c and Σ_c w_c over its channels, so sequences pool into
/// `NPSS = Σ weighted_emd / Σ weight` (LAFAN1's benchmark averages over all sequences and channels at once).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NpssTerms {
    pub weighted_emd: f64,
    pub weight: f64,
}

impl NpssTerms {
    pub fn value(&self) -> f64 {
        if self.weight > 0.0 {
            self.weighted_emd / self.weight
        } else {
            0.0
        }
    }
}

/// NPSS terms of `generated` against `truth`, both `frames × channels` (frame-major). Per channel: the power
/// spectrum |DFT|² over time (all `frames` bins, as LAFAN1's benchmark), normalised to sum 1, its cumulative sum;
/// EMD = Σ_k |CDF_gen(k) − CDF_truth(k)|; weight = the truth's total power. A channel whose generated power is
/// zero counts as an all-zero CDF. Unlike LAFAN1's `fast_npss`, which squares only the real part of the DFT,
/// this is the proper power spectrum of the original NPSS.
pub fn npss_terms(generated: &[f32], truth: &[f32], channels: usize) -> NpssTerms {
    if channels == 0 || generated.len() != truth.len() || truth.len() % channels != 0 {
        return NpssTerms::default();
    }
    let frames = truth.len() / channels;
    if frames == 0 {
        return NpssTerms::default();
    }
    let (cos, sin): (Vec<f64>, Vec<f64>) = (0..frames)
        .map(|m| {
            let a = -std::f64::consts::TAU * m as f64 / frames as f64;
            (a.cos(), a.sin())
        })
        .unzip();
    let power = |data: &[f32], c: usize, out: &mut Vec<f64>| {
        out.clear();
        for k in 0..frames {
            let (mut re, mut im) = (0.0f64, 0.0f64);
            for t in 0..frames {
                let x = data[t * channels + c] as f64;
                let m = (k * t) % frames;
                re += x * cos[m];
                im += x * sin[m];
            }
            out.push(re * re + im * im);
        }
    };
    let (mut pg, mut pt) = (Vec::with_capacity(frames), Vec::with_capacity(frames));
    let mut terms = NpssTerms::default();
    for c in 0..channels {
        power(generated, c, &mut pg);
        power(truth, c, &mut pt);
        let (total_g, total_t) = (pg.iter().sum::<f64>(), pt.iter().sum::<f64>());
        if !(total_t > 0.0) || !total_t.is_finite() {
            continue;
        }
        let (mut cdf_g, mut cdf_t, mut emd) = (0.0f64, 0.0f64, 0.0f64);
        for k in 0..frames {
            if total_g > 0.0 && total_g.is_finite() {
                cdf_g += pg[k] / total_g;
            }
            cdf_t += pt[k] / total_t;
            emd += (cdf_g - cdf_t).abs();
        }
        terms.weighted_emd += total_t * emd;
        terms.weight += total_t;
    }
    terms
}

/// Mean and the half-width of its 95 % confidence interval (normal approximation, 1.96 standard errors).
/// NaN (an empty sample, or n = 1 for the interval) is written as JSON `null` and read back as NaN.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Estimate {
    #[serde(deserialize_with = "nan_from_null")]
    pub mean: f64,
    #[serde(deserialize_with = "nan_from_null")]
    pub ci95: f64,
    pub n: usize,
}

/// Reads a JSON number, or `null` (serde_json's spelling of NaN and infinity) as NaN.
pub fn nan_from_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(<Option<f64> as serde::Deserialize>::deserialize(d)?.unwrap_or(f64::NAN))
}

pub fn estimate(values: &[f64]) -> Estimate {
    let n = values.len();
    if n == 0 {
        return Estimate { mean: f64::NAN, ci95: f64::NAN, n };
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return Estimate { mean, ci95: f64::NAN, n };
    }
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1) as f64;
    Estimate { mean, ci95: 1.96 * (var / n as f64).sqrt(), n }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A body translated along +X at `speed_m_per_frame`, feet at `foot_z`.
    fn gliding(frames: usize, speed_m_per_frame: f32, foot_z: f32) -> Vec<[Vec3; JOINT_COUNT]> {
        (0..frames)
            .map(|t| {
                let mut f = [Vec3::new(0.0, 0.0, 1.0); JOINT_COUNT];
                for j in FOOT_JOINTS {
                    f[j.index()].z = foot_z;
                }
                for p in f.iter_mut() {
                    p.x += speed_m_per_frame * t as f32;
                }
                f
            })
            .collect()
    }

    #[test]
    fn reach_counts_any_frame_within_ten_centimetres() {
        let frames = gliding(30, 0.1, 0.0); // wrist at x = 0.1 t
        let r = reach(&frames, CanonicalJoint::RightWrist, Vec3::new(1.55, 0.0, 1.0));
        assert!(r.success);
        assert_eq!(r.first_success_frame, Some(15)); // x = 1.5, 5 cm away
        assert!(r.min_distance_m < 0.051);
        let miss = reach(&frames, CanonicalJoint::RightWrist, Vec3::new(1.5, 0.2, 1.0));
        assert!(!miss.success);
        assert!((miss.min_distance_m - 0.2).abs() < 1e-3);
    }

    #[test]
    fn standing_still_does_not_skate_and_gliding_does() {
        assert_eq!(foot_skate(&gliding(60, 0.0, 0.0), 30.0), 0.0);
        assert_eq!(foot_skate(&gliding(60, 0.01, 0.0), 30.0), 1.0);
        assert_eq!(foot_skate(&gliding(60, 0.005, 0.0), 30.0), 0.0);
        assert_eq!(skating_ratio(&gliding(60, 0.03, 0.02), 30.0), 1.0); // 0.9 m/s on the floor
        assert_eq!(skating_ratio(&gliding(60, 0.03, 0.2), 30.0), 0.0); // in the air
        assert_eq!(skating_ratio(&gliding(60, 0.01, 0.02), 30.0), 0.0); // 0.3 m/s
    }

    #[test]
    fn half_the_frames_sliding_is_fifty_percent() {
        let mut frames = gliding(61, 0.0, 0.0);
        for t in 31..61 {
            for p in frames[t].iter_mut() {
                p.x += 0.02 * (t - 30) as f32;
            }
        }
        assert!((foot_skate(&frames, 30.0) - 0.5).abs() < 1e-6);
    }

    fn sine_channels(frames: usize, cycles: f32, phase: f32) -> Vec<f32> {
        (0..frames).map(|t| (std::f32::consts::TAU * cycles * t as f32 / frames as f32 + phase).cos()).collect()
    }

    #[test]
    fn npss_of_identical_sequences_is_zero_and_of_shifted_frequencies_is_known() {
        let a = sine_channels(16, 2.0, 0.0);
        assert!(npss_terms(&a, &a, 1).value().abs() < 1e-12);
        // A phase shift leaves the power spectrum unchanged.
        assert!(npss_terms(&sine_channels(16, 2.0, 1.0), &a, 1).value().abs() < 1e-9);
        // Power at bins {2, 14} against {3, 13}: the CDFs differ by 0.5 at bins 2 and 13, EMD = 1.
        let b = sine_channels(16, 3.0, 0.0);
        assert!((npss_terms(&b, &a, 1).value() - 1.0).abs() < 1e-9);
        // Two channels pool by the truth's power: the zero-EMD channel with 4× the power weighs 4×.
        let mut two_truth = Vec::new();
        let mut two_gen = Vec::new();
        for t in 0..16 {
            two_truth.extend_from_slice(&[a[t], 2.0 * a[t]]);
            two_gen.extend_from_slice(&[b[t], 2.0 * a[t]]);
        }
        assert!((npss_terms(&two_gen, &two_truth, 2).value() - 1.0 / 5.0).abs() < 1e-9);
    }

    #[test]
    fn l2p_of_a_shifted_sequence_is_the_normalised_shift() {
        let truth = gliding(10, 0.02, 0.0);
        let shifted: Vec<_> = truth.iter().map(|f| f.map(|p| p + Vec3::new(0.3, 0.0, 0.0))).collect();
        let mut std = [1.0f32; JOINT_COUNT * 3];
        for j in 0..JOINT_COUNT {
            std[j * 3] = 0.5;
        }
        // Every joint moved 0.3 m in x with σ_x = 0.5: √(22 · 0.6²).
        let expected = (JOINT_COUNT as f64).sqrt() * 0.6;
        assert!((l2p(&shifted, &truth, &std) - expected).abs() < 1e-5);
        assert_eq!(l2p(&truth, &truth, &std), 0.0);
        assert!((mean_joint_error_m(&shifted[3], &truth[3]) - 0.3).abs() < 1e-6);
    }

    #[test]
    fn l2q_ignores_the_quaternion_sign_and_measures_a_known_rotation() {
        let truth = vec![[Quat::IDENTITY; JOINT_COUNT]; 3];
        let flipped = vec![[-Quat::IDENTITY; JOINT_COUNT]; 3];
        assert!(l2q(&flipped, &truth).abs() < 1e-9);
        // Rotating every joint by θ about Z: |q − 1| = 2 sin(θ/4) per joint, √22 times that per frame.
        let theta = 0.8f32;
        let turned = vec![[Quat::from_rotation_z(theta); JOINT_COUNT]; 3];
        let expected = (JOINT_COUNT as f64).sqrt() * 2.0 * (theta as f64 / 4.0).sin();
        assert!((l2q(&turned, &truth) - expected).abs() < 1e-5);
        // Continuity flips a sign change over time away, so the channels stay smooth.
        let channels = quaternion_channels(&[[Quat::IDENTITY; JOINT_COUNT], [-Quat::IDENTITY; JOINT_COUNT]]);
        assert_eq!(channels[JOINT_COUNT * 4 + 3], 1.0);
    }

    #[test]
    fn estimates_round_trip_through_json_with_nan_as_null() {
        let e = estimate(&[2.0]);
        let text = serde_json::to_string(&e).unwrap();
        assert!(text.contains("null"));
        let back: Estimate = serde_json::from_str(&text).unwrap();
        assert_eq!(back.mean, 2.0);
        assert!(back.ci95.is_nan());
    }

    #[test]
    fn confidence_interval_of_a_known_sample() {
        let e = estimate(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(e.mean, 2.5);
        assert!((e.ci95 - 1.96 * (1.6666666f64 / 4.0).sqrt()).abs() < 1e-6);
    }
}
