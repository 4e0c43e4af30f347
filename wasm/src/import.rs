//! Import: any supported motion file (BVH, ASF/AMC) to a motion on the canonical rig (supplementary A.3's
//! "unified representation"), with what was detected along the way.
//!
//! One entry point for the CLI, the dataset builder and the browser, so all three read files identically.
// User data reaches this module: a panic here is a bug (TESTING.md, "No panics on user data").
#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used, clippy::panic))]

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::asf;
use crate::bvh::{self, BvhInfo, ImportOptions};
use crate::ground::{self, Floor};
use crate::motion::Motion;
use crate::retarget::{self, RigMapping};

pub use crate::ground::lowest_foot_heights;

/// Largest motion file we read from disk (the input budget's; the parsers check their text too).
pub const MAX_FILE_BYTES: u64 = crate::limits::MAX_FILE_BYTES as u64;

#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: {size} bytes is more than the {MAX_FILE_BYTES}-byte limit")]
    TooLarge { path: PathBuf, size: u64 },
    #[error("{0}")]
    Bvh(#[from] bvh::BvhError),
    #[error("{0}")]
    Asf(#[from] asf::AsfError),
    #[error("{0}")]
    Retarget(#[from] retarget::RetargetError),
    #[error("{path}: no ASF skeleton found beside this AMC file (expected e.g. SUBJECT.asf in the same folder)")]
    MissingAsf { path: PathBuf },
    #[error("{path}: unsupported file type (expected .bvh, or .amc with its .asf)")]
    UnsupportedFormat { path: PathBuf },
}

/// A source motion as read from its file (Z-up, metres), before retargeting.
#[derive(Clone, Debug)]
pub struct SourceMotion {
    pub motion: Motion,
    /// Present for BVH input.
    pub bvh_info: Option<BvhInfo>,
    pub format: &'static str,
    /// True when a leading calibration pose (T-pose frame 0) was dropped.
    pub dropped_calibration_frame: bool,
}

/// A motion on the canonical topology (source proportions scaled to the canonical height), and how it was mapped.
#[derive(Clone, Debug)]
pub struct CanonicalMotion {
    pub motion: Motion,
    pub rig: String,
    pub mapping: RigMapping,
    pub source: SourceMotion,
}

/// What `comet bvh-info` prints.
#[derive(Debug, Serialize)]
pub struct FileReport {
    pub format: &'static str,
    pub rig: Option<String>,
    pub rig_error: Option<String>,
    pub joints: Vec<String>,
    pub frames: usize,
    pub fps: f32,
    pub seconds: f32,
    pub units: Option<bvh::Units>,
    pub units_detected: Option<bool>,
    /// How sure the unit detection is (`given` when the caller chose them).
    pub units_confidence: Option<bvh::Confidence>,
    pub up_axis: Option<bvh::UpAxis>,
    pub up_detected: Option<bool>,
    pub up_confidence: Option<bvh::Confidence>,
    pub body_height_m: Option<f32>,
    pub dropped_calibration_frame: bool,
}

fn looks_like_character_creator(info: &BvhInfo) -> bool {
    info.joints.iter().any(|j| j.name.starts_with("CC_Base_") || j.name == "RL_BoneRoot")
}

/// Reads a BVH from bytes. Character Creator / iClone exports store the hips' rest height in the root OFFSET
/// and expect it added to the position channels; they are recognised by their joint names.
pub fn read_bvh(bytes: &[u8], options: &ImportOptions) -> Result<SourceMotion, ImportError> {
    let mut parsed = bvh::parse(bytes, options)?;
    if !options.root_offset_added && looks_like_character_creator(&parsed.info) {
        let options = ImportOptions { root_offset_added: true, ..options.clone() };
        parsed = bvh::parse(bytes, &options)?;
    }
    let (motion, dropped) = drop_calibration_frame(parsed.motion);
    Ok(SourceMotion { motion, bvh_info: Some(parsed.info), format: "bvh", dropped_calibration_frame: dropped })
}

fn read_limited(path: &Path) -> Result<Vec<u8>, ImportError> {
    let size = std::fs::metadata(path).map_err(|e| ImportError::Io { path: path.into(), source: e })?.len();
    if size > MAX_FILE_BYTES {
        return Err(ImportError::TooLarge { path: path.into(), size });
    }
    std::fs::read(path).map_err(|e| ImportError::Io { path: path.into(), source: e })
}

/// The ASF for an AMC: an `.asf` in the same folder whose stem prefixes the AMC's name (HDM05: `HDM_bd.asf`
/// for `HDM_bd_walk_001_120.amc`), else the folder's only `.asf`.
fn find_asf(amc: &Path) -> Option<PathBuf> {
    let dir = amc.parent()?;
    let amc_name = amc.file_name()?.to_string_lossy().to_string();
    let mut candidates: Vec<PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("asf")))
        .collect();
    candidates.sort();
    let prefixed = candidates
        .iter()
        .filter(|p| p.file_stem().is_some_and(|s| amc_name.starts_with(&*s.to_string_lossy())))
        .max_by_key(|p| p.file_stem().map(|s| s.len()).unwrap_or(0));
    match prefixed {
        Some(p) => Some(p.clone()),
        None if candidates.len() == 1 => candidates.pop(),
        None => None,
    }
}

