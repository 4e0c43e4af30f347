//! The evaluation protocols of supplementary D (D.1 single joint, D.2 multi-joint, D.3 sequential targets,
//! D.4 in-betweening): their cases, enumerated deterministically, and the parallel runner that plays each case
//! through the engine and measures it. Choices the supplementary leaves open are listed in [`choices`].

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use glam::{Quat, Vec2, Vec3};
use serde::{Deserialize, Serialize};

use crate::engine::{Engine, EngineConfig, Pose};
use crate::eval::dataset::{self, Dataset, DatasetError, PoseSource};
use crate::eval::metrics::{self, nan_from_null, NpssTerms};
use crate::features::PoseState;
use crate::feedback::Reference;
use crate::finishing::{self, Finisher, FinishingConfig};
use crate::gmm::GmmError;
use crate::intention::{Goal, GoalSet, InbetweenTarget};
use crate::model::{Model, ModelError};
use crate::skeleton::{CanonicalJoint, CONTROLLABLE_JOINTS, JOINT_COUNT, JOINT_NAMES};

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("{0}")]
    Dataset(#[from] DatasetError),
    #[error("model: {0}")]
    Model(#[from] ModelError),
    #[error("feedback reference: {0}")]
    Gmm(#[from] GmmError),
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("invalid evaluation settings: {0}")]
    Settings(String),
    #[error("a worker thread panicked")]
    Worker,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Protocol {
    SingleJoint,
    MultiJoint,
    Sequential,
    Inbetween,
}

impl Protocol {
    pub const ALL: [Protocol; 4] =
        [Protocol::SingleJoint, Protocol::MultiJoint, Protocol::Sequential, Protocol::Inbetween];

    pub fn name(self) -> &'static str {
        match self {
            Protocol::SingleJoint => "single-joint",
            Protocol::MultiJoint => "multi-joint",
            Protocol::Sequential => "sequential",
            Protocol::Inbetween => "inbetween",
        }
    }

    pub fn from_name(name: &str) -> Option<Protocol> {
        Protocol::ALL.into_iter().find(|p| p.name() == name)
    }

    fn tag(self) -> u64 {
        match self {
            Protocol::SingleJoint => 1,
            Protocol::MultiJoint => 2,
            Protocol::Sequential => 3,
            Protocol::Inbetween => 4,
        }
    }
}

/// A deterministic part of the cases: case `c` belongs to shard `index` when `c % count == index`
/// (interleaved, so every shard sees every kind of case).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// 0-based.
    pub index: usize,
    pub count: usize,
}

impl Shard {
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// Parses `i/n` with 1 ≤ i ≤ n.
    pub fn parse(text: &str) -> Option<Shard> {
        let (i, n) = text.split_once('/')?;
        let (i, n): (usize, usize) = (i.trim().parse().ok()?, n.trim().parse().ok()?);
        (n >= 1 && (1..=n).contains(&i)).then_some(Shard { index: i - 1, count: n })
    }

    pub fn contains(&self, case: usize) -> bool {
        case % self.count.max(1) == self.index
    }

    pub fn label(&self) -> String {
        format!("{}/{}", self.index + 1, self.count)
    }
}

/// What a protocol is made of. [`Settings::paper`] is supplementary D's size; tests shrink it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    pub protocol: Protocol,
    pub trials: usize,
    pub initial_poses: usize,
    /// Multi-joint: target poses.
    pub target_poses: usize,
    /// Frames of a clip (8 s = 240, the initial frame included), or of one sequential segment's budget of steps.
    pub clip_frames: usize,
    /// Single-joint: the controlled joints (D.1 uses the right wrist).
    pub joints: Vec<String>,
    /// Multi-joint: numbers of simultaneously controlled joints.
    pub joint_counts: Vec<usize>,
    /// In-betweening: frames between the first and the last keyframe.
    pub intervals_frames: Vec<usize>,
    /// In-betweening: held-out windows per interval.
    pub windows_per_interval: usize,
    pub seed: u64,
}

pub const ANGLES: usize = 5;
pub const HEIGHTS: usize = 5;
pub const DISTANCES: usize = 5;
pub const HEIGHT_RANGE_M: (f32, f32) = (0.5, 1.8);
pub const DISTANCE_RANGE_M: (f32, f32) = (0.5, 5.0);
pub const SEQUENCE_GOALS: usize = 3;
pub const SEQUENCE_DIRECTIONS: usize = 5;
pub const SEQUENCE_STEP_M: f32 = 5.0;
pub const SEQUENCE_WRIST_HEIGHT_M: f32 = 1.0;

