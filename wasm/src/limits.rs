//! Input budget: the one table of what user data may cost (file bytes, joints, dofs, frames, durations, values)
//! and the checks every input path calls, so a new parser cannot forget one.
//!
//! The numbers keep every hostile input under about 500 MB and 2 s (README, "Input limits"): a source clip is at
//! most [`MAX_JOINT_FRAMES`] joint-frames (112 MB of transforms), and at most [`MAX_FRAMES`] frames both as read
//! and after resampling to [`CANONICAL_FPS`], so the canonical clip, the retargeting buffers and the dataset
//! windows stay bounded too. Real clips use a small fraction of it (the longest real clip here is about 3 % of
//! the joint-frame budget).
// User data reaches this module: a panic here is a bug (TESTING.md, "No panics on user data").
#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used, clippy::panic))]

use std::fmt::Write as _;

/// Largest motion file read, in bytes (BVH, ASF, AMC).
pub const MAX_FILE_BYTES: usize = 128 * 1024 * 1024;
/// Most joints in a source hierarchy (BVH joints without End Sites; ASF root, bones and bone tips).
pub const MAX_JOINTS: usize = 1024;
/// Most animated values in one frame (BVH channels, ASF/AMC dofs): six per joint.
pub const MAX_DOFS_PER_FRAME: usize = 6 * MAX_JOINTS;
/// Most frames of a clip, as read and after resampling to [`CANONICAL_FPS`] (66 minutes at 30 fps).
pub const MAX_FRAMES: usize = 120_000;
/// Most joints × frames of a source clip (28 bytes each as rotations and translations).
pub const MAX_JOINT_FRAMES: usize = 4_000_000;
/// Shortest accepted frame time (10 kHz); shorter ones are typing errors that would collapse a clip to one frame.
pub const MIN_FRAME_TIME_SECS: f32 = 1e-4;
/// Longest accepted frame time (one frame a minute).
pub const MAX_FRAME_TIME_SECS: f32 = 60.0;
/// The rate every imported clip is resampled to before use (the dataset's and the model's rate).
pub const CANONICAL_FPS: f32 = 30.0;
/// Largest magnitude of any number in a motion file: far beyond any real offset, position or angle, and small
/// enough that unit scaling, axis conversion and kinematics over [`MAX_JOINTS`] joints stay finite in `f32`.
pub const MAX_ABS_VALUE: f32 = 1e9;
/// Longest offline generation (`comet generate --duration`), seconds: the soak tests' ten minutes.
pub const MAX_GENERATE_SECS: f32 = 600.0;
/// Largest magnitude of a world coordinate given through the API (goals, keyframe roots), metres.
pub const MAX_WORLD_M: f32 = 1e5;
/// Largest magnitude of one pose feature given through the API (heights and root-relative positions in metres,
/// 6D rotation entries, velocities).
pub const MAX_POSE_VALUE: f32 = 100.0;
/// Most frames one blocking browser call may advance (`Studio.step`): 20 s of motion.
pub const MAX_STEP_FRAMES: u32 = 600;
/// Most repetitions of one timing call (`Studio.rgfCostMs`).
pub const MAX_TIMING_REPS: u32 = 1000;

/// What went over the budget.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BudgetError {
    #[error("input is {bytes} bytes, more than the {MAX_FILE_BYTES}-byte limit")]
    FileBytes { bytes: usize },
    #[error("more than {MAX_JOINTS} joints")]
    Joints,
    #[error("{count} values per frame, more than the limit of {MAX_DOFS_PER_FRAME}")]
    Dofs { count: usize },
    #[error("more than {MAX_FRAMES} frames")]
    Frames,
    #[error("{frames} frames of {joints} joints is more than the {MAX_JOINT_FRAMES} joint-frame limit")]
    JointFrames { frames: usize, joints: usize },
    #[error("frame time {} s is outside {MIN_FRAME_TIME_SECS}–{MAX_FRAME_TIME_SECS} s", short_number(*secs))]
    FrameTime { secs: f32 },
    #[error(
        "the clip lasts {duration_secs} s, which at {CANONICAL_FPS} fps is more than the {MAX_FRAMES}-frame limit"
    )]
    Duration { duration_secs: f32 },
}

/// A number for a message: plain where that is short, in exponent notation for extremes (1e-30, 1e20).
fn short_number(value: f32) -> String {
    if value == 0.0 || !value.is_finite() || (1e-3..1e7).contains(&value.abs()) {
        value.to_string()
    } else {
        format!("{value:e}")
    }
}

/// Checks a file's size before it is read or parsed.
pub fn check_file_bytes(bytes: usize) -> Result<(), BudgetError> {
    if bytes > MAX_FILE_BYTES {
        Err(BudgetError::FileBytes { bytes })
    } else {
        Ok(())
    }
}

/// Checks that a hierarchy may grow to `joints` joints.
pub fn check_joints(joints: usize) -> Result<(), BudgetError> {
    if joints > MAX_JOINTS {
        Err(BudgetError::Joints)
    } else {
        Ok(())
    }
}

/// Checks the animated values of one frame.
pub fn check_dofs(count: usize) -> Result<(), BudgetError> {
    if count > MAX_DOFS_PER_FRAME {
        Err(BudgetError::Dofs { count })
    } else {
        Ok(())
    }
}

