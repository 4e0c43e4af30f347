//! The dataset builder behind `comet prep` (supplementary A.3): resample to 30 fps, re-ground, drop clips with
//! excessive foot lifting, cut 8-s windows, per-channel statistics and an 80/10/10 split by clip.
//!
//! Output layout: `models/FORMAT.md`, "Dataset". The builder only reads the data folder; it never writes there.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use serde::Serialize;

use crate::contact;
use crate::features::{self, Standardisation, DELTA_DIM, POSE_DIM};
use crate::import;
use crate::npy;
use crate::skeleton::{CanonicalJoint, JOINT_COUNT};

pub const FPS: f32 = 30.0;
/// Window length: the 8-s receptive field of the paper's Transformer (A.3).
pub const WINDOW_FRAMES: usize = 240;
pub const WINDOW_STRIDE: usize = 120;
/// Clips (and trailing pieces) shorter than this are not worth a window.
pub const MIN_CLIP_FRAMES: usize = 30;
/// A frame "lifts" when even the lowest foot joint is this high above the floor.
pub const LIFT_HEIGHT_M: f32 = 0.15;
/// Clips lifting their feet in more than this fraction of frames are dropped (A.1: "excessive foot lifting").
pub const MAX_LIFT_FRACTION: f32 = 0.25;

/// Sources of the shipped default dataset (HDM05's share-alike licence keeps it out: `../shared/mocap/README.md`).
pub const DEFAULT_SOURCES: [&str; 4] = ["bandai-namco-2", "cmu-przestr", "cmu-iclone", "cmu-una-dinosauria-readfile"];
pub const HDM05_SOURCE: &str = "hdm05-jointlearning";

#[derive(Debug, thiserror::Error)]
pub enum PrepError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("data folder {0} holds none of the sources {1:?} (each needs a MANIFEST.csv)")]
    NoSources(PathBuf, Vec<String>),
    #[error("{path}: line {line}: {problem}")]
    Manifest { path: PathBuf, line: usize, problem: String },
    #[error("no clip survived preprocessing")]
    Empty,
}

pub struct PrepOptions {
    pub data_dir: PathBuf,
    pub out_dir: PathBuf,
    pub sources: Vec<String>,
    pub seed: u64,
    pub threads: usize,
    /// Adds to the training split, for each walking clip, the same walk set off from standing and brought to a
    /// stop ([`onset_stop_frames`]): the data's walks start and end in motion.
    pub onset_stop: bool,
}

/// The onset and stop of [`onset_stop_frames`]: the first frame is held this long before the walk sets off, and
/// its last frame after it stops (0.8 s).
pub const ONSET_HOLD_FRAMES: usize = 24;
/// The time warp's rate ramps from 0 to 1 (and back) over this many frames (1.5 s), a smoothstep.
pub const ONSET_RAMP_FRAMES: usize = 45;
/// Clips whose median pelvis speed lies in this range (m/s) are walks, and get an onset and a stop...
pub const ONSET_WALK_MPS: (f32, f32) = (0.5, 2.0);
/// ...unless the lowest foot joint ever rises this high (m): a flight phase, which slowed down would float.
pub const ONSET_FLIGHT_M: f32 = 0.03;

/// The time warp that makes a walk start and stop: fractional frame indices into a walking clip (`frames` long)
/// that hold `start` for [`ONSET_HOLD_FRAMES`], ramp the playback rate up from 0 to 1 over [`ONSET_RAMP_FRAMES`],
/// play on, ramp it down to 0 so as to land on `end`, and hold that. Slowing a recorded walk keeps its contacts
/// (a planted foot stays where it is at any rate), so the start and stop step without sliding; they are slowed
/// strides, not a person's first step. `start` and `end` should both be double-support frames. None when the clip
/// between them is too short for both ramps and a second of walking.
pub fn onset_stop_frames(start: usize, end: usize) -> Option<Vec<f32>> {
    let ramp = ONSET_RAMP_FRAMES;
    let smoothstep = |x: f32| x * x * (3.0 - 2.0 * x);
    // A ramp's rates, and the source frames it covers (half its length).
    let rates: Vec<f32> = (1..=ramp).map(|k| smoothstep(k as f32 / ramp as f32)).collect();
    let covered: f32 = rates.iter().sum();
    let (start_f, end_f) = (start as f32, end as f32);
    if end_f - start_f < 2.0 * covered + FPS {
        return None;
    }
    let mut frames = vec![start_f; ONSET_HOLD_FRAMES];
    let mut u = start_f;
    for &r in &rates {
        u += r;
        frames.push(u);
    }
    // Cruise at the recorded rate while the ramp down still fits before `end`.
    while u + 1.0 + covered <= end_f {
        u += 1.0;
        frames.push(u);
    }
    // The ramp down, scaled to land on `end` exactly.
    let scale = (end_f - u) / covered;
    for &r in rates.iter().rev() {
        u += r * scale;
        frames.push(u.min(end_f));
    }
    frames.extend(std::iter::repeat_n(end_f, ONSET_HOLD_FRAMES));
    Some(frames)
}