impl Settings {
    pub fn paper(protocol: Protocol) -> Settings {
        Settings {
            protocol,
            trials: 5,
            initial_poses: 6,
            target_poses: 6,
            clip_frames: crate::prep::WINDOW_FRAMES,
            joints: vec![CanonicalJoint::RightWrist.name().to_string()],
            joint_counts: (1..=CONTROLLABLE_JOINTS.len()).collect(),
            intervals_frames: vec![15, 30, 60, 120, 240],
            windows_per_interval: 6,
            seed: 1,
        }
    }

    fn controlled_joints(&self) -> Result<Vec<CanonicalJoint>, EvalError> {
        self.joints
            .iter()
            .map(|n| {
                CanonicalJoint::from_name(n)
                    .filter(|j| CONTROLLABLE_JOINTS.contains(j))
                    .ok_or_else(|| EvalError::Settings(format!("`{n}` is not a controllable joint")))
            })
            .collect()
    }

    fn validate(&self) -> Result<(), EvalError> {
        let bad = |m: &str| Err(EvalError::Settings(m.to_string()));
        if self.trials == 0 || self.initial_poses == 0 || self.clip_frames < 2 {
            return bad("trials, initial poses and clip frames (≥ 2) must be positive");
        }
        if self.protocol == Protocol::MultiJoint
            && (self.target_poses == 0 || self.joint_counts.iter().any(|&k| k == 0 || k > CONTROLLABLE_JOINTS.len()))
        {
            return bad("multi-joint needs target poses and joint counts in 1..=6");
        }
        if self.protocol == Protocol::Inbetween
            && (self.intervals_frames.iter().any(|&n| n < 2) || self.windows_per_interval == 0)
        {
            return bad("in-betweening needs intervals of at least 2 frames and a window per interval");
        }
        self.controlled_joints().map(|_| ())
    }
}

/// One held-out in-betweening window: first and last keyframes and the ground truth between them, all moved so
/// the first keyframe stands at the origin facing +X.
#[derive(Clone, Debug)]
pub struct Window {
    pub source: Option<PoseSource>,
    pub interval_frames: usize,
    pub first: PoseState,
    pub last: PoseState,
    /// Frames 0..=interval.
    pub truth_positions: Vec<[Vec3; JOINT_COUNT]>,
    pub truth_rotations: Vec<[Quat; JOINT_COUNT]>,
}

/// The poses a protocol starts from and aims at.
#[derive(Clone, Debug)]
pub struct Setup {
    /// Initial poses at the origin facing +X, with where they came from (None = synthetic).
    pub initial: Vec<(Option<PoseSource>, PoseState)>,
    /// Multi-joint target poses at the origin facing +X.
    pub targets: Vec<(Option<PoseSource>, PoseState)>,
    pub windows: Vec<Window>,
    /// L2P's per-channel normalisation, metres.
    pub position_std_m: [f32; JOINT_COUNT * 3],
    pub synthetic: bool,
}

impl Setup {
    /// Held-out poses of a prepared dataset.
    pub fn from_dataset(data: &mut Dataset, settings: &Settings) -> Result<Setup, EvalError> {
        let mut initial = Vec::new();
        for s in data.initial_pose_sources(settings.initial_poses)? {
            initial.push((Some(s.clone()), dataset::at_origin(&data.state(s.row)?)));
        }
        let mut targets = Vec::new();
        if settings.protocol == Protocol::MultiJoint {
            for s in data.target_pose_sources(settings.target_poses)? {
                targets.push((Some(s.clone()), dataset::at_origin(&data.state(s.row)?)));
            }
        }
        let mut windows = Vec::new();
        let mut position_std_m = [1.0; JOINT_COUNT * 3];
        if settings.protocol == Protocol::Inbetween {
            position_std_m = data.position_std_m(400)?;
            for &n in &settings.intervals_frames {
                let clips = data.test_clips(n + 1, |_| true);
                let picked: Vec<_> =
                    dataset::evenly(&clips, settings.windows_per_interval).into_iter().cloned().collect();
                for c in picked {
                    let first_state = data.state(c.first_row)?;
                    let (yaw, offset) = dataset::to_origin(&first_state);
                    let mut truth_positions = Vec::with_capacity(n + 1);
                    let mut truth_rotations = Vec::with_capacity(n + 1);
                    let mut last = first_state.clone();
                    for f in 0..=n {
                        let s = dataset::transformed(&data.state(c.first_row + f)?, yaw, offset);
                        truth_positions.push(s.positions_in_world);
                        truth_rotations.push(s.rotations_in_world);
                        last = s;
                    }
                    windows.push(Window {
                        source: Some(PoseSource {
                            clip: c.name.clone(),
                            category: c.category.clone(),
                            frame: 0,
                            row: c.first_row,
                        }),
                        interval_frames: n,
                        first: dataset::transformed(&first_state, yaw, offset),
                        last,
                        truth_positions,
                        truth_rotations,
                    });
                }
            }
        }
        Ok(Setup { initial, targets, windows, position_std_m, synthetic: false })
    }