/// AMC files carry no frame rate; ours (HDM05, CMU) are 120 fps, and HDM05 says so in the name (`_120`).
fn amc_fps(path: &Path) -> f32 {
    let stem = path.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_default();
    stem.rsplit('_').next().and_then(|s| s.parse::<f32>().ok()).filter(|f| (10.0..=1000.0).contains(f)).unwrap_or(120.0)
}

/// Reads a motion file from disk by its extension.
pub fn read_file(path: &Path, options: &ImportOptions) -> Result<SourceMotion, ImportError> {
    let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    match ext.as_str() {
        "bvh" => read_bvh(&read_limited(path)?, options),
        "amc" => {
            let asf_path = find_asf(path).ok_or_else(|| ImportError::MissingAsf { path: path.into() })?;
            let motion = asf::import(&read_limited(&asf_path)?, &read_limited(path)?, amc_fps(path))?;
            let (motion, dropped) = drop_calibration_frame(motion);
            Ok(SourceMotion { motion, bvh_info: None, format: "asf/amc", dropped_calibration_frame: dropped })
        }
        _ => Err(ImportError::UnsupportedFormat { path: path.into() }),
    }
}

/// Maps a source motion onto the canonical rig.
pub fn to_canonical(source: SourceMotion) -> Result<CanonicalMotion, ImportError> {
    let mapping = retarget::detect(&source.motion)?;
    let motion = retarget::retarget(&source.motion, &mapping)?;
    Ok(CanonicalMotion { motion, rig: mapping.rig.clone(), mapping, source })
}

/// Reads a file and maps it onto the canonical rig.
pub fn load_canonical_file(path: &Path) -> Result<CanonicalMotion, ImportError> {
    to_canonical(read_file(path, &ImportOptions::default())?)
}

/// Drops frame 0 when it is a calibration pose rather than motion (CMU conversions add a T-pose there): the
/// body jumps between frames 0 and 1 far more than it moves afterwards.
pub fn drop_calibration_frame(motion: Motion) -> (Motion, bool) {
    if motion.frame_count < 4 {
        return (motion, false);
    }
    let n = motion.joint_count();
    let mut p = vec![glam::Vec3::ZERO; 3 * n];
    let mut r = vec![glam::Quat::IDENTITY; n];
    for f in 0..3 {
        motion.world_pose(f, &mut p[f * n..(f + 1) * n], &mut r);
    }
    // Root-relative displacement, so walking or a moved root does not count.
    let jump = |a: usize, b: usize| -> f32 {
        let (ra, rb) = (p[a * n], p[b * n]);
        (0..n).map(|j| ((p[a * n + j] - ra) - (p[b * n + j] - rb)).length()).fold(0.0, f32::max)
    };
    let first = jump(0, 1);
    let next = jump(1, 2);
    if first.is_finite() && first > 0.10 && first > 8.0 * next.max(1e-3) {
        let count = motion.frame_count;
        (motion.slice(1, count), true)
    } else {
        (motion, false)
    }
}

/// Shifts a motion vertically so its lowest joint over the whole clip touches z = 0 (A.3):
/// [`ground::reground`] on [`Floor::LowestJoint`], by value.
pub fn reground(mut motion: Motion) -> Motion {
    ground::reground(&mut motion, Floor::LowestJoint);
    motion
}

/// The report of `comet bvh-info`.
pub fn report(source: &SourceMotion) -> FileReport {
    let (rig, rig_error) = match retarget::detect(&source.motion) {
        Ok(m) => (Some(m.rig), None),
        Err(e) => (None, Some(e.to_string())),
    };
    let info = source.bvh_info.as_ref();
    FileReport {
        format: source.format,
        rig,
        rig_error,
        joints: source.motion.joints.iter().map(|j| j.name.clone()).collect(),
        frames: source.motion.frame_count,
        fps: source.motion.fps(),
        seconds: source.motion.duration_secs(),
        units: info.map(|i| i.units),
        units_detected: info.map(|i| i.units_detected),
        units_confidence: info.map(|i| i.units_confidence),
        up_axis: info.map(|i| i.up),
        up_detected: info.map(|i| i.up_detected),
        up_confidence: info.map(|i| i.up_confidence),
        body_height_m: info.map(|i| i.body_height_m),
        dropped_calibration_frame: source.dropped_calibration_frame,
    }
}