/// The frame of `states[range]` nearest double support: where the higher of the two feet (each its lowest joint)
/// is lowest.
fn double_support_frame(states: &[features::PoseState], range: std::ops::Range<usize>) -> usize {
    let higher = |s: &features::PoseState| {
        let foot = |f| contact::lowest_joint_of_foot(&s.positions_in_world, f).1.z;
        foot(0).max(foot(1))
    };
    let mut best = (range.start, f32::INFINITY);
    for i in range {
        let h = higher(&states[i]);
        if h < best.1 {
            best = (i, h);
        }
    }
    best.0
}

/// The median horizontal pelvis speed of `states` at [`FPS`], m/s.
fn median_pelvis_speed(states: &[features::PoseState]) -> f32 {
    let mut speeds: Vec<f32> = states
        .windows(2)
        .map(|w| (w[1].root.pelvis_xy_in_world - w[0].root.pelvis_xy_in_world).length() * FPS)
        .filter(|v| v.is_finite())
        .collect();
    if speeds.is_empty() {
        return 0.0;
    }
    speeds.sort_by(f32::total_cmp);
    speeds[speeds.len() / 2]
}

/// One row of a source folder's MANIFEST.csv.
#[derive(Clone, Debug)]
struct ManifestRow {
    source: String,
    path: String,
    category: String,
    style: String,
}

#[derive(Clone, Debug, Serialize)]
pub struct ClipRecord {
    pub name: String,
    pub source: String,
    pub licence: String,
    pub category: String,
    pub style: String,
    pub split: String,
    pub first_row: usize,
    pub frames: usize,
    pub seconds: f32,
    pub rig: String,
}

#[derive(Clone, Debug, Serialize)]
pub struct DroppedClip {
    pub name: String,
    pub source: String,
    pub reason: String,
}

#[derive(Debug, Default, Serialize)]
pub struct SourceSummary {
    pub kept_clips: usize,
    pub dropped_clips: usize,
    pub kept_minutes: f32,
    pub dropped_minutes: f32,
}

#[derive(Debug, Serialize)]
pub struct Manifest {
    pub fps: f32,
    pub window_frames: usize,
    pub window_stride: usize,
    pub rows: usize,
    pub windows: BTreeMap<String, usize>,
    pub per_source: BTreeMap<String, SourceSummary>,
    pub minutes_per_category: BTreeMap<String, f32>,
    pub minutes_per_split: BTreeMap<String, f32>,
    pub dropped: Vec<DroppedClip>,
    /// Walks of the training split that got an onset-and-stop copy (`PrepOptions::onset_stop`).
    pub onset_stop_clips: usize,
    pub rules: BTreeMap<String, String>,
}

/// Licence of each source (`../shared/mocap/README.md`).
pub fn licence_of(source: &str) -> &'static str {
    if source.starts_with("bandai-namco") {
        "CC BY-NC 4.0 (Bandai Namco Research Motion Dataset)"
    } else if source.starts_with("cmu") || source.contains("cmu-") {
        "CMU Graphics Lab Motion Capture Database terms (mocap.cs.cmu.edu)"
    } else if source.starts_with("hdm05") {
        "CC BY-SA 3.0 (HDM05)"
    } else if source.contains("100style") {
        "CC BY 4.0 (100STYLE)"
    } else {
        "unknown"
    }
}

/// A clip after preprocessing: its frames' features.
struct PreparedClip {
    poses: Vec<f32>,
    deltas: Vec<f32>,
    roots: Vec<f32>,
    positions: Vec<f32>,
    frames: usize,
    rig: String,
}

enum ClipOutcome {
    /// The clip, and with [`PrepOptions::onset_stop`] for a walk, the same walk set off from standing and stopped.
    Kept(PreparedClip, Option<PreparedClip>),
    Dropped {
        reason: String,
        seconds: f32,
    },
}

