//! The naturalness report: statistics of generated motion beside the held-out split's, both computed by the same
//! code, so every number has its data baseline — foot skate by pelvis speed (NOTES.md's FS), planted-foot height
//! and penetration, joint angles and arm swing (with Wasserstein-1 distances), the reach envelope, idle drift,
//! cadence and jerk. Motions come from the engine (Algorithm 1 with the page's settings).

use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};

use crate::engine::Engine;
use crate::features::PoseState;
use crate::finishing::{self, Finisher, FinishingConfig};
use crate::intention::{Goal, GoalSet, InbetweenTarget};
use crate::rng::Rng;
use crate::skeleton::{CanonicalJoint as J, JOINT_COUNT};

use super::metrics::{FOOT_SKATE_M_PER_FRAME_AT_30FPS, SUCCESS_RADIUS_M};
use super::report::{cell, Machine, ModelInfo, RgfInfo};

/// The demo page's default feedback scale (`web/index.html`): the report measures what a visitor sees.
pub const PAGE_ALPHA: f32 = 0.01;

/// Pelvis-speed bins (m/s) for foot skate: standing, slow, walking (the 0.9–1.4 m/s), fast.
pub const SPEED_BINS_M_PER_S: [(f32, f32); 4] = [(0.0, 0.1), (0.1, 0.9), (0.9, 1.4), (1.4, f32::INFINITY)];
const WALK_BIN: usize = 2;
const STEP_DEAD_BAND_M: f32 = 0.05;

/// Right-wrist goals of the reach envelope: 0.5 m in front of the pelvis, at these heights.
pub const REACH_HEIGHTS_M: [f32; 7] = [0.3, 0.6, 0.9, 1.2, 1.5, 1.7, 1.9];
pub const REACH_FORWARD_M: f32 = 0.5;

/// The held-out arm keyframes that the in-betweening check aims at (names in `keyframes.json`).
pub const ARM_KEYFRAMES: [&str; 3] = ["both hands up", "right hand up", "left hand up"];

/// What a run generates; [`Settings::standard`] is the documented size, tests shrink it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    /// Seeds per scenario (the walk, idle, arrival and each reach height and keyframe).
    pub trials: usize,
    /// Length of one goal-driven walk, seconds.
    pub walk_secs: f32,
    /// Pelvis goals of the walk lie this far away, metres; a new one when the last is reached or after 8 s.
    pub walk_goal_distance_m: f32,
    /// Goal-free run from the standing start, seconds.
    pub idle_secs: f32,
    /// Arrival: a pelvis goal this far ahead, then this long held after arriving (within 0.3 m); the drift from
    /// the goal is measured after its first second.
    pub arrival_distance_m: f32,
    pub arrival_hold_secs: f32,
    /// Budget of one reach trial, seconds.
    pub reach_secs: f32,
    /// Frames of the in-betweening to each arm keyframe (2 s = 60).
    pub keyframe_frames: usize,
    pub seed: u64,
    /// With finishing: the finished pose becomes the model's next input (instead of the model's own state).
    #[serde(default)]
    pub feed_finished_back: bool,
}

impl Settings {
    pub fn standard() -> Settings {
        Settings {
            trials: 10,
            walk_secs: 30.0,
            walk_goal_distance_m: 4.0,
            idle_secs: 10.0,
            arrival_distance_m: 2.0,
            arrival_hold_secs: 5.0,
            reach_secs: 5.0,
            keyframe_frames: 60,
            seed: 1,
            feed_finished_back: false,
        }
    }
}

/// Per-frame samples of one set of motions (generated or real), before summarising.
#[derive(Clone, Debug, Default)]
pub struct Samples {
    frames_by_bin: [usize; 4],
    skating_by_bin: [usize; 4],
    /// Lowest-foot horizontal slide per frame while walking, cm per 30-fps frame.
    slide_walk_cm: Vec<f32>,
    /// Height of the lowest foot joint on frames where it moves slower than the FS threshold, cm.
    planted_height_cm: Vec<f32>,
    frames: usize,
    penetrating: usize,
    deepest_m: f32,
    /// Walking frames only.
    elbow_deg: Vec<f32>,
    knee_deg: Vec<f32>,
    trunk_lean_deg: Vec<f32>,
    head_forward_m: Vec<f32>,
    head_height_m: Vec<f32>,
    /// Wrist forward offset from its shoulder in arm lengths, minus the segment's mean (pooled swing).
    swing_sq_sum: f64,
    swing_count: usize,
    /// Seconds and steps at a steady (1-s mean) walking speed.
    walking_secs: f64,
    walking_steps: usize,
    jerk_m_per_s3: Vec<f32>,
    wrist_height_m: Vec<f32>,
    /// Per frame, the fastest joint's speed (central difference), m/s.
    joint_speed_m_per_s: Vec<f32>,
    /// The largest change of a bone's length from the motion's first frame, metres.
    bone_change_m: f32,
}

fn angle_deg(a: Vec3, b: Vec3) -> f32 {
    let d = a.normalize_or_zero().dot(b.normalize_or_zero()).clamp(-1.0, 1.0);
    d.acos().to_degrees()
}

/// The body's forward direction from the hips: left hip minus right hip, crossed with up (Z), horizontal.
fn forward_of(f: &[Vec3; JOINT_COUNT]) -> Vec3 {
    let across = f[J::LeftHip.index()] - f[J::RightHip.index()];
    across.cross(Vec3::Z).truncate().normalize_or_zero().extend(0.0)
}

fn bin_of(speed_m_per_s: f32) -> Option<usize> {
    SPEED_BINS_M_PER_S.iter().position(|&(lo, hi)| speed_m_per_s >= lo && speed_m_per_s < hi)
}

