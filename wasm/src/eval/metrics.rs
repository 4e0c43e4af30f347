//! Metrics of supplementary D, defined as in WANDR's evaluator (`../shared/seed/NOTES.md`): success rate (SR,
//! within 10 cm at any frame), distance to goal (DTG, minimum over time), foot skate (FS, the lowest foot joint
//! sliding more than 0.667 cm per frame at 30 fps) and the GMD/OmniControl skating ratio.
//!
//! With a skeleton instead of a mesh, "the lowest point of the body" is the lowest of the four foot joints
//! (ankles and toes), per frame.

use glam::Vec3;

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

fn lowest_foot(frame: &[Vec3; JOINT_COUNT]) -> usize {
    let mut best = FOOT_JOINTS[0].index();
    for j in FOOT_JOINTS {
        if frame[j.index()].z < frame[best].z {
            best = j.index();
        }
    }
    best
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
            let j = lowest_foot(&w[1]);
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

/// Mean and the half-width of its 95 % confidence interval (normal approximation, 1.96 standard errors).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Estimate {
    pub mean: f64,
    pub ci95: f64,
    pub n: usize,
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

    #[test]
    fn confidence_interval_of_a_known_sample() {
        let e = estimate(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(e.mean, 2.5);
        assert!((e.ci95 - 1.96 * (1.6666666f64 / 4.0).sqrt()).abs() < 1e-6);
    }
}