fn prepare_clip(path: &Path, onset_stop: bool) -> ClipOutcome {
    let loaded = match import::load_canonical_file(path) {
        Ok(l) => l,
        Err(e) => return ClipOutcome::Dropped { reason: format!("import failed: {e}"), seconds: 0.0 },
    };
    let source_seconds = loaded.motion.duration_secs();
    let motion = crate::retarget::with_canonical_proportions(&loaded.motion).resampled(FPS);
    let motion = import::reground(motion);
    let frames_all = motion.frame_count;
    if frames_all < MIN_CLIP_FRAMES + 1 {
        return ClipOutcome::Dropped {
            reason: format!("too short ({frames_all} frames at 30 fps)"),
            seconds: source_seconds,
        };
    }
    let states = features::states_from_motion(&motion);
    let lifted = states.iter().filter(|s| contact::lowest_foot_height_m(&s.positions_in_world) > LIFT_HEIGHT_M).count();
    let lift_fraction = lifted as f32 / states.len() as f32;
    if lift_fraction > MAX_LIFT_FRACTION {
        return ClipOutcome::Dropped {
            reason: format!(
                "excessive foot lifting ({:.0} % of frames above {LIFT_HEIGHT_M} m)",
                lift_fraction * 100.0
            ),
            seconds: source_seconds,
        };
    }
    if states.iter().any(|s| s.pose.iter().any(|x| !x.is_finite())) {
        return ClipOutcome::Dropped { reason: "non-finite features".into(), seconds: source_seconds };
    }
    let walk = onset_stop
        && (ONSET_WALK_MPS.0..=ONSET_WALK_MPS.1).contains(&median_pelvis_speed(&states))
        && states.iter().all(|s| contact::lowest_foot_height_m(&s.positions_in_world) < ONSET_FLIGHT_M);
    let warped = walk
        .then(|| {
            let n = states.len();
            let start = double_support_frame(&states, 1..(1 + FPS as usize).min(n));
            let end = double_support_frame(&states, n.saturating_sub(FPS as usize).max(start + 1)..n);
            onset_stop_frames(start, end)
        })
        .flatten()
        .map(|frames| {
            let warped = import::reground(motion.sampled_at(&frames, FPS));
            clip_from_states(&features::states_from_motion(&warped), loaded.rig.clone())
        });
    ClipOutcome::Kept(clip_from_states(&states, loaded.rig), warped)
}

/// A clip's rows from its frames' states. Frame 0 has no velocity: rows start at frame 1.
fn clip_from_states(states: &[features::PoseState], rig: String) -> PreparedClip {
    let rows = &states[1..];
    let frames = rows.len();
    let mut clip = PreparedClip {
        poses: Vec::with_capacity(frames * POSE_DIM),
        deltas: Vec::with_capacity(frames * DELTA_DIM),
        roots: Vec::with_capacity(frames * 3),
        positions: Vec::with_capacity(frames * JOINT_COUNT * 3),
        frames,
        rig,
    };
    let mut delta = [0.0f32; DELTA_DIM];
    for (i, s) in rows.iter().enumerate() {
        clip.poses.extend_from_slice(&s.pose);
        match rows.get(i + 1) {
            Some(next) => s.delta_to(next, &mut delta),
            None => delta = [0.0; DELTA_DIM],
        }
        clip.deltas.extend_from_slice(&delta);
        clip.roots.extend_from_slice(&[s.root.pelvis_xy_in_world.x, s.root.pelvis_xy_in_world.y, s.root.yaw]);
        for p in &s.positions_in_world {
            clip.positions.extend_from_slice(&p.to_array());
        }
    }
    clip
}

/// Minimal CSV reader for the manifests (quoted fields may hold commas).
fn parse_csv_line(line: &str) -> Vec<String> {
    let mut fields = Vec::new();
    let mut field = String::new();
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '"' if quoted && chars.peek() == Some(&'"') => {
                field.push('"');
                chars.next();
            }
            '"' => quoted = !quoted,
            ',' if !quoted => fields.push(std::mem::take(&mut field)),
            _ => field.push(c),
        }
    }
    fields.push(field);
    fields
}

fn read_manifest(data_dir: &Path, source: &str) -> Result<Vec<ManifestRow>, PrepError> {
    let path = data_dir.join(source).join("MANIFEST.csv");
    let text = std::fs::read_to_string(&path).map_err(|e| PrepError::Io { path: path.clone(), source: e })?;
    let mut lines = text.lines();
    let header = parse_csv_line(lines.next().unwrap_or(""));
    let column = |name: &str| header.iter().position(|h| h == name);
    let (Some(c_path), Some(c_category), Some(c_style)) = (column("path"), column("category"), column("style")) else {
        return Err(PrepError::Manifest { path, line: 1, problem: "header lacks path/category/style".into() });
    };
    let mut rows = Vec::new();
    for (i, line) in lines.enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let f = parse_csv_line(line);
        let get = |c: usize| f.get(c).cloned();
        let (Some(p), Some(category), Some(style)) = (get(c_path), get(c_category), get(c_style)) else {
            return Err(PrepError::Manifest { path: path.clone(), line: i + 2, problem: "too few fields".into() });
        };
        let lower = p.to_ascii_lowercase();
        if lower.ends_with(".bvh") || lower.ends_with(".amc") {
            rows.push(ManifestRow { source: source.to_string(), path: p, category, style });
        }
    }
    Ok(rows)
}