    /// Without a dataset: the standing T-pose everywhere, and in-betweening windows that glide it 1 m forward
    /// (machinery tests only; never results).
    pub fn synthetic(settings: &Settings) -> Setup {
        let standing = dataset::standing_pose();
        let initial = (0..settings.initial_poses).map(|_| (None, standing.clone())).collect();
        let targets = (0..settings.target_poses).map(|_| (None, standing.clone())).collect();
        let mut windows = Vec::new();
        if settings.protocol == Protocol::Inbetween {
            for &n in &settings.intervals_frames {
                for _ in 0..settings.windows_per_interval {
                    let at = |f: usize| dataset::transformed(&standing, 0.0, Vec2::new(f as f32 / n as f32, 0.0));
                    windows.push(Window {
                        source: None,
                        interval_frames: n,
                        first: standing.clone(),
                        last: at(n),
                        truth_positions: (0..=n).map(|f| at(f).positions_in_world).collect(),
                        truth_rotations: (0..=n).map(|f| at(f).rotations_in_world).collect(),
                    });
                }
            }
        }
        Setup { initial, targets, windows, position_std_m: [1.0; JOINT_COUNT * 3], synthetic: true }
    }
}

/// What a case asks for, as written in the report and the dumps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum CaseSpec {
    SingleJoint { joint: String, angle_deg: f32, height_m: f32, distance_m: f32, initial: usize, trial: usize },
    MultiJoint { joints: Vec<String>, target: usize, initial: usize, trial: usize, direction_deg: f32, distance_m: f32 },
    Sequential { directions_deg: Vec<f32>, initial: usize, trial: usize },
    Inbetween { window: usize, interval_frames: usize, trial: usize },
}

/// One goal of a case: a joint and its world position (metres, Z-up; the initial pelvis at the origin).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GoalPoint {
    pub joint: String,
    pub segment: usize,
    pub position_m: [f32; 3],
}

#[derive(Clone, Debug, PartialEq)]
pub struct Case {
    pub index: usize,
    pub seed: u64,
    pub spec: CaseSpec,
    /// Goals per segment (one segment except for the sequential protocol).
    pub segments: Vec<Vec<(CanonicalJoint, Vec3)>>,
    /// Index into `Setup::initial`, or the window for in-betweening.
    pub start: usize,
}

impl Case {
    pub fn goal_points(&self) -> Vec<GoalPoint> {
        self.segments
            .iter()
            .enumerate()
            .flat_map(|(s, goals)| {
                goals.iter().map(move |(j, p)| GoalPoint {
                    joint: j.name().to_string(),
                    segment: s,
                    position_m: p.to_array(),
                })
            })
            .collect()
    }
}

fn splitmix64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// The seed of case `index`: a function of the base seed, the protocol and the index only, so results do not
/// depend on the thread count or the shard.
pub fn case_seed(base: u64, protocol: Protocol, index: usize) -> u64 {
    splitmix64(splitmix64(base ^ (protocol.tag() << 56)) ^ index as u64)
}

fn lerp_grid(range: (f32, f32), i: usize, n: usize) -> f32 {
    if n < 2 {
        return range.0;
    }
    range.0 + (range.1 - range.0) * i as f32 / (n - 1) as f32
}