impl Samples {
    /// Adds one contiguous motion (world positions, Z-up, metres) at `fps`.
    pub fn add(&mut self, frames: &[[Vec3; JOINT_COUNT]], fps: f32) {
        let n = frames.len();
        if n < 3 || !(fps > 0.0) {
            return;
        }
        let finite = |f: &[Vec3; JOINT_COUNT]| f.iter().all(|p| p.is_finite());
        let skate_threshold_m = FOOT_SKATE_M_PER_FRAME_AT_30FPS * 30.0 / fps;
        if let Some(first) = frames.iter().find(|f| finite(f)) {
            let rest = crate::skeleton::bone_lengths_m(first);
            for f in frames.iter().filter(|f| finite(f)) {
                for (a, b) in crate::skeleton::bone_lengths_m(f).iter().zip(&rest) {
                    self.bone_change_m = self.bone_change_m.max((a - b).abs());
                }
            }
        }
        let mut swing = Vec::new();
        let mut swing_side: Option<bool> = None;
        for t in 1..n - 1 {
            let (prev, f, next) = (&frames[t - 1], &frames[t], &frames[t + 1]);
            if !(finite(prev) && finite(f) && finite(next)) {
                continue;
            }
            let pelvis = J::Pelvis.index();
            let fastest = (0..JOINT_COUNT).map(|k| (next[k] - prev[k]).length() * fps / 2.0).fold(0.0, f32::max);
            self.joint_speed_m_per_s.push(fastest);
            let speed = (next[pelvis] - prev[pelvis]).truncate().length() * fps / 2.0;
            let Some(bin) = bin_of(speed) else { continue };
            self.frames += 1;
            self.frames_by_bin[bin] += 1;
            let j = crate::contact::lowest_foot_joint(f).0;
            let slide_m = (f[j] - prev[j]).truncate().length();
            if slide_m > skate_threshold_m {
                self.skating_by_bin[bin] += 1;
            } else {
                self.planted_height_cm.push(f[j].z * 100.0);
            }
            if f[j].z < -0.01 {
                self.penetrating += 1;
            }
            self.deepest_m = self.deepest_m.min(f[j].z);
            for w in [J::LeftWrist, J::RightWrist] {
                self.wrist_height_m.push(f[w.index()].z);
            }
            if t + 2 < n && finite(&frames[t + 2]) {
                let mut jerk = 0.0;
                for k in 0..JOINT_COUNT {
                    let d3 = frames[t + 2][k] - 3.0 * next[k] + 3.0 * f[k] - prev[k];
                    jerk += d3.length() * fps * fps * fps;
                }
                self.jerk_m_per_s3.push(jerk / JOINT_COUNT as f32);
            }
            let forward = forward_of(f);
            // Cadence is binned by the pelvis speed over a second: within a stride the speed swings by ±30 %,
            // in phase with the steps, so the instantaneous bin would over-count them.
            let half = ((fps * 0.5).round() as usize).max(1);
            let (a, b) = (t.saturating_sub(half), (t + half).min(n - 1));
            let steady = (frames[b][pelvis] - frames[a][pelvis]).truncate().length() * fps / (b - a) as f32;
            let in_walk = bin_of(steady) == Some(WALK_BIN);
            // A step is the swing foot passing the stance foot: the sign of the ankles' forward gap flips
            // (with a 5-cm dead band so that standing feet side by side never count).
            let gap = (f[J::LeftAnkle.index()] - f[J::RightAnkle.index()]).dot(forward);
            if gap.abs() > STEP_DEAD_BAND_M {
                let side = gap > 0.0;
                if in_walk && swing_side.is_some_and(|s| s != side) {
                    self.walking_steps += 1;
                }
                swing_side = Some(side);
            }
            if in_walk {
                self.walking_secs += 1.0 / fps as f64;
            }
            if bin != WALK_BIN {
                continue;
            }
            self.slide_walk_cm.push(slide_m * 100.0 * fps / 30.0);

            for (s, e, w) in
                [(J::LeftShoulder, J::LeftElbow, J::LeftWrist), (J::RightShoulder, J::RightElbow, J::RightWrist)]
            {
                let (s, e, w) = (f[s.index()], f[e.index()], f[w.index()]);
                self.elbow_deg.push(angle_deg(e - s, w - e));
                let arm_m = (e - s).length() + (w - e).length();
                if arm_m > 1e-3 {
                    swing.push((w - s).dot(forward) / arm_m);
                }
            }
            for (h, k, a) in [(J::LeftHip, J::LeftKnee, J::LeftAnkle), (J::RightHip, J::RightKnee, J::RightAnkle)] {
                let (h, k, a) = (f[h.index()], f[k.index()], f[a.index()]);
                self.knee_deg.push(angle_deg(k - h, a - k));
            }
            let trunk = f[J::Neck.index()] - f[pelvis];
            self.trunk_lean_deg.push(trunk.dot(forward).atan2(trunk.z).to_degrees());
            self.head_forward_m.push((f[J::Head.index()] - f[pelvis]).dot(forward));
            self.head_height_m.push(f[J::Head.index()].z);
        }
        if !swing.is_empty() {
            let mean = swing.iter().sum::<f32>() / swing.len() as f32;
            self.swing_sq_sum += swing.iter().map(|s| ((s - mean) as f64).powi(2)).sum::<f64>();
            self.swing_count += swing.len();
        }
    }

    pub fn summary(&self) -> Stats {
        let mean =
            |v: &[f32]| if v.is_empty() { f64::NAN } else { v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64 };
        Stats {
            frames: self.frames,
            foot_skate_by_speed: SPEED_BINS_M_PER_S
                .iter()
                .enumerate()
                .map(|(i, &(lo, hi))| SpeedBin {
                    from_m_per_s: lo,
                    to_m_per_s: hi.is_finite().then_some(hi),
                    frames: self.frames_by_bin[i],
                    foot_skate: ratio(self.skating_by_bin[i], self.frames_by_bin[i]),
                })
                .collect(),
            walking_slide_cm_per_frame_median: quantile(&self.slide_walk_cm, 0.5),
            planted_foot_height_cm_median: quantile(&self.planted_height_cm, 0.5),
            penetration_fraction: ratio(self.penetrating, self.frames),
            deepest_foot_cm: if self.frames > 0 { self.deepest_m as f64 * 100.0 } else { f64::NAN },
            elbow_flexion_deg_mean: mean(&self.elbow_deg),
            knee_flexion_deg_mean: mean(&self.knee_deg),
            trunk_lean_deg_mean: mean(&self.trunk_lean_deg),
            head_forward_m_mean: mean(&self.head_forward_m),
            head_height_m_mean: mean(&self.head_height_m),
            arm_swing_arm_lengths: if self.swing_count > 1 {
                (self.swing_sq_sum / (self.swing_count - 1) as f64).sqrt()
            } else {
                f64::NAN
            },
            cadence_steps_per_s: if self.walking_secs > 1.0 {
                self.walking_steps as f64 / self.walking_secs
            } else {
                f64::NAN
            },
            jerk_m_per_s3_median: quantile(&self.jerk_m_per_s3, 0.5),
            wrist_height_m_max: self.wrist_height_m.iter().copied().fold(f32::NEG_INFINITY, f32::max) as f64,
            wrist_height_m_min: self.wrist_height_m.iter().copied().fold(f32::INFINITY, f32::min) as f64,
            joint_speed_m_per_s_p999: quantile(&self.joint_speed_m_per_s, 0.999),
            joint_speed_m_per_s_max: quantile(&self.joint_speed_m_per_s, 1.0),
            bone_length_change_mm_max: if self.frames > 0 { self.bone_change_m as f64 * 1000.0 } else { f64::NAN },
        }
    }

    /// Wasserstein-1 distances of the walking-frame distributions, `self` against `data`.
    pub fn distances_to(&self, data: &Samples) -> Vec<FeatureDistance> {
        [
            ("elbow flexion (deg)", &self.elbow_deg, &data.elbow_deg),
            ("knee flexion (deg)", &self.knee_deg, &data.knee_deg),
            ("trunk lean (deg)", &self.trunk_lean_deg, &data.trunk_lean_deg),
            ("head forward of pelvis (m)", &self.head_forward_m, &data.head_forward_m),
            ("head height (m)", &self.head_height_m, &data.head_height_m),
            ("lowest-foot slide (cm/frame)", &self.slide_walk_cm, &data.slide_walk_cm),
        ]
        .into_iter()
        .map(|(feature, a, b)| FeatureDistance { feature: feature.to_string(), wasserstein1: wasserstein1(a, b) })
        .collect()
    }
}

fn ratio(a: usize, b: usize) -> f64 {
    if b == 0 {
        f64::NAN
    } else {
        a as f64 / b as f64
    }
}

/// The `q` quantile of `values` (linear interpolation; NaN when empty). Sorts a copy.
pub fn quantile(values: &[f32], q: f64) -> f64 {
    let mut v: Vec<f32> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f32::total_cmp);
    quantile_sorted(&v, q)
}

fn quantile_sorted(v: &[f32], q: f64) -> f64 {
    let at = q.clamp(0.0, 1.0) * (v.len() - 1) as f64;
    let (lo, hi) = (at.floor() as usize, at.ceil() as usize);
    let w = at - lo as f64;
    v[lo] as f64 * (1.0 - w) + v[hi] as f64 * w
}