/// Deterministic 80/10/10 split by clip, stratified by source and category so every split sees every kind of
/// motion. Returns 0 (train), 1 (val) or 2 (test) per row.
fn split_clips(rows: &[ManifestRow], seed: u64) -> Vec<u8> {
    let mut groups: BTreeMap<(String, String), Vec<usize>> = BTreeMap::new();
    for (i, r) in rows.iter().enumerate() {
        groups.entry((r.source.clone(), r.category.clone())).or_default().push(i);
    }
    let mut split = vec![0u8; rows.len()];
    let mut state = seed ^ 0x9E37_79B9_7F4A_7C15;
    let mut next = move || {
        // splitmix64
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    };
    for members in groups.values_mut() {
        for i in (1..members.len()).rev() {
            let j = (next() % (i as u64 + 1)) as usize;
            members.swap(i, j);
        }
        let n = members.len();
        let n_test = (n as f32 * 0.1).round() as usize;
        let n_val = (n as f32 * 0.1).round() as usize;
        for (k, &m) in members.iter().enumerate() {
            split[m] = if k < n_test {
                2
            } else if k < n_test + n_val {
                1
            } else {
                0
            };
        }
    }
    split
}

const SPLIT_NAMES: [&str; 3] = ["train", "val", "test"];
/// Appended to a walk's name for its onset-and-stop copy (`PrepOptions::onset_stop`).
pub const ONSET_STOP_SUFFIX: &str = "#onset-stop";

/// Window starts for a clip of `frames` rows: 8-s windows every 4 s; a shorter clip is one window, and a trailing
/// piece long enough for training gets a window that ends at the clip's end.
pub fn window_starts(frames: usize) -> Vec<(usize, usize)> {
    if frames <= WINDOW_FRAMES {
        return vec![(0, frames)];
    }
    let mut out = Vec::new();
    let mut start = 0;
    while start + WINDOW_FRAMES <= frames {
        out.push((start, WINDOW_FRAMES));
        start += WINDOW_STRIDE;
    }
    let last_end = out.last().map(|(s, l)| s + l).unwrap_or(0);
    if frames - last_end >= MIN_CLIP_FRAMES {
        out.push((frames - WINDOW_FRAMES, WINDOW_FRAMES));
    }
    out
}

