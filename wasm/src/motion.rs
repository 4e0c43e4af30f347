//! Motion: a joint hierarchy with rest offsets and per-frame local transforms, in metres and radians, Z-up.
//!
//! Every importer (BVH, ASF/AMC) produces a [`Motion`] and every exporter consumes one. Units and axes are
//! converted once, at parse time: inside the crate a motion is always right-handed, Z-up, in metres, with
//! rotations as unit quaternions (`parent_from_joint`).
// User data reaches this module: a panic here is a bug (TESTING.md, "No panics on user data").
#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used, clippy::panic))]

use glam::{Quat, Vec3};

use crate::limits;

/// One joint of a hierarchy. Joints are stored parents-first, so a single forward pass does kinematics.
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    pub name: String,
    /// Index of the parent joint, `None` for the root. Always smaller than this joint's own index.
    pub parent: Option<usize>,
    /// Rest translation of this joint in its parent's frame, metres.
    pub offset_in_parent_m: Vec3,
}

/// A motion clip: a hierarchy and `frame_count` frames of local transforms.
///
/// `local_rotations[frame * joint_count + joint]` is `parent_from_joint` for that frame;
/// `local_translations` likewise holds the joint's translation in its parent's frame (the rest offset for joints
/// without animated position channels; the world position for the root).
#[derive(Clone, Debug, PartialEq)]
pub struct Motion {
    pub joints: Vec<Joint>,
    pub frame_time_secs: f32,
    pub frame_count: usize,
    pub local_rotations: Vec<Quat>,
    pub local_translations: Vec<Vec3>,
}

impl Motion {
    pub fn joint_count(&self) -> usize {
        self.joints.len()
    }

    pub fn fps(&self) -> f32 {
        1.0 / self.frame_time_secs
    }

    pub fn duration_secs(&self) -> f32 {
        self.frame_count as f32 * self.frame_time_secs
    }

    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    pub fn frame_rotations(&self, frame: usize) -> &[Quat] {
        let n = self.joint_count();
        &self.local_rotations[frame * n..(frame + 1) * n]
    }

    pub fn frame_translations(&self, frame: usize) -> &[Vec3] {
        let n = self.joint_count();
        &self.local_translations[frame * n..(frame + 1) * n]
    }

    /// World-space joint positions and rotations of one frame (forward kinematics). Outputs first, sized
    /// `joint_count`; nothing is allocated.
    pub fn world_pose(&self, frame: usize, positions_in_world: &mut [Vec3], rotations_in_world: &mut [Quat]) {
        forward_kinematics(
            &self.joints,
            self.frame_rotations(frame),
            self.frame_translations(frame),
            positions_in_world,
            rotations_in_world,
        );
    }

    /// World-space joint positions of every frame, `frame_count * joint_count` entries.
    pub fn world_positions(&self) -> Vec<Vec3> {
        let n = self.joint_count();
        let mut out = vec![Vec3::ZERO; self.frame_count * n];
        let mut rotations = vec![Quat::IDENTITY; n];
        for frame in 0..self.frame_count {
            self.world_pose(frame, &mut out[frame * n..(frame + 1) * n], &mut rotations);
        }
        out
    }

    /// Resamples to `fps` by interpolating between neighbouring frames: translations linearly, rotations by slerp.
    ///
    /// At most [`limits::MAX_FRAMES`] frames come out: importers check a clip against that budget
    /// ([`limits::check_clip`]) before it gets here, so only a motion built in code could be cut. A
    /// non-positive or non-finite `fps`, or frame time, leaves the frames as they are.
    pub fn resampled(&self, fps: f32) -> Motion {
        let usable = fps.is_finite() && fps > 0.0 && self.frame_time_secs.is_finite() && self.frame_time_secs > 0.0;
        if !usable {
            return self.clone();
        }
        if self.frame_count == 0 || (self.fps() - fps).abs() < 1e-3 {
            // Already at that rate up to the file's rounding (BVH writes 1/30 s as 0.0333333): keep the frames,
            // state the rate exactly.
            return Motion { frame_time_secs: 1.0 / fps, ..self.clone() };
        }
        let duration_secs = (self.frame_count - 1) as f64 * f64::from(self.frame_time_secs);
        let new_count = limits::resampled_frame_count(duration_secs, fps).min(limits::MAX_FRAMES);
        let source_frames: Vec<f32> = (0..new_count).map(|i| (i as f32 / fps) / self.frame_time_secs).collect();
        self.sampled_at(&source_frames, fps)
    }