/// Joint subsets for `k` simultaneously controlled joints: the six cyclic runs {s, s+1, …, s+k−1 mod 6} of the
/// token order (pelvis, left ankle, right ankle, head, left wrist, right wrist), so every joint is controlled in
/// exactly k of them; k = 6 has the one full set.
pub fn joint_subsets(k: usize) -> Vec<Vec<CanonicalJoint>> {
    let n = CONTROLLABLE_JOINTS.len();
    if k >= n {
        return vec![CONTROLLABLE_JOINTS.to_vec()];
    }
    (0..n).map(|s| (0..k).map(|i| CONTROLLABLE_JOINTS[(s + i) % n]).collect()).collect()
}

/// Every case of the protocol, in order.
pub fn cases(settings: &Settings, setup: &Setup) -> Result<Vec<Case>, EvalError> {
    settings.validate()?;
    let initial = setup.initial.len().min(settings.initial_poses);
    let mut out = Vec::new();
    let mut push = |spec: CaseSpec, segments: Vec<Vec<(CanonicalJoint, Vec3)>>, start: usize| {
        let index = out.len();
        out.push(Case { index, seed: case_seed(settings.seed, settings.protocol, index), spec, segments, start });
    };
    match settings.protocol {
        Protocol::SingleJoint => {
            for joint in settings.controlled_joints()? {
                for i in 0..initial {
                    for a in 0..ANGLES {
                        for h in 0..HEIGHTS {
                            for d in 0..DISTANCES {
                                let angle = a as f32 * std::f32::consts::TAU / ANGLES as f32;
                                let height = lerp_grid(HEIGHT_RANGE_M, h, HEIGHTS);
                                let distance = lerp_grid(DISTANCE_RANGE_M, d, DISTANCES);
                                let goal = Vec3::new(distance * angle.cos(), distance * angle.sin(), height);
                                for trial in 0..settings.trials {
                                    let spec = CaseSpec::SingleJoint {
                                        joint: joint.name().to_string(),
                                        angle_deg: angle.to_degrees(),
                                        height_m: height,
                                        distance_m: distance,
                                        initial: i,
                                        trial,
                                    };
                                    push(spec, vec![vec![(joint, goal)]], i);
                                }
                            }
                        }
                    }
                }
            }
        }
        Protocol::MultiJoint => {
            let targets = setup.targets.len().min(settings.target_poses);
            if targets == 0 {
                return Err(EvalError::Settings("multi-joint needs target poses".into()));
            }
            for &k in &settings.joint_counts {
                for subset in joint_subsets(k) {
                    let mut placement = 0usize;
                    for t in 0..targets {
                        for i in 0..initial {
                            for trial in 0..settings.trials {
                                // The 25 (direction, distance) placements of the target pelvis, cycled in order.
                                let (dir, dist) = ((placement / DISTANCES) % ANGLES, placement % DISTANCES);
                                placement += 1;
                                let angle = dir as f32 * std::f32::consts::TAU / ANGLES as f32;
                                let distance = lerp_grid(DISTANCE_RANGE_M, dist, DISTANCES);
                                let placed = dataset::transformed(
                                    &setup.targets[t].1,
                                    angle,
                                    Vec2::new(distance * angle.cos(), distance * angle.sin()),
                                );
                                let goals = subset.iter().map(|&j| (j, placed.positions_in_world[j.index()])).collect();
                                let spec = CaseSpec::MultiJoint {
                                    joints: subset.iter().map(|j| j.name().to_string()).collect(),
                                    target: t,
                                    initial: i,
                                    trial,
                                    direction_deg: angle.to_degrees(),
                                    distance_m: distance,
                                };
                                push(spec, vec![goals], i);
                            }
                        }
                    }
                }
            }
        }
        Protocol::Sequential => {
            for i in 0..initial {
                for path in 0..SEQUENCE_DIRECTIONS.pow(SEQUENCE_GOALS as u32) {
                    let mut at = Vec2::ZERO;
                    let mut segments = Vec::new();
                    let mut directions_deg = Vec::new();
                    for s in 0..SEQUENCE_GOALS {
                        let d = (path / SEQUENCE_DIRECTIONS.pow((SEQUENCE_GOALS - 1 - s) as u32)) % SEQUENCE_DIRECTIONS;
                        let angle = d as f32 * std::f32::consts::TAU / SEQUENCE_DIRECTIONS as f32;
                        at += SEQUENCE_STEP_M * Vec2::new(angle.cos(), angle.sin());
                        segments.push(vec![(CanonicalJoint::RightWrist, at.extend(SEQUENCE_WRIST_HEIGHT_M))]);
                        directions_deg.push(angle.to_degrees());
                    }
                    for trial in 0..settings.trials {
                        let spec = CaseSpec::Sequential { directions_deg: directions_deg.clone(), initial: i, trial };
                        push(spec, segments.clone(), i);
                    }
                }
            }
        }
        Protocol::Inbetween => {
            for (w, window) in setup.windows.iter().enumerate() {
                let goals: Vec<(CanonicalJoint, Vec3)> =
                    CONTROLLABLE_JOINTS.iter().map(|&j| (j, window.last.positions_in_world[j.index()])).collect();
                for trial in 0..settings.trials {
                    let spec = CaseSpec::Inbetween { window: w, interval_frames: window.interval_frames, trial };
                    push(spec, vec![goals.clone()], w);
                }
            }
        }
    }
    Ok(out)
}