/// Builds the dataset. `progress` receives human-readable lines.
pub fn run(options: &PrepOptions, progress: &mut (dyn FnMut(&str) + Send)) -> Result<Manifest, PrepError> {
    let mut rows = Vec::new();
    for source in &options.sources {
        if options.data_dir.join(source).join("MANIFEST.csv").is_file() {
            rows.extend(read_manifest(&options.data_dir, source)?);
        } else {
            progress(&format!("source {source}: not found under the data folder, skipped"));
        }
    }
    if rows.is_empty() {
        return Err(PrepError::NoSources(options.data_dir.clone(), options.sources.clone()));
    }
    progress(&format!("{} clips listed in {} sources", rows.len(), options.sources.len()));
    let splits = split_clips(&rows, options.seed);

    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let outcomes: Vec<Mutex<Option<ClipOutcome>>> = (0..rows.len()).map(|_| Mutex::new(None)).collect();
    let progress_lock = Mutex::new(progress);
    std::thread::scope(|scope| {
        for _ in 0..options.threads.max(1) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(row) = rows.get(i) else { break };
                let outcome = prepare_clip(&options.data_dir.join(&row.source).join(&row.path), options.onset_stop);
                if let Ok(mut slot) = outcomes[i].lock() {
                    *slot = Some(outcome);
                }
                let n = done.fetch_add(1, Ordering::Relaxed) + 1;
                if n % 250 == 0 || n == rows.len() {
                    if let Ok(mut p) = progress_lock.lock() {
                        (*p)(&format!("  {n}/{} clips processed", rows.len()));
                    }
                }
            });
        }
    });
    let progress = progress_lock.into_inner().unwrap_or_else(|e| e.into_inner());

    let mut poses = Vec::new();
    let mut deltas = Vec::new();
    let mut roots = Vec::new();
    let mut positions = Vec::new();
    let mut windows: Vec<i64> = Vec::new();
    let mut clips = Vec::new();
    let mut manifest = Manifest {
        fps: FPS,
        window_frames: WINDOW_FRAMES,
        window_stride: WINDOW_STRIDE,
        rows: 0,
        windows: BTreeMap::new(),
        per_source: BTreeMap::new(),
        minutes_per_category: BTreeMap::new(),
        minutes_per_split: BTreeMap::new(),
        dropped: Vec::new(),
        onset_stop_clips: 0,
        rules: BTreeMap::from([
            ("fps".into(), "resampled to 30 fps (slerp/lerp)".into()),
            ("ground".into(), "lowest joint of the clip at z = 0".into()),
            (
                "foot_lifting".into(),
                format!(
                    "dropped when the lowest foot joint is above {LIFT_HEIGHT_M} m in more than {:.0} % of frames",
                    MAX_LIFT_FRACTION * 100.0
                ),
            ),
            ("min_length".into(), format!("at least {MIN_CLIP_FRAMES} frames after resampling")),
            ("split".into(), "80/10/10 by clip, stratified by source and category, seeded".into()),
        ]),
    };
    if options.onset_stop {
        manifest.rules.insert(
            "onset_stop".into(),
            format!(
                "each training walk (median pelvis speed {}-{} m/s, no flight: the lowest foot always under {} m) \
                 also set off from standing and stopped: its first and last double-support frames held \
                 {ONSET_HOLD_FRAMES} frames, the playback rate ramped over {ONSET_RAMP_FRAMES} (name suffix \
                 {ONSET_STOP_SUFFIX})",
                ONSET_WALK_MPS.0, ONSET_WALK_MPS.1, ONSET_FLIGHT_M
            ),
        );
    }
    for ((row, slot), &split) in rows.iter().zip(outcomes).zip(&splits) {
        let name = format!("{}/{}", row.source, row.path);
        let split_name = SPLIT_NAMES[split as usize];
        match slot.into_inner().ok().flatten() {
            Some(ClipOutcome::Kept(clip, warped)) => {
                let summary = manifest.per_source.entry(row.source.clone()).or_default();
                summary.kept_clips += 1;
                summary.kept_minutes += clip.frames as f32 / FPS / 60.0;
                // The onset and stop only join the training split: the held-out splits stay as recorded.
                let warped = warped.filter(|_| split_name == "train");
                manifest.onset_stop_clips += usize::from(warped.is_some());
                let copies = std::iter::once((clip, name.clone()))
                    .chain(warped.map(|w| (w, format!("{name}{ONSET_STOP_SUFFIX}"))));
                for (clip, name) in copies {
                    let first_row = poses.len() / POSE_DIM;
                    let seconds = clip.frames as f32 / FPS;
                    *manifest.minutes_per_category.entry(row.category.clone()).or_default() += seconds / 60.0;
                    *manifest.minutes_per_split.entry(split_name.into()).or_default() += seconds / 60.0;
                    for (start, len) in window_starts(clip.frames) {
                        windows.extend_from_slice(&[(first_row + start) as i64, len as i64, split as i64]);
                        *manifest.windows.entry(split_name.into()).or_default() += 1;
                    }
                    poses.extend_from_slice(&clip.poses);
                    deltas.extend_from_slice(&clip.deltas);
                    roots.extend_from_slice(&clip.roots);
                    positions.extend_from_slice(&clip.positions);
                    clips.push(ClipRecord {
                        name,
                        source: row.source.clone(),
                        licence: licence_of(&row.source).into(),
                        category: row.category.clone(),
                        style: row.style.clone(),
                        split: split_name.into(),
                        first_row,
                        frames: clip.frames,
                        seconds,
                        rig: clip.rig,
                    });
                }
            }
            Some(ClipOutcome::Dropped { reason, seconds }) => {
                let summary = manifest.per_source.entry(row.source.clone()).or_default();
                summary.dropped_clips += 1;
                summary.dropped_minutes += seconds / 60.0;
                manifest.dropped.push(DroppedClip { name, source: row.source.clone(), reason });
            }
            None => {
                manifest.per_source.entry(row.source.clone()).or_default().dropped_clips += 1;
                manifest.dropped.push(DroppedClip { name, source: row.source.clone(), reason: "worker failed".into() });
            }
        }
    }
    if clips.is_empty() {
        return Err(PrepError::Empty);
    }
    let n_rows = poses.len() / POSE_DIM;
    manifest.rows = n_rows;

    // Statistics over the training split's rows only; the last row of each clip has no delta.
    let mut train_poses = Vec::new();
    let mut train_deltas = Vec::new();
    for c in clips.iter().filter(|c| c.split == "train") {
        train_poses.extend_from_slice(&poses[c.first_row * POSE_DIM..(c.first_row + c.frames) * POSE_DIM]);
        train_deltas.extend_from_slice(&deltas[c.first_row * DELTA_DIM..(c.first_row + c.frames - 1) * DELTA_DIM]);
    }
    let pose_stats = Standardisation::from_rows(&train_poses, POSE_DIM);
    let delta_stats = Standardisation::from_rows(&train_deltas, DELTA_DIM);

    let out = &options.out_dir;
    std::fs::create_dir_all(out).map_err(|e| PrepError::Io { path: out.clone(), source: e })?;
    let write = |name: &str, bytes: Vec<u8>| -> Result<(), PrepError> {
        let path = out.join(name);
        std::fs::write(&path, bytes).map_err(|e| PrepError::Io { path, source: e })
    };
    write("poses.npy", npy::to_bytes(&poses, &[n_rows, POSE_DIM]))?;
    write("deltas.npy", npy::to_bytes(&deltas, &[n_rows, DELTA_DIM]))?;
    write("roots.npy", npy::to_bytes(&roots, &[n_rows, 3]))?;
    write("positions.npy", npy::to_bytes(&positions, &[n_rows, JOINT_COUNT, 3]))?;
    write("windows.npy", npy::to_bytes(&windows, &[windows.len() / 3, 3]))?;
    write("clips.json", json(&clips).into_bytes())?;
    let stats = serde_json::json!({
        "pose_mean": pose_stats.mean, "pose_std": pose_stats.std,
        "delta_mean": delta_stats.mean, "delta_std": delta_stats.std,
        "rows": train_poses.len() / POSE_DIM,
    });
    write("stats.json", stats.to_string().into_bytes())?;
    write("manifest.json", json(&manifest).into_bytes())?;

    for (source, s) in &manifest.per_source {
        progress(&format!(
            "{source}: kept {} clips ({:.1} min), dropped {} ({:.1} min)",
            s.kept_clips, s.kept_minutes, s.dropped_clips, s.dropped_minutes
        ));
    }
    for (category, minutes) in &manifest.minutes_per_category {
        progress(&format!("  {category}: {minutes:.1} min"));
    }
    Ok(manifest)
}