/// Wasserstein-1 distance of two 1-D empirical distributions: the mean gap of their quantile functions,
/// on 200 evenly spaced levels (NaN when either is empty).
pub fn wasserstein1(a: &[f32], b: &[f32]) -> f64 {
    let sorted = |x: &[f32]| {
        let mut v: Vec<f32> = x.iter().copied().filter(|x| x.is_finite()).collect();
        v.sort_by(f32::total_cmp);
        v
    };
    let (a, b) = (sorted(a), sorted(b));
    if a.is_empty() || b.is_empty() {
        return f64::NAN;
    }
    const LEVELS: usize = 200;
    (0..LEVELS)
        .map(|i| {
            let q = (i as f64 + 0.5) / LEVELS as f64;
            (quantile_sorted(&a, q) - quantile_sorted(&b, q)).abs()
        })
        .sum::<f64>()
        / LEVELS as f64
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SpeedBin {
    pub from_m_per_s: f32,
    /// None: no upper bound.
    pub to_m_per_s: Option<f32>,
    pub frames: usize,
    #[serde(deserialize_with = "super::metrics::nan_from_null")]
    pub foot_skate: f64,
}

/// The summary of one set of motions. NaN (JSON null) where a set has no frames of that kind.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    pub frames: usize,
    pub foot_skate_by_speed: Vec<SpeedBin>,
    #[serde(deserialize_with = "super::metrics::nan_from_null")]
    pub walking_slide_cm_per_frame_median: f64,
    #[serde(deserialize_with = "super::metrics::nan_from_null")]
    pub planted_foot_height_cm_median: f64,
    #[serde(deserialize_with = "super::metrics::nan_from_null")]
    pub penetration_fraction: f64,
    #[serde(deserialize_with = "super::metrics::nan_from_null")]
    pub deepest_foot_cm: f64,
    #[serde(deserialize_with = "super::metrics::nan_from_null")]
    pub elbow_flexion_deg_mean: f64,
    #[serde(deserialize_with = "super::metrics::nan_from_null")]
    pub knee_flexion_deg_mean: f64,
    #[serde(deserialize_with = "super::metrics::nan_from_null")]
    pub trunk_lean_deg_mean: f64,
    #[serde(deserialize_with = "super::metrics::nan_from_null")]
    pub head_forward_m_mean: f64,
    #[serde(deserialize_with = "super::metrics::nan_from_null")]
    pub head_height_m_mean: f64,
    #[serde(deserialize_with = "super::metrics::nan_from_null")]
    pub arm_swing_arm_lengths: f64,
    #[serde(deserialize_with = "super::metrics::nan_from_null")]
    pub cadence_steps_per_s: f64,
    #[serde(deserialize_with = "super::metrics::nan_from_null")]
    pub jerk_m_per_s3_median: f64,
    #[serde(deserialize_with = "super::metrics::nan_from_null")]
    pub wrist_height_m_max: f64,
    #[serde(deserialize_with = "super::metrics::nan_from_null")]
    pub wrist_height_m_min: f64,
    /// The fastest joint per frame: its 99.9th percentile and maximum over frames, m/s.
    #[serde(default = "nan", deserialize_with = "super::metrics::nan_from_null")]
    pub joint_speed_m_per_s_p999: f64,
    #[serde(default = "nan", deserialize_with = "super::metrics::nan_from_null")]
    pub joint_speed_m_per_s_max: f64,
    /// The largest change of a bone's length within one motion, millimetres.
    #[serde(default = "nan", deserialize_with = "super::metrics::nan_from_null")]
    pub bone_length_change_mm_max: f64,
}

fn nan() -> f64 {
    f64::NAN
}

impl Stats {
    fn walking_foot_skate(&self) -> f64 {
        self.foot_skate_by_speed.get(WALK_BIN).map_or(f64::NAN, |b| b.foot_skate)
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FeatureDistance {
    pub feature: String,
    #[serde(deserialize_with = "super::metrics::nan_from_null")]
    pub wasserstein1: f64,
}

/// Right-wrist goals at one height, 0.5 m in front.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReachRow {
    pub height_m: f32,
    pub trials: usize,
    pub reached_fraction: f64,
    /// Median over trials of the closest approach, cm.
    pub closest_cm_median: f64,
    /// Highest and lowest right-wrist height over all trials, metres.
    pub wrist_height_m_max: f64,
    pub wrist_height_m_min: f64,
}

/// Goals a standing person could touch: one joint's goal placed from the standing start, reached (within the
/// success radius) and held (within [`HOLD_RADIUS_M`] for [`HOLD_SECS`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TouchRow {
    pub joint: String,
    /// In front of the joint's limb root (wrists: the pelvis; head: the head; ankles: the pelvis), metres.
    pub forward_m: f32,
    /// Height of the goal above the floor, metres (head goals: standing head height plus `offset_m`).
    pub height_m: f32,
    pub offset_m: f32,
    pub trials: usize,
    pub reached_fraction: f64,
    pub held_fraction: f64,
    pub closest_cm_median: f64,
}

/// A touch is held when the joint stays this close to its goal for this long.
pub const HOLD_RADIUS_M: f32 = 0.05;
pub const HOLD_SECS: f32 = 3.0;
/// Budget of a touch trial: time to get there, then the hold.
pub const TOUCH_SECS: f32 = 8.0;
/// The touch grid: right-wrist goals in front of the standing pelvis at these distances and heights …
pub const TOUCH_WRIST_FORWARD_M: [f32; 3] = [0.3, 0.5, 0.7];
pub const TOUCH_WRIST_HEIGHTS_M: [f32; 4] = [0.9, 1.2, 1.4, 1.6];
/// … head goals this far in front of the standing head, above (+) or below (−) its height …
pub const TOUCH_HEAD_FORWARD_M: f32 = 0.2;
pub const TOUCH_HEAD_OFFSETS_M: [f32; 4] = [0.15, 0.0, -0.2, -0.4];
/// … and right-ankle goals in front of the pelvis at these heights.
pub const TOUCH_ANKLE_FORWARD_M: f32 = 0.4;
pub const TOUCH_ANKLE_HEIGHTS_M: [f32; 3] = [0.1, 0.3, 0.5];

/// Drift of the pelvis (horizontal), metres, over trials.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Drift {
    pub trials: usize,
    #[serde(deserialize_with = "super::metrics::nan_from_null")]
    pub median_m: f64,
    #[serde(deserialize_with = "super::metrics::nan_from_null")]
    pub max_m: f64,
    /// Share of trials under the target's bound.
    #[serde(deserialize_with = "super::metrics::nan_from_null")]
    pub within_fraction: f64,
    pub bound_m: f32,
    /// Mean head height over the measured frames (m): a body that stands on bent legs stands lower.
    #[serde(default = "nan", deserialize_with = "super::metrics::nan_from_null")]
    pub head_height_m: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct KeyframeRow {
    pub name: String,
    pub trials: usize,
    /// Mean over trials of the two wrists' distance to the keyframe's at its frame, cm.
    pub wrist_error_cm_mean: f64,
}

/// One of the targets for the model alone, checked.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Target {
    pub name: String,
    pub value: f64,
    pub target: String,
    pub met: bool,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NaturalnessReport {
    pub protocol: String,
    pub warning: Option<String>,
    pub model: ModelInfo,
    pub rgf: RgfInfo,
    pub feedback: crate::feedback::FeedbackConfig,
    pub guidance: crate::model::Guidance,
    /// Onset guidance; reports written before it existed ran without.
    #[serde(default)]
    pub onset: crate::onset::OnsetConfig,
    /// The intention gain; reports written before it existed ran at the paper's.
    #[serde(default = "super::report::paper_intention_gain")]
    pub intention_gain: f32,
    pub latent_scale: f32,
    pub settings: Settings,
    pub commit: String,
    pub machine: Machine,
    pub wall_secs: f64,
    /// Held-out test clips measured as the data baseline (0 without a dataset).
    pub data_clips: usize,
    /// The goal-driven walk.
    pub generated: Stats,
    pub data: Option<Stats>,
    pub distances: Vec<FeatureDistance>,
    pub reach: Vec<ReachRow>,
    #[serde(default)]
    pub touch: Vec<TouchRow>,
    /// Goal-free, from the standing start.
    pub idle: Drift,
    /// The data's standing clips (reaching, gestures): pelvis drift over their first 10 s.
    pub data_idle: Option<Drift>,
    /// After arriving at a pelvis goal (within 0.3 m) and a second to settle, the largest distance from the goal
    /// while it stays; a trial that never arrives counts as the goal's whole distance.
    pub arrival: Drift,
    /// How many of `arrival`'s trials arrived at all (within 10 s).
    #[serde(default)]
    pub arrived: usize,
    pub keyframes: Vec<KeyframeRow>,
    pub targets: Vec<Target>,
    pub recovered_steps: u64,
    /// The same scenarios with the finishing pass (`finishing.rs`) after the model; None when not asked for.
    pub finished: Option<Finished>,
}