/// SR and DTG of one goal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReachResult {
    pub joint: String,
    pub segment: usize,
    pub success: bool,
    /// DTG: minimum distance over the segment's frames, metres.
    #[serde(deserialize_with = "nan_from_null")]
    pub min_distance_m: f64,
    /// Frames from the segment's start to the first success.
    pub first_success_frame: Option<usize>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InbetweenResult {
    /// Mean joint distance at the last keyframe, metres.
    #[serde(deserialize_with = "nan_from_null")]
    pub keyframe_error_m: f64,
    #[serde(deserialize_with = "nan_from_null")]
    pub l2p: f64,
    #[serde(deserialize_with = "nan_from_null")]
    pub l2q: f64,
    pub npss: NpssTerms,
}

/// The measurements of one case.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaseResult {
    pub index: usize,
    pub seed: u64,
    pub spec: CaseSpec,
    pub reaches: Vec<ReachResult>,
    /// Frames of the generated motion, the initial frame included.
    pub frames: usize,
    #[serde(deserialize_with = "nan_from_null")]
    pub foot_skate: f64,
    #[serde(deserialize_with = "nan_from_null")]
    pub skating_ratio: f64,
    pub inbetween: Option<InbetweenResult>,
    /// Steps the engine had to replace because they were non-finite (should be 0).
    pub recovered_steps: u64,
}

/// Where the decoder comes from: each worker thread builds its own.
pub enum ModelSource {
    /// Random weights (machinery tests and timing only: never results).
    Untrained(u64),
    Onnx {
        bytes: Vec<u8>,
        metadata_json: String,
    },
}

impl ModelSource {
    pub fn build(&self) -> Result<Model, ModelError> {
        match self {
            ModelSource::Untrained(seed) => Ok(Model::untrained(*seed)),
            ModelSource::Onnx { bytes, metadata_json } => Model::load(bytes, metadata_json),
        }
    }

    pub fn is_untrained(&self) -> bool {
        matches!(self, ModelSource::Untrained(_))
    }
}

pub struct RunOptions {
    pub threads: usize,
    pub shard: Shard,
    pub engine: EngineConfig,
    /// Write one JSON per clip here.
    pub dump_dir: Option<PathBuf>,
    /// The finishing pass after the model, as the page runs it (the motion measured is the finished one).
    pub finishing: Option<FinishingConfig>,
}

/// Progress of a run, reported from the calling thread every two seconds and once at the end.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    pub done: usize,
    pub total: usize,
    pub elapsed_secs: f64,
}