fn json<T: Serialize>(value: &T) -> String {
    serde_json::to_string_pretty(value).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_standing_keyframe_is_the_stillest_neutral_standing_start_of_the_test_split() {
        let clip = |name: &str, category: &str, split: &str, first: usize| serde_json::json!({ "name": name, "category": category, "split": split, "first_row": first, "frames": 10 });
        let clips = [
            clip("walk_normal_1", "locomotion:walk", "test", 0),
            clip("wave_active_1", "gesture:wave-right-hand", "test", 10),
            clip("wave_normal_1", "gesture:wave-right-hand", "test", 20),
            clip("raise_normal_2", "reach-up:raise-up-right-hand", "test", 30),
            clip("raise_normal_3", "reach-up:raise-up-right-hand", "train", 40),
        ];
        // Root x drifts per clip: the walk 1 m a frame, the active wave not at all, the neutral ones 2 and 1 cm.
        let drift = [1.0, 0.0, 0.02, 0.01, 0.0];
        let roots: Vec<f32> = (0..50).flat_map(|r| [drift[r / 10] * (r % 10) as f32, 0.0, 0.0]).collect();
        let (row, picked) = standing_still_row(&clips, &roots).expect("a standing clip");
        assert_eq!((row, picked["name"].as_str()), (30, Some("raise_normal_2")));
        // Without a neutral-style name, the stillest of all standing starts.
        let unnamed: Vec<_> =
            clips.iter().filter(|c| !c["name"].as_str().unwrap().contains("normal")).cloned().collect();
        assert_eq!(standing_still_row(&unnamed, &roots).map(|(row, _)| row), Some(10));
    }

    #[test]
    fn the_onset_and_stop_hold_ramp_and_land_on_their_frames() {
        let frames = onset_stop_frames(3, 200).expect("long enough");
        let hold = ONSET_HOLD_FRAMES;
        assert!(frames[..hold].iter().all(|&f| f == 3.0));
        assert!(frames[frames.len() - hold..].iter().all(|&f| f == 200.0));
        let steps: Vec<f32> = frames.windows(2).map(|w| w[1] - w[0]).collect();
        // Never backwards, never faster than the recording, and from a standstill by degrees.
        assert!(steps.iter().all(|&s| (0.0..=1.0 + 1e-4).contains(&s)), "{steps:?}");
        assert!(steps[hold] < 0.01 && steps[hold + ONSET_RAMP_FRAMES / 2] > 0.3);
        assert!((steps[hold + ONSET_RAMP_FRAMES + 5] - 1.0).abs() < 1e-4, "cruises at the recorded rate");
        // The slowing ends on the stop frame itself.
        assert_eq!(frames[frames.len() - hold - 1], 200.0);
        // Too short for two ramps and a second of walking.
        assert!(onset_stop_frames(0, ONSET_RAMP_FRAMES + 20).is_none());
    }

    #[test]
    fn csv_fields_may_hold_quoted_commas() {
        let f = parse_csv_line(r#"a.amc,241,"bend, reach: ""low""",x"#);
        assert_eq!(f, vec!["a.amc", "241", "bend, reach: \"low\"", "x"]);
    }

    #[test]
    fn windows_cover_short_and_long_clips() {
        assert_eq!(window_starts(100), vec![(0, 100)]);
        assert_eq!(window_starts(240), vec![(0, 240)]);
        // 400 rows: windows end at 240 and 360; the 40 trailing rows get a window ending at the clip's end.
        assert_eq!(window_starts(400), vec![(0, 240), (120, 240), (160, 240)]);
        assert_eq!(window_starts(370), vec![(0, 240), (120, 240)]);
    }

    #[test]
    fn split_is_roughly_80_10_10_per_group_and_deterministic() {
        let rows: Vec<ManifestRow> = (0..100)
            .map(|i| ManifestRow {
                source: "s".into(),
                path: format!("{i}.bvh"),
                category: "walk".into(),
                style: "n".into(),
            })
            .collect();
        let a = split_clips(&rows, 7);
        assert_eq!(a, split_clips(&rows, 7));
        assert_eq!(a.iter().filter(|&&s| s == 0).count(), 80);
        assert_eq!(a.iter().filter(|&&s| s == 2).count(), 10);
        assert_ne!(a, split_clips(&rows, 8));
    }
}

/// A named pose from the held-out test split: an initial pose or an in-betweening target for the app and the
/// evaluation. The root is moved to the origin facing +X (p is heading-relative, so only the root changes).
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
pub struct Keyframe {
    pub name: String,
    pub category: String,
    pub clip: String,
    pub pose: Vec<f32>,
    pub root: [f32; 3],
}

impl Keyframe {
    /// The engine state of the keyframe, where its root says; None when the pose has the wrong width.
    pub fn state(&self) -> Option<features::PoseState> {
        let pose = <[f32; POSE_DIM]>::try_from(self.pose.as_slice()).ok()?;
        let root =
            features::Root { pelvis_xy_in_world: glam::Vec2::new(self.root[0], self.root[1]), yaw: self.root[2] };
        Some(features::PoseState::from_pose_and_root(&pose, root))
    }
}

/// The keyframes of a `keyframes.json` file's text (`comet keyframes` writes it).
pub fn keyframes_from_json(text: &str) -> Result<Vec<Keyframe>, serde_json::Error> {
    #[derive(serde::Deserialize)]
    struct File {
        keyframes: Vec<Keyframe>,
    }
    Ok(serde_json::from_str::<File>(text)?.keyframes)
}

/// What to pick: a label, the category it comes from, and which frame of the clip.
const KEYFRAME_PICKS: [(&str, &str, Pick); 10] = [
    ("standing", "", Pick::StandingStill),
    ("walking", "locomotion:walk", Pick::Middle),
    ("running", "locomotion-run:run", Pick::Middle),
    ("turning left", "locomotion-turn:walk-turn-left", Pick::Middle),
    ("both hands up", "reach-up:raise-up-both-hands", Pick::HighestWrists),
    ("right hand up", "reach-up:raise-up-right-hand", Pick::HighestWrists),
    ("left hand up", "reach-up:raise-up-left-hand", Pick::HighestWrists),
    ("waving right hand", "gesture:wave-right-hand", Pick::HighestWrists),
    ("waving both hands", "gesture:wave-both-hands", Pick::HighestWrists),
    ("reaching up on tiptoe", "reach-up:jump up to grab", Pick::HighestWrists),
];

#[derive(Clone, Copy)]
enum Pick {
    /// The first frame of the clip that starts standing ([`starts_standing`]) whose pelvis moves least over its
    /// first [`STILL_FRAMES`], of the neutral style where the names carry one: a person standing, not a walk's
    /// first frame (which already walks) nor a styled stance that the motion would carry on.
    StandingStill,
    Middle,
    HighestWrists,
}

/// Whether a clip of this category starts from a standing pose (reaching and gestures).
pub fn starts_standing(category: &str) -> bool {
    category.starts_with("reach-up:") || category.starts_with("gesture:")
}

/// The neutral style in the Bandai-Namco names (`dataset-2_wave-right-hand_normal_010.bvh`).
const NEUTRAL_STYLE: &str = "_normal_";
/// Two seconds at the dataset's 30 fps.
const STILL_FRAMES: usize = 60;

/// A `clips.json` record's first row and frame count.
fn span(clip: &serde_json::Value) -> Option<(usize, usize)> {
    Some((clip["first_row"].as_u64()? as usize, clip["frames"].as_u64()? as usize))
}

/// The test clip of [`Pick::StandingStill`] and its first row.
fn standing_still_row<'a>(clips: &'a [serde_json::Value], roots: &[f32]) -> Option<(usize, &'a serde_json::Value)> {
    let standing: Vec<&serde_json::Value> =
        clips.iter().filter(|c| c["split"] == "test" && c["category"].as_str().is_some_and(starts_standing)).collect();
    let neutral: Vec<&serde_json::Value> =
        standing.iter().copied().filter(|c| c["name"].as_str().is_some_and(|n| n.contains(NEUTRAL_STYLE))).collect();
    let pool = if neutral.is_empty() { standing } else { neutral };
    let xy = |r: usize| Some(glam::Vec2::new(*roots.get(r * 3)?, *roots.get(r * 3 + 1)?));
    // How far the pelvis gets from where it starts over the first STILL_FRAMES.
    let travel_m = |first: usize, frames: usize| -> Option<f32> {
        let start = xy(first)?;
        (first..first + frames.min(STILL_FRAMES)).try_fold(0.0, |m: f32, r| Some(m.max(xy(r)?.distance(start))))
    };
    pool.into_iter()
        .filter_map(|c| {
            let (first, frames) = span(c)?;
            Some((travel_m(first, frames)?, first, c))
        })
        // Ties go to the name, so the choice is stable.
        .min_by(|(a, _, ca), (b, _, cb)| a.total_cmp(b).then_with(|| ca["name"].as_str().cmp(&cb["name"].as_str())))
        .map(|(_, first, c)| (first, c))
}