    /// One frame at `fps` for each of `source_frames`, fractional frame indices into this clip (clamped into it;
    /// a non-finite one reads frame 0): translations linearly, rotations by slerp. A time warp: a repeated index
    /// holds a frame, indices closer than one apart play the motion slower. At most [`limits::MAX_FRAMES`] come out.
    pub fn sampled_at(&self, source_frames: &[f32], fps: f32) -> Motion {
        let n = self.joint_count();
        let count = if self.frame_count == 0 { 0 } else { source_frames.len().min(limits::MAX_FRAMES) };
        let mut local_rotations = Vec::with_capacity(count * n);
        let mut local_translations = Vec::with_capacity(count * n);
        let last = self.frame_count.saturating_sub(1);
        for &source_frame in &source_frames[..count] {
            let source_frame = limits::clamp_or_lo(source_frame, 0.0, last as f32);
            let a = (source_frame.floor() as usize).min(last);
            let b = (a + 1).min(last);
            let t = limits::clamp_or_lo(source_frame - a as f32, 0.0, 1.0);
            for j in 0..n {
                let (qa, qb) = (self.local_rotations[a * n + j], self.local_rotations[b * n + j]);
                local_rotations.push(qa.slerp(qb, t).normalize());
                let (pa, pb) = (self.local_translations[a * n + j], self.local_translations[b * n + j]);
                local_translations.push(pa.lerp(pb, t));
            }
        }
        Motion {
            joints: self.joints.clone(),
            frame_time_secs: 1.0 / fps,
            frame_count: count,
            local_rotations,
            local_translations,
        }
    }

    /// Frames `[start, end)` as a new motion.
    pub fn slice(&self, start: usize, end: usize) -> Motion {
        let n = self.joint_count();
        let end = end.min(self.frame_count);
        let start = start.min(end);
        Motion {
            joints: self.joints.clone(),
            frame_time_secs: self.frame_time_secs,
            frame_count: end - start,
            local_rotations: self.local_rotations[start * n..end * n].to_vec(),
            local_translations: self.local_translations[start * n..end * n].to_vec(),
        }
    }
}

const BYTES_MAGIC: &[u8; 4] = b"CMOT";