/// Plays the cases of `shard` on `threads` workers (one engine each) and measures them; results in case order.
pub fn run(
    settings: &Settings,
    setup: &Setup,
    cases: &[Case],
    model: &ModelSource,
    reference: Option<&Reference>,
    options: &RunOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<Vec<CaseResult>, EvalError> {
    let selected: Vec<&Case> = cases.iter().filter(|c| options.shard.contains(c.index)).collect();
    if let Some(dir) = &options.dump_dir {
        std::fs::create_dir_all(dir).map_err(|e| EvalError::Io { path: dir.clone(), source: e })?;
    }
    let threads = options.threads.clamp(1, selected.len().max(1));
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<CaseResult, EvalError>>>> =
        Mutex::new((0..selected.len()).map(|_| None).collect());
    let started = std::time::Instant::now();
    let first_error: Mutex<Option<EvalError>> = Mutex::new(None);
    let worker = || {
        let setup_result = (|| -> Result<Engine, EvalError> {
            let initial = setup.initial.first().map(|s| s.1.clone()).unwrap_or_else(dataset::standing_pose);
            Ok(Engine::new(model.build()?, initial, options.engine, reference.cloned())?)
        })();
        let mut engine = match setup_result {
            Ok(e) => e,
            Err(e) => {
                if let Ok(mut slot) = first_error.lock() {
                    slot.get_or_insert(e);
                }
                // Drain so the progress loop ends.
                while next.fetch_add(1, Ordering::Relaxed) < selected.len() {
                    done.fetch_add(1, Ordering::Relaxed);
                }
                return;
            }
        };
        let mut scratch = Scratch::default();
        let finisher = options.finishing.map(|c| Finisher::new(c, engine.pose()));
        let mut player = Player { engine: &mut engine, finisher, goals: GoalSet::default() };
        loop {
            let i = next.fetch_add(1, Ordering::Relaxed);
            let Some(case) = selected.get(i) else { break };
            let outcome = run_case(settings, setup, case, &mut player, &mut scratch, options.dump_dir.as_ref());
            if let Ok(mut r) = results.lock() {
                if let Some(slot) = r.get_mut(i) {
                    *slot = Some(outcome);
                }
            }
            done.fetch_add(1, Ordering::Relaxed);
        }
    };
    let total = selected.len();
    let panicked = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads).map(|_| scope.spawn(&worker)).collect();
        loop {
            let d = done.load(Ordering::Relaxed);
            if d >= total || handles.iter().all(|h| h.is_finished()) {
                break;
            }
            progress(Progress { done: d, total, elapsed_secs: started.elapsed().as_secs_f64() });
            // Sleep in short slices so a finished run returns at once.
            for _ in 0..20 {
                if done.load(Ordering::Relaxed) >= total {
                    break;
                }
                std::thread::sleep(std::time::Duration::from_millis(100));
            }
        }
        handles.into_iter().map(|h| h.join()).any(|r| r.is_err())
    });
    progress(Progress { done: done.load(Ordering::Relaxed), total, elapsed_secs: started.elapsed().as_secs_f64() });
    if panicked {
        return Err(EvalError::Worker);
    }
    if let Some(e) = first_error.into_inner().ok().flatten() {
        return Err(e);
    }
    let results = results.into_inner().map_err(|_| EvalError::Worker)?;
    results.into_iter().map(|r| r.unwrap_or(Err(EvalError::Worker))).collect()
}

/// Buffers reused from case to case (one set per worker).
#[derive(Default)]
struct Scratch {
    positions: Vec<[Vec3; JOINT_COUNT]>,
    rotations: Vec<[Quat; JOINT_COUNT]>,
}

/// The engine as the protocols drive it: the model alone, or with the finishing pass after it, given the body's
/// goals as the page gives them (`finishing::body_goals`).
struct Player<'a> {
    engine: &'a mut Engine,
    finisher: Option<Finisher>,
    goals: GoalSet,
}

impl Player<'_> {
    fn reset(&mut self, initial: PoseState, seed: u64) {
        self.engine.reset(initial, seed);
        if let Some(f) = self.finisher.as_mut() {
            f.reset(self.engine.pose());
        }
        self.goals = GoalSet::default();
    }

    fn set_goals(&mut self, goals: GoalSet) {
        self.goals = match &self.finisher {
            Some(f) => finishing::body_goals(&goals, f.pose()),
            None => goals,
        };
        self.engine.set_goals(self.goals);
    }

    fn set_inbetween(&mut self, target: InbetweenTarget) {
        self.goals = target.goals();
        self.engine.set_inbetween(target);
    }

    fn step(&mut self) -> &Pose {
        let dt_secs = 1.0 / self.engine.model().meta.fps;
        let raw = self.engine.step();
        match self.finisher.as_mut() {
            Some(f) => f.finish(raw, &self.goals, dt_secs),
            None => raw,
        }
    }
}

fn goal_set(goals: &[(CanonicalJoint, Vec3)]) -> GoalSet {
    goals
        .iter()
        .fold(GoalSet::default(), |set, &(j, p)| set.with_goal(j, Goal { position_in_world: p, deadline_frame: None }))
}

fn reach_of(frames: &[[Vec3; JOINT_COUNT]], joint: CanonicalJoint, goal: Vec3, segment: usize) -> ReachResult {
    let r = metrics::reach(frames, joint, goal);
    ReachResult {
        joint: joint.name().to_string(),
        segment,
        success: r.success,
        min_distance_m: r.min_distance_m as f64,
        first_success_frame: r.first_success_frame,
    }
}