/// The scenarios as shown with the finishing pass: the model's numbers stay in the report's main fields.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Finished {
    pub config: FinishingConfig,
    pub walk: Stats,
    pub reach: Vec<ReachRow>,
    #[serde(default)]
    pub touch: Vec<TouchRow>,
    pub idle: Drift,
    pub arrival: Drift,
    #[serde(default)]
    pub arrived: usize,
    pub keyframes: Vec<KeyframeRow>,
    pub targets: Vec<Target>,
}

/// The data side: held-out clips (world positions per frame) and which of them are standing clips.
pub struct DataClips {
    pub clips: Vec<Vec<[Vec3; JOINT_COUNT]>>,
    pub standing: Vec<bool>,
    pub fps: f32,
}

/// What the generated side starts from.
pub struct Start {
    /// The page's start pose (`keyframe:standing`), at the origin facing +X.
    pub standing: PoseState,
    /// Arm keyframes (name, pose at the origin facing +X) for the in-betweening check.
    pub keyframes: Vec<(String, PoseState)>,
}

impl Start {
    /// The page's start and the arm keyframes from `keyframes.json`'s records, each moved to the origin
    /// facing +X. Fails when there is no `standing` keyframe or a pose has the wrong width.
    pub fn from_keyframes(keyframes: &[crate::prep::Keyframe]) -> Result<Start, super::protocol::EvalError> {
        let bad = |m: String| super::protocol::EvalError::Settings(m);
        let mut states = Vec::new();
        for k in keyframes {
            let state =
                k.state().ok_or_else(|| bad(format!("keyframe `{}` has {} pose channels", k.name, k.pose.len())))?;
            states.push((k.name.clone(), super::dataset::at_origin(&state)));
        }
        let standing = states
            .iter()
            .find(|(n, _)| n == "standing")
            .map(|(_, s)| s.clone())
            .ok_or_else(|| bad("no `standing` keyframe (the page's start)".into()))?;
        Ok(Start {
            standing,
            keyframes: states.into_iter().filter(|(n, _)| ARM_KEYFRAMES.contains(&n.as_str())).collect(),
        })
    }
}

const IDLE_BOUND_M: f32 = 0.3;
const ARRIVED_M: f32 = 0.3;
/// After arriving, the first second is the settling; the drift is measured over the rest of the hold.
const ARRIVAL_SETTLE_SECS: f32 = 1.0;

fn pelvis_xy(f: &[Vec3; JOINT_COUNT]) -> Vec2 {
    f[J::Pelvis.index()].truncate()
}

/// `values`: each trial's largest distance; `head_heights_m`: each trial's mean head height.
fn drift(values: &[f32], head_heights_m: &[f32], bound_m: f32) -> Drift {
    Drift {
        head_height_m: mean_of_finite(head_heights_m.iter().copied()),
        trials: values.len(),
        median_m: quantile(values, 0.5),
        max_m: values.iter().copied().fold(f32::NEG_INFINITY, f32::max) as f64,
        within_fraction: ratio(values.iter().filter(|&&d| d < bound_m).count(), values.len()),
        bound_m,
    }
}

/// The mean of the finite values, NaN without any.
fn mean_of_finite(values: impl IntoIterator<Item = f32>) -> f64 {
    let finite = values.into_iter().filter(|v| v.is_finite());
    let (sum, n) = finite.fold((0.0f64, 0usize), |(sum, n), v| (sum + f64::from(v), n + 1));
    if n == 0 {
        f64::NAN
    } else {
        sum / n as f64
    }
}

fn mean_head_height(frames: &[[Vec3; JOINT_COUNT]]) -> f32 {
    mean_of_finite(frames.iter().map(|f| f[J::Head.index()].z)) as f32
}

fn max_distance_from(frames: &[[Vec3; JOINT_COUNT]], origin: Vec2) -> f32 {
    frames.iter().map(|f| pelvis_xy(f).distance(origin)).filter(|d| d.is_finite()).fold(0.0, f32::max)
}

fn goal(joint: J, at: Vec3) -> GoalSet {
    GoalSet::default().with_goal(joint, Goal { position_in_world: at, deadline_frame: None })
}

/// Everything the generated side measures, before the data is beside it.
pub struct Generated {
    pub walk: Samples,
    pub reach: Vec<ReachRow>,
    pub touch: Vec<TouchRow>,
    pub idle: Drift,
    pub arrival: Drift,
    pub arrived: usize,
    pub keyframes: Vec<KeyframeRow>,
    pub recovered_steps: u64,
}

/// Drives the engine as a user of the page does, with the finishing pass or without: what is measured is what
/// would be shown.
struct Driver<'a> {
    engine: &'a mut Engine,
    finisher: Option<Finisher>,
    goals: GoalSet,
    dt_secs: f32,
    feed_back: bool,
}

impl Driver<'_> {
    fn reset(&mut self, initial: &PoseState, seed: u64) {
        self.engine.reset(initial.clone(), seed);
        if let Some(f) = self.finisher.as_mut() {
            f.reset(self.engine.pose());
        }
        self.goals = GoalSet::default();
        self.engine.set_goals(GoalSet::default());
    }

    /// With finishing, the engine and the pass get the body's goals ([`finishing::body_goals`]): "no goal" holds
    /// the character where it stands, a wrist, head or ankle goal gets a place to stand.
    fn set_goals(&mut self, goals: GoalSet) {
        let effective = match &self.finisher {
            Some(f) => finishing::body_goals(&goals, f.pose()),
            None => goals,
        };
        self.engine.set_goals(effective);
        self.goals = effective;
    }

    fn set_inbetween(&mut self, target: InbetweenTarget) {
        self.goals = target.goals();
        self.engine.set_inbetween(target);
    }

    fn step(&mut self) -> [Vec3; JOINT_COUNT] {
        let previous = self.finisher.as_ref().map(|f| f.pose().positions_in_world);
        let raw = self.engine.step();
        let Some(f) = self.finisher.as_mut() else { return raw.positions_in_world };
        let shown = f.finish(raw, &self.goals, self.dt_secs).clone();
        if self.feed_back {
            // The finished pose as the model's next input: local rotations from the world ones, velocities
            // from the previous finished frame.
            let mut local = shown.rotations_in_world;
            for (j, parent) in crate::skeleton::PARENTS.iter().enumerate() {
                if let Some(p) = parent {
                    local[j] = (shown.rotations_in_world[*p].inverse() * shown.rotations_in_world[j]).normalize();
                }
            }
            let fps = 1.0 / self.dt_secs;
            let state =
                PoseState::from_local(&local, shown.positions_in_world[J::Pelvis.index()], previous.as_ref(), fps);
            if state.pose.iter().all(|x| x.is_finite()) {
                self.engine.replace_state(state);
            }
        }
        shown.positions_in_world
    }
}