#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum MotionBytesError {
    #[error("not a motion binary: {0}")]
    Invalid(&'static str),
    #[error("{0}")]
    Budget(#[from] limits::BudgetError),
}

impl Motion {
    /// A compact binary of this motion, to hand a clip between threads without parsing it again
    /// (little-endian): `b"CMOT"`, `u32` joints J, `u32` frames F, `f32` frame time, per joint its name length
    /// (`u32`), UTF-8 name, parent + 1 (`u32`, 0 = root) and offset (`f32` × 3); then F × J rotations (`f32` × 4)
    /// and F × J translations (`f32` × 3).
    pub fn to_bytes(&self) -> Vec<u8> {
        let n = self.joint_count();
        let mut out = Vec::with_capacity(16 + n * 32 + self.frame_count * n * 28);
        out.extend_from_slice(BYTES_MAGIC);
        out.extend_from_slice(&(n as u32).to_le_bytes());
        out.extend_from_slice(&(self.frame_count as u32).to_le_bytes());
        out.extend_from_slice(&self.frame_time_secs.to_le_bytes());
        for j in &self.joints {
            out.extend_from_slice(&(j.name.len() as u32).to_le_bytes());
            out.extend_from_slice(j.name.as_bytes());
            out.extend_from_slice(&j.parent.map_or(0u32, |p| p as u32 + 1).to_le_bytes());
            for v in j.offset_in_parent_m.to_array() {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
        for q in &self.local_rotations {
            for v in q.to_array() {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
        for t in &self.local_translations {
            for v in t.to_array() {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
        out
    }

    /// Reads [`Motion::to_bytes`]; every count is checked against the input budget and the body's length.
    pub fn from_bytes(bytes: &[u8]) -> Result<Motion, MotionBytesError> {
        let bad = MotionBytesError::Invalid;
        let mut at = 0usize;
        let mut take = |len: usize| -> Result<&[u8], MotionBytesError> {
            let slice = bytes.get(at..at.checked_add(len).ok_or(bad("length overflow"))?).ok_or(bad("truncated"))?;
            at += len;
            Ok(slice)
        };
        if take(4)? != BYTES_MAGIC {
            return Err(bad("bad magic (expected CMOT)"));
        }
        let word = |b: &[u8]| u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        let float = |b: &[u8]| f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        let n = word(take(4)?) as usize;
        let frames = word(take(4)?) as usize;
        let frame_time_secs = float(take(4)?);
        limits::check_clip(frames, n, frame_time_secs)?;
        let mut joints = Vec::with_capacity(n);
        for j in 0..n {
            let len = word(take(4)?) as usize;
            let name = std::str::from_utf8(take(len)?).map_err(|_| bad("joint name is not UTF-8"))?.to_string();
            let parent = match word(take(4)?) as usize {
                0 => None,
                p if p - 1 < j => Some(p - 1),
                _ => return Err(bad("a parent comes after its child")),
            };
            let o = take(12)?;
            let offset = Vec3::new(float(&o[0..4]), float(&o[4..8]), float(&o[8..12]));
            joints.push(Joint { name, parent, offset_in_parent_m: offset });
        }
        let count = frames.checked_mul(n).ok_or(bad("sizes overflow"))?;
        let rotations = take(count.checked_mul(16).ok_or(bad("sizes overflow"))?)?;
        let local_rotations: Vec<Quat> = rotations
            .chunks_exact(16)
            .map(|c| Quat::from_xyzw(float(&c[0..4]), float(&c[4..8]), float(&c[8..12]), float(&c[12..16])))
            .collect();
        let translations = take(count.checked_mul(12).ok_or(bad("sizes overflow"))?)?;
        let local_translations: Vec<Vec3> = translations
            .chunks_exact(12)
            .map(|c| Vec3::new(float(&c[0..4]), float(&c[4..8]), float(&c[8..12])))
            .collect();
        if at != bytes.len() {
            return Err(bad("trailing bytes"));
        }
        if !local_rotations.iter().all(|q| q.is_finite()) || !local_translations.iter().all(|t| t.is_finite()) {
            return Err(bad("non-finite transform"));
        }
        Ok(Motion { joints, frame_time_secs, frame_count: frames, local_rotations, local_translations })
    }
}

/// Forward kinematics over a parents-first hierarchy. Outputs first; all slices have `joints.len()` entries.
pub fn forward_kinematics(
    joints: &[Joint],
    local_rotations: &[Quat],
    local_translations: &[Vec3],
    positions_in_world: &mut [Vec3],
    rotations_in_world: &mut [Quat],
) {
    for (j, joint) in joints.iter().enumerate() {
        match joint.parent {
            None => {
                positions_in_world[j] = local_translations[j];
                rotations_in_world[j] = local_rotations[j];
            }
            Some(p) => {
                debug_assert!(p < j, "joints must be stored parents-first");
                let world_from_parent = rotations_in_world[p];
                positions_in_world[j] = positions_in_world[p] + world_from_parent * local_translations[j];
                rotations_in_world[j] = world_from_parent * local_rotations[j];
            }
        }
    }
}

/// Rotation that takes a Y-up right-handed frame to the Z-up one used everywhere in the crate
/// (+90° about X: Y-up's +Y becomes +Z, its +Z becomes −Y).
pub fn zup_from_yup() -> Quat {
    Quat::from_rotation_x(std::f32::consts::FRAC_PI_2)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chain() -> Motion {
        let joints = vec![
            Joint { name: "root".into(), parent: None, offset_in_parent_m: Vec3::ZERO },
            Joint { name: "a".into(), parent: Some(0), offset_in_parent_m: Vec3::X },
            Joint { name: "b".into(), parent: Some(1), offset_in_parent_m: Vec3::X },
        ];
        let q = Quat::from_rotation_z(std::f32::consts::FRAC_PI_2);
        Motion {
            joints,
            frame_time_secs: 1.0 / 30.0,
            frame_count: 2,
            local_rotations: vec![Quat::IDENTITY, Quat::IDENTITY, Quat::IDENTITY, q, Quat::IDENTITY, Quat::IDENTITY],
            local_translations: vec![Vec3::ZERO, Vec3::X, Vec3::X, Vec3::Z, Vec3::X, Vec3::X],
        }
    }

    #[test]
    fn forward_kinematics_composes_parent_rotations() {
        let m = chain();
        let p = m.world_positions();
        assert!((p[2] - Vec3::new(2.0, 0.0, 0.0)).length() < 1e-6);
        // Frame 1: the root turns 90° about Z, so the chain points along +Y, lifted by 1 m.
        assert!((p[5] - Vec3::new(0.0, 2.0, 1.0)).length() < 1e-5);
    }

    #[test]
    fn the_binary_round_trips_and_rejects_truncation() {
        let m = chain();
        let bytes = m.to_bytes();
        assert_eq!(Motion::from_bytes(&bytes).unwrap(), m);
        assert!(Motion::from_bytes(&bytes[..bytes.len() - 1]).is_err());
        assert!(Motion::from_bytes(&[bytes.clone(), vec![0]].concat()).is_err());
        assert!(Motion::from_bytes(b"CMOT").is_err());
        let mut bad = bytes.clone();
        bad[0] = b'X';
        assert!(Motion::from_bytes(&bad).is_err());
        // A frame count beyond the input budget is refused before anything is allocated.
        let mut huge = bytes;
        huge[8..12].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(matches!(Motion::from_bytes(&huge), Err(MotionBytesError::Budget(_))));
    }

    #[test]
    fn resampling_keeps_duration_and_endpoints() {
        let m = chain();
        let r = m.resampled(120.0);
        assert_eq!(r.frame_count, 5);
        let p = r.world_positions();
        assert!((p[4 * 3 + 2] - Vec3::new(0.0, 2.0, 1.0)).length() < 1e-5);
    }

    #[test]
    fn a_time_warp_holds_repeats_and_clamps_its_frames() {
        let m = chain();
        let w = m.sampled_at(&[0.0, 0.0, 0.5, 1.0, 7.0, f32::NAN], 30.0);
        assert_eq!(w.frame_count, 6);
        let p = w.world_positions();
        // Held frames are the same pose; half way the root is half way up; past the end (or NaN) clamps.
        assert_eq!(&p[0..3], &p[3..6]);
        assert!((p[2 * 3].z - 0.5).abs() < 1e-5);
        assert_eq!(&p[3 * 3..4 * 3], &p[4 * 3..5 * 3]);
        assert_eq!(&p[5 * 3..6 * 3], &p[0..3]);
        assert_eq!(
            Motion { frame_count: 0, local_rotations: vec![], local_translations: vec![], ..m }
                .sampled_at(&[0.0], 30.0)
                .frame_count,
            0
        );
    }

    #[test]
    fn zup_from_yup_maps_up_to_up() {
        let q = zup_from_yup();
        assert!((q * Vec3::Y - Vec3::Z).length() < 1e-6);
        assert!((q * Vec3::Z + Vec3::Y).length() < 1e-6);
    }
}