/// Checks that a clip of `joints` joints may hold `frames` frames (called as frames are read, before they are
/// stored, and for a declared frame count).
pub fn check_frames(frames: usize, joints: usize) -> Result<(), BudgetError> {
    if frames > MAX_FRAMES {
        Err(BudgetError::Frames)
    } else if frames.saturating_mul(joints) > MAX_JOINT_FRAMES {
        Err(BudgetError::JointFrames { frames, joints })
    } else {
        Ok(())
    }
}

/// Checks a frame time on its own.
pub fn check_frame_time(secs: f32) -> Result<(), BudgetError> {
    if (MIN_FRAME_TIME_SECS..=MAX_FRAME_TIME_SECS).contains(&secs) {
        Ok(())
    } else {
        Err(BudgetError::FrameTime { secs })
    }
}

/// The whole clip: frame time, frames, joint-frames, and the frame count after resampling to
/// [`CANONICAL_FPS`], which bounds every later stage (retargeting, the canonical clip, style fitting).
pub fn check_clip(frames: usize, joints: usize, frame_time_secs: f32) -> Result<(), BudgetError> {
    check_joints(joints)?;
    check_frame_time(frame_time_secs)?;
    check_frames(frames, joints)?;
    let duration_secs = frames.saturating_sub(1) as f64 * f64::from(frame_time_secs);
    if resampled_frame_count(duration_secs, CANONICAL_FPS) > MAX_FRAMES {
        return Err(BudgetError::Duration { duration_secs: duration_secs as f32 });
    }
    Ok(())
}

/// Frames of a clip lasting `duration_secs` sampled at `fps` (both ends included), saturating; the arithmetic is
/// in `f64` so a long clip does not lose frames to rounding.
pub fn resampled_frame_count(duration_secs: f64, fps: f32) -> usize {
    let frames = (duration_secs * f64::from(fps)).floor() + 1.0;
    if frames.is_finite() && frames >= 1.0 {
        // `as` saturates for values past usize::MAX.
        frames as usize
    } else {
        1
    }
}

/// `value.clamp(lo, hi)` that never panics: degenerate bounds (`lo > hi`, NaN) collapse to `lo` when it is
/// finite, and a NaN value becomes `lo`. User data (bone lengths, distances) reaches clamps whose bounds it sets.
// `!(lo <= hi)` on purpose: it is true for NaN bounds too.
#[allow(clippy::neg_cmp_op_on_partial_ord)]
pub fn clamp_or_lo(value: f32, lo: f32, hi: f32) -> f32 {
    if !(lo <= hi) {
        return if lo.is_finite() { lo } else { 0.0 };
    }
    if value.is_nan() {
        return lo;
    }
    value.clamp(lo, hi)
}

/// Text from a file made safe to print in a message: control characters (ANSI escapes, carriage returns, NUL)
/// become `\u{..}` escapes, and the result is cut after `max_chars` characters with `...`.
pub fn printable(text: &str, max_chars: usize) -> String {
    let mut out = String::with_capacity(text.len().min(4 * max_chars));
    for (i, c) in text.chars().enumerate() {
        if i == max_chars {
            out.push_str("...");
            break;
        }
        if c.is_control() || c == '\u{7f}' || matches!(c, '\u{200b}'..='\u{200f}' | '\u{202a}'..='\u{202e}') {
            let _ = write!(out, "\\u{{{:x}}}", c as u32);
        } else {
            out.push(c);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_canonical_rate_is_the_dataset_rate() {
        assert_eq!(CANONICAL_FPS, crate::prep::FPS);
    }

    #[test]
    fn clips_are_checked_against_every_limit() {
        assert_eq!(check_clip(273, 30, 1.0 / 120.0), Ok(()));
        assert_eq!(check_clip(3, 30, 1e5), Err(BudgetError::FrameTime { secs: 1e5 }));
        assert_eq!(check_clip(273, 30, 1e-30), Err(BudgetError::FrameTime { secs: 1e-30 }));
        assert!(check_clip(3, 30, f32::NAN).unwrap_err().to_string().contains("NaN"));
        assert_eq!(check_clip(MAX_FRAMES + 1, 1, 0.01), Err(BudgetError::Frames));
        assert_eq!(check_clip(10_000, 1000, 0.01), Err(BudgetError::JointFrames { frames: 10_000, joints: 1000 }));
        assert_eq!(check_clip(1, MAX_JOINTS + 1, 0.01), Err(BudgetError::Joints));
        // 100 000 frames a second apart resample to 3 million frames at 30 fps.
        assert!(matches!(check_clip(100_000, 1, 1.0), Err(BudgetError::Duration { .. })));
        assert_eq!(resampled_frame_count(f64::INFINITY, 30.0), 1);
        assert_eq!(resampled_frame_count(1e30, 30.0), usize::MAX);
    }

    #[test]
    fn degenerate_clamps_do_not_panic() {
        assert_eq!(clamp_or_lo(5.0, 1.0, 2.0), 2.0);
        assert_eq!(clamp_or_lo(5.0, 3.0, 2.0), 3.0);
        assert_eq!(clamp_or_lo(5.0, f32::NAN, 2.0), 0.0);
        assert_eq!(clamp_or_lo(f32::NAN, 1.0, 2.0), 1.0);
        assert_eq!(clamp_or_lo(1.5, 1.0, f32::INFINITY), 1.5);
    }

    #[test]
    fn control_bytes_are_escaped() {
        assert_eq!(printable("a\u{1b}[31mred\r\n", 40), "a\\u{1b}[31mred\\u{d}\\u{a}");
        assert_eq!(printable("abcdef", 3), "abc...");
        assert_eq!(printable("Hüfte", 40), "Hüfte");
    }
}