/// Picks [`KEYFRAME_PICKS`] from a dataset built by [`run`] (test split only; the first clip of each category in
/// name order, or for `standing` the stillest standing start, so the choice is stable).
pub fn keyframes(dataset_dir: &Path) -> Result<Vec<Keyframe>, PrepError> {
    let read = |name: &str| {
        let path = dataset_dir.join(name);
        std::fs::read(&path).map_err(|e| PrepError::Io { path, source: e })
    };
    let bad = |problem: String| PrepError::Manifest { path: dataset_dir.join("poses.npy"), line: 0, problem };
    let poses = npy::read_f32(&read("poses.npy")?).map_err(bad)?;
    let positions = npy::read_f32(&read("positions.npy")?).map_err(bad)?;
    let roots = npy::read_f32(&read("roots.npy")?).map_err(bad)?;
    let clips: Vec<serde_json::Value> = serde_json::from_slice(&read("clips.json")?).map_err(|e| bad(e.to_string()))?;
    if poses.shape.get(1) != Some(&POSE_DIM) {
        return Err(bad(format!("poses.npy has shape {:?}", poses.shape)));
    }
    if roots.shape.get(1) != Some(&3) {
        return Err(bad(format!("roots.npy has shape {:?}", roots.shape)));
    }
    let first_in_category = |category: &str| -> Option<&serde_json::Value> {
        clips
            .iter()
            .filter(|c| c["split"] == "test" && c["category"].as_str().is_some_and(|k| k.starts_with(category)))
            .min_by_key(|c| c["name"].as_str().unwrap_or("").to_string())
    };
    let highest_wrists = |first: usize, frames: usize| {
        let h = |r: usize| {
            let p = positions.data.get(r * JOINT_COUNT * 3..(r + 1) * JOINT_COUNT * 3);
            p.map_or(f32::NEG_INFINITY, |p| {
                p[CanonicalJoint::LeftWrist.index() * 3 + 2].max(p[CanonicalJoint::RightWrist.index() * 3 + 2])
            })
        };
        (first..first + frames).max_by(|&a, &b| h(a).total_cmp(&h(b))).unwrap_or(first)
    };
    let mut out = Vec::new();
    for (name, category, pick) in KEYFRAME_PICKS {
        let picked = match pick {
            Pick::StandingStill => standing_still_row(&clips, &roots.data),
            Pick::Middle => first_in_category(category).and_then(|c| span(c).map(|(first, n)| (first + n / 2, c))),
            Pick::HighestWrists => {
                first_in_category(category).and_then(|c| span(c).map(|(first, n)| (highest_wrists(first, n), c)))
            }
        };
        let Some((row, clip)) = picked else { continue };
        let Some(pose) = poses.data.get(row * POSE_DIM..(row + 1) * POSE_DIM) else { continue };
        out.push(Keyframe {
            name: name.into(),
            category: clip["category"].as_str().unwrap_or(category).into(),
            clip: clip["name"].as_str().unwrap_or("").into(),
            pose: pose.to_vec(),
            root: [0.0, 0.0, 0.0],
        });
    }
    Ok(out)
}