fn run_case(
    settings: &Settings,
    setup: &Setup,
    case: &Case,
    engine: &mut Player,
    scratch: &mut Scratch,
    dump_dir: Option<&PathBuf>,
) -> Result<CaseResult, EvalError> {
    let fps = engine.engine.model().meta.fps;
    let recovered_before = engine.engine.recovered_steps;
    let frames = &mut scratch.positions;
    frames.clear();
    scratch.rotations.clear();
    let mut reaches = Vec::new();
    let mut inbetween = None;
    match &case.spec {
        CaseSpec::SingleJoint { .. } | CaseSpec::MultiJoint { .. } => {
            let initial = &setup.initial.get(case.start).ok_or_else(|| EvalError::Settings("initial pose".into()))?.1;
            engine.reset(initial.clone(), case.seed);
            let goals = case.segments.first().cloned().unwrap_or_default();
            engine.set_goals(goal_set(&goals));
            frames.push(initial.positions_in_world);
            for _ in 1..settings.clip_frames {
                frames.push(engine.step().positions_in_world);
            }
            reaches.extend(goals.iter().map(|&(j, g)| reach_of(frames, j, g, 0)));
        }
        CaseSpec::Sequential { .. } => {
            let initial = &setup.initial.get(case.start).ok_or_else(|| EvalError::Settings("initial pose".into()))?.1;
            engine.reset(initial.clone(), case.seed);
            frames.push(initial.positions_in_world);
            for (s, goals) in case.segments.iter().enumerate() {
                // A segment ends when its goal is reached (within the success radius) or after its 8-s budget.
                engine.set_goals(goal_set(goals));
                let start = frames.len() - 1;
                for _ in 1..settings.clip_frames {
                    let p = engine.step().positions_in_world;
                    frames.push(p);
                    if goals.iter().all(|&(j, g)| p[j.index()].distance(g) <= metrics::SUCCESS_RADIUS_M) {
                        break;
                    }
                }
                reaches.extend(goals.iter().map(|&(j, g)| reach_of(&frames[start..], j, g, s)));
            }
        }
        CaseSpec::Inbetween { .. } => {
            let window = setup.windows.get(case.start).ok_or_else(|| EvalError::Settings("window".into()))?;
            let n = window.interval_frames;
            engine.reset(window.first.clone(), case.seed);
            engine.set_inbetween(InbetweenTarget { pose: window.last.clone(), frame: n as u64 });
            frames.push(window.first.positions_in_world);
            scratch.rotations.push(window.first.rotations_in_world);
            for _ in 0..n {
                let p = engine.step();
                frames.push(p.positions_in_world);
                scratch.rotations.push(p.rotations_in_world);
            }
            let goals = case.segments.first().cloned().unwrap_or_default();
            reaches.extend(goals.iter().map(|&(j, g)| reach_of(frames, j, g, 0)));
            // The transition: the frames strictly between the keyframes (Harvey et al. 2020).
            let inner = 1..n;
            let generated_q = metrics::quaternion_channels(&scratch.rotations[inner.clone()]);
            let truth_q = metrics::quaternion_channels(&window.truth_rotations[inner.clone()]);
            inbetween = Some(InbetweenResult {
                keyframe_error_m: match (frames.get(n), window.truth_positions.get(n)) {
                    (Some(g), Some(t)) => metrics::mean_joint_error_m(g, t) as f64,
                    _ => f64::NAN,
                },
                l2p: metrics::l2p(
                    &frames[inner.clone()],
                    &window.truth_positions[inner.clone()],
                    &setup.position_std_m,
                ),
                l2q: metrics::l2q(&scratch.rotations[inner.clone()], &window.truth_rotations[inner]),
                npss: metrics::npss_terms(&generated_q, &truth_q, JOINT_COUNT * 4),
            });
        }
    }
    let result = CaseResult {
        index: case.index,
        seed: case.seed,
        spec: case.spec.clone(),
        reaches,
        frames: frames.len(),
        foot_skate: metrics::foot_skate(frames, fps) as f64,
        skating_ratio: metrics::skating_ratio(frames, fps) as f64,
        inbetween,
        recovered_steps: engine.engine.recovered_steps - recovered_before,
    };
    if let Some(dir) = dump_dir {
        write_dump(dir, settings.protocol, case, &result, frames, fps)?;
    }
    Ok(result)
}