/// Runs every scenario on `engine` (its configuration is the one reported).
pub fn generate(
    engine: &mut Engine,
    start: &Start,
    settings: &Settings,
    finishing: Option<FinishingConfig>,
) -> Generated {
    let fps = engine.model().meta.fps;
    let recovered_before = engine.recovered_steps;
    let finisher = finishing.map(|c| Finisher::new(c, engine.pose()));
    let feed_back = settings.feed_finished_back && finisher.is_some();
    let mut engine = Driver { engine, finisher, goals: GoalSet::default(), dt_secs: 1.0 / fps, feed_back };
    let frames_of = |secs: f32| (secs * fps).round().max(2.0) as usize;
    let mut frames: Vec<[Vec3; JOINT_COUNT]> = Vec::new();
    let seed_of = |scenario: u64, trial: usize| settings.seed.wrapping_mul(1_000_003) ^ (scenario << 32) ^ trial as u64;

    // Pelvis goals at the standing pelvis height, as the page's clicks and the long run set them.
    let pelvis_height_m = start.standing.pelvis_in_world().z;

    // Goal-driven walk: pelvis goals `walk_goal_distance_m` away in random directions, as a user clicks them.
    let mut walk = Samples::default();
    for trial in 0..settings.trials {
        let seed = seed_of(1, trial);
        let mut rng = Rng::with_stream(seed, 7);
        engine.reset(&start.standing, seed);
        frames.clear();
        frames.push(start.standing.positions_in_world);
        let mut goal_xy = Vec2::ZERO;
        let mut goal_age = usize::MAX;
        for _ in 1..frames_of(settings.walk_secs) {
            let here = pelvis_xy(frames.last().unwrap_or(&start.standing.positions_in_world));
            if goal_age >= frames_of(8.0) || here.distance(goal_xy) < ARRIVED_M {
                let angle = rng.uniform_f32() * std::f32::consts::TAU;
                goal_xy = here + Vec2::from_angle(angle) * settings.walk_goal_distance_m;
                engine.set_goals(goal(J::Pelvis, goal_xy.extend(pelvis_height_m)));
                goal_age = 0;
            }
            goal_age += 1;
            frames.push(engine.step());
        }
        walk.add(&frames, fps);
    }

    // No goal at all, right after load: people stand.
    let (mut idle, mut idle_heads) = (Vec::new(), Vec::new());
    for trial in 0..settings.trials {
        engine.reset(&start.standing, seed_of(2, trial));
        engine.set_goals(GoalSet::default());
        frames.clear();
        for _ in 1..frames_of(settings.idle_secs) {
            frames.push(engine.step());
        }
        idle.push(max_distance_from(&frames, pelvis_xy(&start.standing.positions_in_world)));
        idle_heads.push(mean_head_height(&frames));
    }

    // A pelvis goal ahead; once within 0.3 m, how far the pelvis strays while the goal stays.
    let (mut arrival, mut arrival_heads, mut arrived_trials) = (Vec::new(), Vec::new(), 0);
    for trial in 0..settings.trials {
        engine.reset(&start.standing, seed_of(3, trial));
        let target = pelvis_xy(&start.standing.positions_in_world) + Vec2::new(settings.arrival_distance_m, 0.0);
        engine.set_goals(goal(J::Pelvis, target.extend(pelvis_height_m)));
        let mut arrived = false;
        for _ in 0..frames_of(10.0) {
            if pelvis_xy(&engine.step()).distance(target) < ARRIVED_M {
                arrived = true;
                break;
            }
        }
        frames.clear();
        if arrived {
            for _ in 0..frames_of(settings.arrival_hold_secs) {
                frames.push(engine.step());
            }
        }
        // How far from the goal the pelvis is after a second to settle; never arriving counts as the distance.
        let settled = frames.get(frames_of(ARRIVAL_SETTLE_SECS).min(frames.len())..).unwrap_or(&[]);
        arrival.push(if arrived { max_distance_from(settled, target) } else { settings.arrival_distance_m });
        if arrived {
            arrival_heads.push(mean_head_height(settled));
        }
        arrived_trials += usize::from(arrived);
    }

    // The reach envelope: a right-wrist goal 0.5 m in front of the pelvis at each height.
    let mut reach = Vec::new();
    for (h, &height_m) in REACH_HEIGHTS_M.iter().enumerate() {
        let (mut reached, mut closest, mut hi, mut lo) = (0, Vec::new(), f32::NEG_INFINITY, f32::INFINITY);
        for trial in 0..settings.trials {
            engine.reset(&start.standing, seed_of(4 + h as u64, trial));
            let pelvis = start.standing.pelvis_in_world();
            let forward = forward_of(&start.standing.positions_in_world);
            let target = Vec3::new(pelvis.x, pelvis.y, height_m) + forward * REACH_FORWARD_M;
            engine.set_goals(goal(J::RightWrist, target));
            let mut best = f32::INFINITY;
            for _ in 0..frames_of(settings.reach_secs) {
                let wrist = engine.step()[J::RightWrist.index()];
                if wrist.is_finite() {
                    best = best.min(wrist.distance(target));
                    hi = hi.max(wrist.z);
                    lo = lo.min(wrist.z);
                }
            }
            reached += usize::from(best <= SUCCESS_RADIUS_M);
            closest.push(best * 100.0);
        }
        reach.push(ReachRow {
            height_m,
            trials: settings.trials,
            reached_fraction: ratio(reached, settings.trials),
            closest_cm_median: quantile(&closest, 0.5),
            wrist_height_m_max: hi as f64,
            wrist_height_m_min: lo as f64,
        });
    }

    // Touches: wrist, head and ankle goals a standing person could reach, each reached and then held.
    let mut touch = Vec::new();
    let standing = &start.standing.positions_in_world;
    let forward = forward_of(standing);
    let pelvis = start.standing.pelvis_in_world();
    let head = standing[J::Head.index()];
    let mut touches: Vec<(J, f32, f32, f32, Vec3)> = Vec::new();
    for &f in &TOUCH_WRIST_FORWARD_M {
        for &h in &TOUCH_WRIST_HEIGHTS_M {
            touches.push((J::RightWrist, f, h, 0.0, Vec3::new(pelvis.x, pelvis.y, h) + forward * f));
        }
    }
    for &o in &TOUCH_HEAD_OFFSETS_M {
        let at = head + forward * TOUCH_HEAD_FORWARD_M + Vec3::Z * o;
        touches.push((J::Head, TOUCH_HEAD_FORWARD_M, at.z, o, at));
    }
    for &h in &TOUCH_ANKLE_HEIGHTS_M {
        let side = standing[J::RightAnkle.index()] - pelvis;
        let at = Vec3::new(pelvis.x + side.x, pelvis.y + side.y, h) + forward * TOUCH_ANKLE_FORWARD_M;
        touches.push((J::RightAnkle, TOUCH_ANKLE_FORWARD_M, h, 0.0, at));
    }
    let hold_frames = frames_of(HOLD_SECS);
    for (i, &(joint, forward_m, height_m, offset_m, target)) in touches.iter().enumerate() {
        let (mut reached, mut held, mut closest) = (0, 0, Vec::new());
        for trial in 0..settings.trials {
            engine.reset(&start.standing, seed_of(40 + i as u64, trial));
            engine.set_goals(goal(joint, target));
            let (mut best, mut run, mut longest) = (f32::INFINITY, 0usize, 0usize);
            for _ in 0..frames_of(TOUCH_SECS) {
                let d = engine.step()[joint.index()].distance(target);
                if d.is_finite() {
                    best = best.min(d);
                }
                run = if d <= HOLD_RADIUS_M { run + 1 } else { 0 };
                longest = longest.max(run);
            }
            reached += usize::from(best <= SUCCESS_RADIUS_M);
            held += usize::from(longest >= hold_frames);
            closest.push(best * 100.0);
        }
        touch.push(TouchRow {
            joint: joint.name().to_string(),
            forward_m,
            height_m,
            offset_m,
            trials: settings.trials,
            reached_fraction: ratio(reached, settings.trials),
            held_fraction: ratio(held, settings.trials),
            closest_cm_median: quantile(&closest, 0.5),
        });
    }

    // In-betweening from the standing start to each arm keyframe.
    let mut keyframes = Vec::new();
    for (k, (name, pose)) in start.keyframes.iter().enumerate() {
        let mut errors = Vec::new();
        for trial in 0..settings.trials {
            engine.reset(&start.standing, seed_of(20 + k as u64, trial));
            engine.set_inbetween(InbetweenTarget { pose: pose.clone(), frame: settings.keyframe_frames as u64 });
            let mut last = start.standing.positions_in_world;
            for _ in 0..settings.keyframe_frames {
                last = engine.step();
            }
            let e = [J::LeftWrist, J::RightWrist]
                .iter()
                .map(|w| last[w.index()].distance(pose.positions_in_world[w.index()]))
                .sum::<f32>()
                / 2.0;
            errors.push(e as f64 * 100.0);
        }
        keyframes.push(KeyframeRow {
            name: name.clone(),
            trials: errors.len(),
            wrist_error_cm_mean: if errors.is_empty() {
                f64::NAN
            } else {
                errors.iter().sum::<f64>() / errors.len() as f64
            },
        });
    }

    Generated {
        walk,
        reach,
        touch,
        idle: drift(&idle, &idle_heads, IDLE_BOUND_M),
        arrival: drift(&arrival, &arrival_heads, IDLE_BOUND_M),
        arrived: arrived_trials,
        keyframes,
        recovered_steps: engine.engine.recovered_steps - recovered_before,
    }
}

/// The data baseline: the same statistics on held-out clips, and the standing clips' drift over 10 s.
pub fn data_side(data: &DataClips) -> (Samples, Drift) {
    let mut samples = Samples::default();
    let (mut standing_drift, mut standing_heads) = (Vec::new(), Vec::new());
    let ten_secs = (10.0 * data.fps).round() as usize;
    for (clip, &standing) in data.clips.iter().zip(&data.standing) {
        samples.add(clip, data.fps);
        if standing && !clip.is_empty() {
            let end = clip.len().min(ten_secs);
            standing_drift.push(max_distance_from(&clip[..end], pelvis_xy(&clip[0])));
            standing_heads.push(mean_head_height(&clip[..end]));
        }
    }
    (samples, drift(&standing_drift, &standing_heads, IDLE_BOUND_M))
}

/// The targets for the model alone (page settings), against the data where they are relative.
pub fn targets(generated: &Generated, walk: &Stats, data: Option<&Stats>) -> Vec<Target> {
    let mut out = Vec::new();
    let mut push = |name: &str, value: f64, target: String, met: bool| {
        out.push(Target { name: name.to_string(), value, target, met: value.is_finite() && met })
    };
    let fs = walk.walking_foot_skate();
    push("foot skate at 0.9–1.4 m/s", fs, "≤ 0.20".into(), fs <= 0.20);
    let h = walk.planted_foot_height_cm_median;
    push("planted-foot height, median (cm)", h, "≤ 1.5".into(), h <= 1.5);
    if let Some(d) = data {
        let e = walk.elbow_flexion_deg_mean;
        let de = d.elbow_flexion_deg_mean;
        push(
            "elbow flexion while walking (deg)",
            e,
            format!("{:.0}–{:.0} (data {de:.1} ± 15)", de - 15.0, de + 15.0),
            (e - de).abs() <= 15.0,
        );
        let s = walk.arm_swing_arm_lengths;
        let ds = d.arm_swing_arm_lengths;
        push("arm swing (arm lengths)", s, format!("≥ {:.3} (70 % of the data's {ds:.3})", 0.7 * ds), s >= 0.7 * ds);
    }
    push("idle drift in 10 s, median (m)", generated.idle.median_m, "< 0.3".into(), generated.idle.max_m < 0.3);
    push("drift after arriving, median (m)", generated.arrival.median_m, "< 0.3".into(), generated.arrival.max_m < 0.3);
    if let Some(r) = generated.reach.iter().find(|r| (r.height_m - 1.5).abs() < 1e-3) {
        push(
            "right wrist 0.5 m ahead at 1.5 m: reached",
            r.reached_fraction,
            "≥ 0.50".into(),
            r.reached_fraction >= 0.5,
        );
    }
    for k in &generated.keyframes {
        push(
            &format!("in-betweening to \"{}\": wrists (cm)", k.name),
            k.wrist_error_cm_mean,
            "≤ 20".into(),
            k.wrist_error_cm_mean <= 20.0,
        );
    }
    out
}

/// Issue targets for the motion with the finishing pass; `model_arrival` is the model alone's arrival.
pub fn finishing_targets(g: &Generated, walk: &Stats, data: Option<&Stats>, model_arrival: &Drift) -> Vec<Target> {
    let mut out = Vec::new();
    let mut push = |name: &str, value: f64, target: &str, met: bool| {
        out.push(Target { name: name.to_string(), value, target: target.to_string(), met: value.is_finite() && met })
    };
    let fs = walk.walking_foot_skate();
    push("foot skate at 0.9–1.4 m/s", fs, "≤ 0.05", fs <= 0.05);
    let slide = walk.walking_slide_cm_per_frame_median;
    push("lowest-foot slide while walking, median (cm/frame)", slide, "< 0.1", slide < 0.1);
    let h = walk.planted_foot_height_cm_median;
    push("planted-foot height, median (cm)", h, "≤ 1", h.abs() <= 1.0);
    push("idle drift in 10 s, max (m)", g.idle.max_m, "< 0.05", g.idle.max_m < 0.05);
    push("drift after arriving, max (m)", g.arrival.max_m, "< 0.10", g.arrival.max_m < 0.10);
    // The pass holds planted feet; it must not do so by lowering the body the model stood up straight.
    let lowered_cm = 100.0 * (model_arrival.head_height_m - g.arrival.head_height_m);
    push("head lowered while standing after arriving, against the model's (cm)", lowered_cm, "≤ 3", lowered_cm <= 3.0);
    for r in g.reach.iter().filter(|r| (0.9..=1.6).contains(&r.height_m)) {
        push(
            &format!("right wrist 0.5 m ahead at {} m: reached", r.height_m),
            r.reached_fraction,
            "≥ 0.95",
            r.reached_fraction >= 0.95,
        );
    }
    // The touch grid, pooled per joint: the share of all trials.
    let pooled = |joint: J, f: fn(&TouchRow) -> f64| {
        let rows: Vec<&TouchRow> = g.touch.iter().filter(|r| r.joint == joint.name()).collect();
        let trials: usize = rows.iter().map(|r| r.trials).sum();
        let hits: f64 = rows.iter().map(|r| f(r) * r.trials as f64).sum();
        if trials == 0 {
            f64::NAN
        } else {
            hits / trials as f64
        }
    };
    let reached = pooled(J::RightWrist, |r| r.reached_fraction);
    push("right wrist 0.3–0.7 m ahead at 0.9–1.6 m: reached", reached, "≥ 0.95", reached >= 0.95);
    let held = pooled(J::RightWrist, |r| r.held_fraction);
    push("… and held within 5 cm for 3 s", held, "≥ 0.95", held >= 0.95);
    let head = pooled(J::Head, |r| r.reached_fraction);
    push("head +0.15 to −0.4 m: reached", head, "≥ 0.80", head >= 0.80);
    let ankle = pooled(J::RightAnkle, |r| r.reached_fraction);
    push("right ankle up to 0.5 m: reached", ankle, "≥ 0.80", ankle >= 0.80);
    let bones = walk.bone_length_change_mm_max;
    push("bone length change, max (mm)", bones, "≤ 1", bones <= 1.0);
    if let Some(d) = data {
        let (fastest, bound) = (walk.joint_speed_m_per_s_max, d.joint_speed_m_per_s_p999);
        push(
            "fastest joint, max over frames (m/s)",
            fastest,
            &format!("≤ {bound:.2} (the data's 99.9th percentile)"),
            fastest <= bound,
        );
    }
    out
}

/// Everything but the motions: how the run is labelled in the report.
pub struct Labels {
    pub warning: Option<String>,
    pub model: ModelInfo,
    pub rgf: RgfInfo,
    pub commit: String,
}

/// Runs the generated side on `engine` and measures `data` beside it.
pub fn evaluate(
    engine: &mut Engine,
    start: &Start,
    data: Option<&DataClips>,
    settings: &Settings,
    labels: Labels,
    finishing: Option<FinishingConfig>,
) -> NaturalnessReport {
    let started = std::time::Instant::now();
    let generated = generate(engine, start, settings, None);
    let (data_samples, data_idle) = match data {
        Some(d) => {
            let (s, idle) = data_side(d);
            (Some(s), Some(idle))
        }
        None => (None, None),
    };
    let data_stats = data_samples.as_ref().map(Samples::summary);
    let finished = finishing.map(|config| {
        let g = generate(engine, start, settings, Some(config));
        let walk = g.walk.summary();
        Finished {
            config,
            targets: finishing_targets(&g, &walk, data_stats.as_ref(), &generated.arrival),
            walk,
            reach: g.reach,
            touch: g.touch,
            idle: g.idle,
            arrival: g.arrival,
            arrived: g.arrived,
            keyframes: g.keyframes,
        }
    });
    let walk = generated.walk.summary();
    let config = engine.config();
    NaturalnessReport {
        protocol: "naturalness".into(),
        warning: labels.warning,
        model: labels.model,
        rgf: labels.rgf,
        feedback: config.feedback,
        guidance: config.guidance,
        onset: config.onset,
        intention_gain: config.intention_gain,
        latent_scale: config.latent_scale,
        settings: settings.clone(),
        commit: labels.commit,
        machine: Machine::this(),
        wall_secs: started.elapsed().as_secs_f64(),
        data_clips: data.map_or(0, |d| d.clips.len()),
        distances: data_samples.as_ref().map(|d| generated.walk.distances_to(d)).unwrap_or_default(),
        targets: targets(&generated, &walk, data_stats.as_ref()),
        generated: walk,
        data: data_stats,
        reach: generated.reach,
        touch: generated.touch,
        idle: generated.idle,
        data_idle,
        arrival: generated.arrival,
        arrived: generated.arrived,
        keyframes: generated.keyframes,
        recovered_steps: generated.recovered_steps,
        finished,
    }
}