fn write_dump(
    dir: &std::path::Path,
    protocol: Protocol,
    case: &Case,
    result: &CaseResult,
    frames: &[[Vec3; JOINT_COUNT]],
    fps: f32,
) -> Result<(), EvalError> {
    let positions: Vec<Vec<[f32; 3]>> = frames.iter().map(|f| f.iter().map(|p| p.to_array()).collect()).collect();
    let json = serde_json::json!({
        "protocol": protocol.name(),
        "case": case.spec,
        "index": case.index,
        "seed": case.seed,
        "goals": case.goal_points(),
        "result": result,
        "fps": fps,
        "units": "metres, Z-up",
        "joints": JOINT_NAMES,
        "positions_m": positions,
    });
    let path = dir.join(format!("{}-{:05}.json", protocol.name(), case.index));
    std::fs::write(&path, json.to_string()).map_err(|e| EvalError::Io { path, source: e })
}

/// The protocol choices this implementation makes where supplementary D leaves room, as written in reports.
pub fn choices(protocol: Protocol) -> Vec<String> {
    let mut out = vec![
        "Clips are 8 s = 240 frames at 30 fps, the initial frame included (Algorithm 1: T = 240, 239 steps)."
            .to_string(),
        "Initial poses: the first stored frame of held-out test clips, half from walking clips (locomotion, \
         locomotion-turn) and half from standing ones (reach-up, gesture), each group sorted by name and sampled \
         evenly; each is moved to the origin facing +X, and goals are placed in that frame."
            .to_string(),
        "Case seeds depend only on the base seed, the protocol and the case index (not on threads or shards)."
            .to_string(),
        "SR: within 10 cm at any frame; DTG: minimum distance over the clip; FS: the lowest of the four foot joints \
         sliding more than 0.667 cm per frame; skating ratio as GMD/OmniControl."
            .to_string(),
    ];
    match protocol {
        Protocol::SingleJoint => out.push(
            "Goals: 5 angles (0°, 72°, …) from the initial heading × 5 heights 0.5–1.8 m × 5 horizontal distances \
             0.5–5 m from the initial pelvis, all evenly spaced with both ends included; untimed."
                .to_string(),
        ),
        Protocol::MultiJoint => {
            out.push(
                "Target poses: the middle frame of held-out test clips (walking and standing kinds), sorted by name \
                 and sampled evenly; each is placed with its pelvis at one of 5 directions × 5 distances (0.5–5 m) \
                 facing the direction of travel, the 25 placements cycled over the target × initial × trial cases."
                    .to_string(),
            );
            out.push(
                "k joints: the six cyclic runs of k consecutive joints in the order pelvis, left ankle, right ankle, \
                 head, left wrist, right wrist (each joint is controlled in k of the six); k = 6 is the one full set. \
                 Each subset runs every target × initial × trial case. The Mean column pools all (clip, joint) pairs, \
                 which equals the mean of the per-joint means since the subsets are balanced."
                    .to_string(),
            );
        }
        Protocol::Sequential => out.push(
            "Three right-wrist goals at 1.0 m height, each 5 m from the previous one (the first from the initial \
             pelvis) in one of 5 absolute directions (0°, 72°, … from the initial heading): 125 paths. A segment \
             ends when its goal is within 10 cm or after 239 steps (8 s); the next goal then starts (feedback \
             re-armed). SR and DTG per segment over that segment's frames; FS over the whole motion."
                .to_string(),
        ),
        Protocol::Inbetween => out.push(
            "Windows: per interval (0.5, 1, 2, 4, 8 s = 15…240 frames between keyframes), held-out test clips long \
             enough, sorted by name and sampled evenly; keyframes at the clip's first stored frame and interval \
             frames later, the window moved so the first keyframe is at the origin facing +X. The engine's \
             in-betweening (six joint goals with the deadline, keyframe feedback α = 0.05). Keyframe error: mean \
             joint distance at the last frame. L2P, L2Q, NPSS over the frames strictly between the keyframes; L2P \
             channels divided by the per-channel std of training windows expressed relative to their first frame; \
             L2Q over global quaternions in the ground truth's hemisphere; NPSS with the |DFT|² power spectrum of \
             the 88 time-continuous global quaternion channels, pooled over windows by the ground truth's power."
                .to_string(),
        ),
    }
    out
}