/// The report as Markdown: each statistic beside the data's, then the reach envelope, idle and targets.
pub fn markdown(r: &NaturalnessReport) -> String {
    let mut s = String::new();
    s.push_str("## Naturalness: generated motion beside the held-out data\n\n");
    if let Some(w) = &r.warning {
        s.push_str(&format!("**{w}**\n\n"));
    }
    s.push_str(&format!(
        "Model `{}` (sha256 {}), RGF {} (K = {}, α = {}, d_goal {} m{}), guidance {} / {}, onset guidance {}, intention gain {}, latent scale {}; {} trials \
         per scenario, seed {}; commit {}; {} cores ({}), {:.1} s. Data: {} held-out clips, through the same code.\n\n",
        r.model.path.as_deref().unwrap_or("untrained"),
        r.model.sha256.as_deref().map_or("–", |h| &h[..h.len().min(12)]),
        if r.feedback.enabled { "on" } else { "off" },
        r.rgf.k,
        r.feedback.alpha,
        r.feedback.stop_distance_m,
        if r.feedback.keep_planted_foot { ", keeping the planted foot" } else { "" },
        r.guidance.trajectory,
        r.guidance.pose,
        r.onset.label(),
        r.intention_gain,
        r.latent_scale,
        r.settings.trials,
        r.settings.seed,
        &r.commit[..r.commit.len().min(12)],
        r.machine.cores,
        r.machine.arch,
        r.wall_secs,
        r.data_clips,
    ));
    let g = &r.generated;
    let d = r.data.as_ref();
    let dv = |f: fn(&Stats) -> f64, digits: usize| d.map_or("–".into(), |d| cell(f(d), digits));
    let fin = r.finished.as_ref();
    // The finishing column, when the report has one: "" otherwise, so the table keeps three columns.
    let fv = |f: &dyn Fn(&Stats) -> String| fin.map_or(String::new(), |x| format!(" {} |", f(&x.walk)));
    s.push_str(&format!(
        "| statistic (goal-driven walk; angles on frames at 0.9–1.4 m/s) | model |{} data |\n|---|---|{}---|\n",
        if fin.is_some() { " with finishing |" } else { "" },
        if fin.is_some() { "---|" } else { "" }
    ));
    for (i, b) in g.foot_skate_by_speed.iter().enumerate() {
        let range = match b.to_m_per_s {
            Some(hi) => format!("{}–{} m/s", b.from_m_per_s, hi),
            None => format!("≥ {} m/s", b.from_m_per_s),
        };
        let data_cell = d
            .and_then(|d| d.foot_skate_by_speed.get(i))
            .map_or("–".into(), |b| format!("{} ({} frames)", cell(b.foot_skate * 100.0, 1), b.frames));
        let fin_cell = fv(&|w: &Stats| {
            w.foot_skate_by_speed
                .get(i)
                .map_or("–".into(), |b| format!("{} ({} frames)", cell(b.foot_skate * 100.0, 1), b.frames))
        });
        s.push_str(&format!(
            "| foot skate (%), pelvis {range} | {} ({} frames) |{fin_cell} {data_cell} |\n",
            cell(b.foot_skate * 100.0, 1),
            b.frames
        ));
    }
    let rows: [(&str, fn(&Stats) -> f64, usize); 17] = [
        ("lowest-foot slide while walking, median (cm/frame)", |s| s.walking_slide_cm_per_frame_median, 3),
        ("planted lowest foot height, median (cm)", |s| s.planted_foot_height_cm_median, 2),
        ("frames with a foot > 1 cm under the floor (%)", |s| s.penetration_fraction * 100.0, 1),
        ("deepest foot (cm)", |s| s.deepest_foot_cm, 1),
        ("elbow flexion, mean (deg)", |s| s.elbow_flexion_deg_mean, 1),
        ("knee flexion, mean (deg)", |s| s.knee_flexion_deg_mean, 1),
        ("trunk lean forward, mean (deg)", |s| s.trunk_lean_deg_mean, 1),
        ("head forward of pelvis, mean (m)", |s| s.head_forward_m_mean, 3),
        ("head height, mean (m)", |s| s.head_height_m_mean, 2),
        ("arm swing: std of wrist forward offset (arm lengths)", |s| s.arm_swing_arm_lengths, 3),
        ("cadence while walking (steps/s)", |s| s.cadence_steps_per_s, 2),
        ("jerk, median over frames (m/s³)", |s| s.jerk_m_per_s3_median, 1),
        ("highest wrist (m)", |s| s.wrist_height_m_max, 2),
        ("lowest wrist (m)", |s| s.wrist_height_m_min, 2),
        ("fastest joint per frame, 99.9th percentile (m/s)", |s| s.joint_speed_m_per_s_p999, 2),
        ("fastest joint per frame, max (m/s)", |s| s.joint_speed_m_per_s_max, 2),
        ("bone length change within a motion, max (mm)", |s| s.bone_length_change_mm_max, 2),
    ];
    for (name, f, digits) in rows {
        s.push_str(&format!(
            "| {name} | {} |{} {} |\n",
            cell(f(g), digits),
            fv(&|w: &Stats| cell(f(w), digits)),
            dv(f, digits)
        ));
    }
    if !r.distances.is_empty() {
        s.push_str("\n| walking-frame distribution | Wasserstein-1 to the data |\n|---|---|\n");
        for x in &r.distances {
            s.push_str(&format!("| {} | {} |\n", x.feature, cell(x.wasserstein1, 3)));
        }
    }
    s.push_str(&format!(
        "\n**Reach envelope** (right wrist, goal {REACH_FORWARD_M} m in front of the standing pelvis, {} s per trial; the data's \
         wrists span {}–{} m):\n\n| goal height (m) | reached (%) | closest, median (cm) | wrist height reached (m) |{}\n|---|---|---|---|{}\n",
        r.settings.reach_secs,
        d.map_or("–".into(), |d| cell(d.wrist_height_m_min, 2)),
        d.map_or("–".into(), |d| cell(d.wrist_height_m_max, 2)),
        if fin.is_some() { " with finishing: reached (%), closest (cm) |" } else { "" },
        if fin.is_some() { "---|" } else { "" },
    ));
    for (i, row) in r.reach.iter().enumerate() {
        let fin_cell = fin.and_then(|x| x.reach.get(i)).map_or(String::new(), |f| {
            format!(" {}, {} |", cell(f.reached_fraction * 100.0, 0), cell(f.closest_cm_median, 1))
        });
        s.push_str(&format!(
            "| {} | {} | {} | {}–{} |{fin_cell}\n",
            row.height_m,
            cell(row.reached_fraction * 100.0, 0),
            cell(row.closest_cm_median, 1),
            cell(row.wrist_height_m_min, 2),
            cell(row.wrist_height_m_max, 2)
        ));
    }
    if !r.touch.is_empty() {
        s.push_str(&format!(
            "\n**Touches** (a goal a standing person could reach, set at the standing start; reached: within \
             {SUCCESS_RADIUS_M} m within {TOUCH_SECS} s; held: within {HOLD_RADIUS_M} m for {HOLD_SECS} s):\n\n\
             | joint | in front (m) | height (m) | reached (%) | held (%) | closest, median (cm) |{}\n|---|---|---|---|---|---|{}\n",
            if fin.is_some() { " with finishing: reached, held (%), closest (cm) |" } else { "" },
            if fin.is_some() { "---|" } else { "" },
        ));
        for (i, row) in r.touch.iter().enumerate() {
            let fin_cell = fin.and_then(|x| x.touch.get(i)).map_or(String::new(), |f| {
                format!(
                    " {}, {}, {} |",
                    cell(f.reached_fraction * 100.0, 0),
                    cell(f.held_fraction * 100.0, 0),
                    cell(f.closest_cm_median, 1)
                )
            });
            let height = if row.offset_m != 0.0 || row.joint == J::Head.name() {
                format!("{:.2} (standing {:+.2})", row.height_m, row.offset_m)
            } else {
                format!("{:.2}", row.height_m)
            };
            s.push_str(&format!(
                "| {} | {} | {height} | {} | {} | {} |{fin_cell}\n",
                row.joint,
                row.forward_m,
                cell(row.reached_fraction * 100.0, 0),
                cell(row.held_fraction * 100.0, 0),
                cell(row.closest_cm_median, 1),
            ));
        }
    }
    s.push_str(&format!(
        "\n**Idle.** No goal, {} s from the standing start: pelvis drift median {} m, max {} m ({} of {} trials under {} m). \
         Data, standing clips over their first 10 s: median {} m, max {} m. After arriving at a pelvis goal {} m ahead \
         (within {ARRIVED_M} m; {} of {} trials arrived within 10 s, one that never arrives counts as the goal's {} m), \
         over {} s after a second to settle: median {} m, max {} m from the goal. Head height standing: {} m idle, {} m \
         after arriving; the data's standing clips {} m.\n",
        r.settings.idle_secs,
        cell(r.idle.median_m, 2),
        cell(r.idle.max_m, 2),
        (r.idle.within_fraction * r.idle.trials as f64).round(),
        r.idle.trials,
        r.idle.bound_m,
        r.data_idle.as_ref().map_or("–".into(), |x| cell(x.median_m, 2)),
        r.data_idle.as_ref().map_or("–".into(), |x| cell(x.max_m, 2)),
        r.settings.arrival_distance_m,
        r.arrived,
        r.arrival.trials,
        r.settings.arrival_distance_m,
        r.settings.arrival_hold_secs,
        cell(r.arrival.median_m, 2),
        cell(r.arrival.max_m, 2),
        cell(r.idle.head_height_m, 2),
        cell(r.arrival.head_height_m, 2),
        r.data_idle.as_ref().map_or("–".into(), |x| cell(x.head_height_m, 2)),
    ));
    if !r.keyframes.is_empty() {
        s.push_str(&format!(
            "\n**In-betweening** from the standing start to the held-out arm keyframes in {} frames: mean wrist error {}.\n",
            r.settings.keyframe_frames,
            r.keyframes.iter().map(|k| format!("\"{}\" {} cm", k.name, cell(k.wrist_error_cm_mean, 1))).collect::<Vec<_>>().join(", ")
        ));
    }
    if let Some(f) = fin {
        s.push_str(&format!(
            "\n**With finishing** (foot locking with the toes held, reach IK, and a body that stands at an arrived goal or, without a goal, where it is; `finishing.rs`): \
             idle drift median {} m, max {} m; after arriving ({} of {} trials arrived; a second to settle) median {} m, max {} m from the goal; \
             head height standing {} m idle, {} m after arriving; in-betweening wrist error {}.\n",
            cell(f.idle.median_m, 3),
            cell(f.idle.max_m, 3),
            f.arrived,
            f.arrival.trials,
            cell(f.arrival.median_m, 3),
            cell(f.arrival.max_m, 3),
            cell(f.idle.head_height_m, 2),
            cell(f.arrival.head_height_m, 2),
            f.keyframes.iter().map(|k| format!("\"{}\" {} cm", k.name, cell(k.wrist_error_cm_mean, 1))).collect::<Vec<_>>().join(", ")
        ));
    }
    let mut all: Vec<(&str, &Target)> = r.targets.iter().map(|t| ("model", t)).collect();
    if let Some(f) = fin {
        all.extend(f.targets.iter().map(|t| ("with finishing", t)));
    }
    s.push_str("\n| target | of | value | target | met |\n|---|---|---|---|---|\n");
    for (of, t) in all {
        s.push_str(&format!(
            "| {} | {of} | {} | {} | {} |\n",
            t.name,
            cell(t.value, 3),
            t.target,
            if t.met { "yes" } else { "no" }
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::{self, FOOT_JOINTS};

    /// A rest-pose body walking along +X at `speed_m_per_s`, its toes either planted per step or sliding.
    fn walker(frames: usize, speed_m_per_s: f32, sliding: bool) -> Vec<[Vec3; JOINT_COUNT]> {
        let probe = PoseState::from_local(&[glam::Quat::IDENTITY; JOINT_COUNT], Vec3::ZERO, None, 30.0);
        let lowest = FOOT_JOINTS.iter().map(|j| probe.positions_in_world[j.index()].z).fold(f32::INFINITY, f32::min);
        (0..frames)
            .map(|t| {
                let x = t as f32 * speed_m_per_s / 30.0;
                let mut f = probe.positions_in_world;
                for p in f.iter_mut() {
                    *p += Vec3::new(x, 0.0, -lowest);
                }
                if !sliding {
                    // Both feet held at the last multiple of 0.4 m: a planted stance that jumps between steps.
                    let planted = (x / 0.4).floor() * 0.4;
                    for j in FOOT_JOINTS {
                        f[j.index()].x = probe.positions_in_world[j.index()].x + planted;
                    }
                }
                f
            })
            .collect()
    }

    #[test]
    fn a_sliding_walk_skates_on_every_walking_frame_and_a_planted_one_rarely() {
        let mut sliding = Samples::default();
        sliding.add(&walker(90, 1.2, true), 30.0);
        let s = sliding.summary();
        assert!(s.foot_skate_by_speed[WALK_BIN].frames > 80);
        assert!(s.foot_skate_by_speed[WALK_BIN].foot_skate > 0.99, "{s:?}");
        assert!((s.walking_slide_cm_per_frame_median - 4.0).abs() < 0.01);
        let mut planted = Samples::default();
        planted.add(&walker(90, 1.2, false), 30.0);
        let p = planted.summary();
        assert!(p.foot_skate_by_speed[WALK_BIN].foot_skate < 0.15, "{p:?}");
        assert!(p.planted_foot_height_cm_median.abs() < 0.01, "toes on the floor");
    }

    #[test]
    fn rest_pose_angles_are_straight_and_upright() {
        let mut s = Samples::default();
        s.add(&walker(60, 1.2, true), 30.0);
        let st = s.summary();
        assert!(st.elbow_flexion_deg_mean.abs() < 1.0 && st.knee_flexion_deg_mean.abs() < 1.0, "{st:?}");
        assert!(st.trunk_lean_deg_mean.abs() < 1.0);
        // A rigid glide: no arm swing, no jerk, no steps.
        assert!(st.arm_swing_arm_lengths < 1e-3);
        assert!(st.jerk_m_per_s3_median < 1e-2);
        assert_eq!(st.cadence_steps_per_s, 0.0);
        let _ = skeleton::JOINT_NAMES;
    }

    #[test]
    fn wasserstein_of_shifted_samples_is_the_shift() {
        let a: Vec<f32> = (0..100).map(|i| i as f32).collect();
        let b: Vec<f32> = a.iter().map(|x| x + 5.0).collect();
        assert!((wasserstein1(&a, &b) - 5.0).abs() < 1e-6);
        assert!(wasserstein1(&a, &[]).is_nan());
        assert!((quantile(&a, 0.5) - 49.5).abs() < 1e-9);
    }

    #[test]
    fn empty_and_non_finite_input_summarise_to_nan_not_a_panic() {
        let mut s = Samples::default();
        s.add(&[], 30.0);
        s.add(&[[Vec3::splat(f32::NAN); JOINT_COUNT]; 10], 30.0);
        let st = s.summary();
        assert_eq!(st.frames, 0);
        assert!(st.elbow_flexion_deg_mean.is_nan() && st.foot_skate_by_speed[0].foot_skate.is_nan());
    }
}
