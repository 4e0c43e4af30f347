//! Pose and delta features: the per-frame state p, the delta δ and the update p(i+1) = p(i) + δ (COMET's
//! autoregression, supplementary B.1; layout in `models/FORMAT.md`, which the trainer implements identically).
//!
//! The state holds what the network reads (`pose`, 265 floats in the heading frame) together with where the
//! character is in the world (`root`: pelvis XY and heading yaw) and the world joint positions of this frame and
//! the previous one (for velocities). Only rotations, pelvis height and root motion are integrated; positions
//! and velocities are recomputed by forward kinematics after every step, so they can never drift away from the
//! rotations.

use glam::{Mat3, Quat, Vec2, Vec3};

use crate::motion::Motion;
use crate::skeleton::{self, JOINT_COUNT};

/// Width of one 6D rotation (the first two columns of the rotation matrix, Zhou et al. 2019).
pub const ROT6D: usize = 6;

/// Pose feature layout (offsets into the 265-float pose vector).
pub const POSE_HEIGHT: usize = 0;
pub const POSE_ROT6D: usize = 1;
pub const POSE_POSITIONS: usize = POSE_ROT6D + JOINT_COUNT * ROT6D; // 133
pub const POSE_VELOCITIES: usize = POSE_POSITIONS + JOINT_COUNT * 3; // 199
pub const POSE_DIM: usize = POSE_VELOCITIES + JOINT_COUNT * 3; // 265

/// Delta feature layout (offsets into the 136-float delta vector).
pub const DELTA_ROOT_XY: usize = 0;
pub const DELTA_YAW: usize = 2;
pub const DELTA_HEIGHT: usize = 3;
pub const DELTA_ROT6D: usize = 4;
pub const DELTA_DIM: usize = DELTA_ROT6D + JOINT_COUNT * ROT6D; // 136

/// The RGF feature vector f ⊂ p (Algorithm 1, line 7): pelvis height and the 22 joints' 6D rotations, which
/// are exactly pose[0..133].
pub const RGF_DIM: usize = POSE_POSITIONS;

/// Where the character stands: pelvis XY in the world (metres) and heading yaw (radians, 0 = facing +X).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Root {
    pub pelvis_xy_in_world: Vec2,
    pub yaw: f32,
}

/// The full autoregressive state of one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct PoseState {
    pub pose: [f32; POSE_DIM],
    pub root: Root,
    pub positions_in_world: [Vec3; JOINT_COUNT],
    pub rotations_in_world: [Quat; JOINT_COUNT],
}

/// Yaw (radians about +Z) of a pelvis rotation: the heading of its forward axis (+X) projected on the floor.
/// A pelvis whose forward axis points straight up or down (lying on the back) falls back to its up axis.
pub fn heading_yaw(world_from_pelvis: Quat) -> f32 {
    let forward = world_from_pelvis * Vec3::X;
    let f = Vec2::new(forward.x, forward.y);
    if f.length_squared() > 1e-8 {
        return f.y.atan2(f.x);
    }
    let up = world_from_pelvis * Vec3::Z;
    let sign = if forward.z > 0.0 { -1.0 } else { 1.0 };
    (sign * up.y).atan2(sign * up.x)
}

/// Wraps an angle to [−π, π).
pub fn wrap_angle(radians: f32) -> f32 {
    use std::f32::consts::{PI, TAU};
    let r = (radians + PI).rem_euclid(TAU) - PI;
    if r.is_finite() {
        r
    } else {
        0.0
    }
}

/// 6D of a rotation: first column then second column of its matrix.
pub fn rot6d_from_quat(q: Quat, out: &mut [f32]) {
    let m = Mat3::from_quat(q);
    out[..3].copy_from_slice(&m.x_axis.to_array());
    out[3..6].copy_from_slice(&m.y_axis.to_array());
}

/// Rotation from a (possibly unnormalised) 6D vector by Gram–Schmidt, writing the orthonormalised 6D back, so
/// the state always holds a valid rotation. Degenerate input (zero or parallel columns) becomes the identity.
pub fn quat_from_rot6d_in_place(r6: &mut [f32]) -> Quat {
    let c1 = Vec3::new(r6[0], r6[1], r6[2]);
    let c2 = Vec3::new(r6[3], r6[4], r6[5]);
    let a = c1.normalize_or_zero();
    let b = (c2 - a * a.dot(c2)).normalize_or_zero();
    if a == Vec3::ZERO || b == Vec3::ZERO || !a.is_finite() || !b.is_finite() {
        r6[..6].copy_from_slice(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
        return Quat::IDENTITY;
    }
    let c = a.cross(b);
    r6[..3].copy_from_slice(&a.to_array());
    r6[3..6].copy_from_slice(&b.to_array());
    Quat::from_mat3(&Mat3::from_cols(a, b, c)).normalize()
}

fn heading_from_world(yaw: f32) -> Quat {
    Quat::from_rotation_z(-yaw)
}

impl PoseState {
    /// Builds the state of a frame from local rotations (joint 0 = pelvis rotation in the world) and the pelvis
    /// world position. `previous_positions_in_world` gives velocities; `None` means standing still.
    pub fn from_local(
        local_rotations: &[Quat; JOINT_COUNT],
        pelvis_in_world: Vec3,
        previous_positions_in_world: Option<&[Vec3; JOINT_COUNT]>,
        fps: f32,
    ) -> PoseState {
        let yaw = heading_yaw(local_rotations[0]);
        let tilt = heading_from_world(yaw) * local_rotations[0];
        let mut state = PoseState {
            pose: [0.0; POSE_DIM],
            root: Root { pelvis_xy_in_world: Vec2::new(pelvis_in_world.x, pelvis_in_world.y), yaw },
            positions_in_world: [Vec3::ZERO; JOINT_COUNT],
            rotations_in_world: [Quat::IDENTITY; JOINT_COUNT],
        };
        state.pose[POSE_HEIGHT] = pelvis_in_world.z;
        for j in 0..JOINT_COUNT {
            let q = if j == 0 { tilt } else { local_rotations[j] };
            rot6d_from_quat(q, &mut state.pose[POSE_ROT6D + j * ROT6D..POSE_ROT6D + (j + 1) * ROT6D]);
        }
        let offsets = skeleton::rest_offsets_m();
        skeleton::forward_kinematics(
            &mut state.positions_in_world,
            &mut state.rotations_in_world,
            pelvis_in_world,
            local_rotations,
            &offsets,
        );
        let previous = previous_positions_in_world.copied().unwrap_or(state.positions_in_world);
        state.write_positions_and_velocities(&previous, fps);
        state
    }

    /// Rebuilds a state from stored features and root (a dataset row, a saved keyframe): rotations are decoded
    /// and positions recomputed by forward kinematics; the stored velocities are kept.
    pub fn from_pose_and_root(pose: &[f32; POSE_DIM], root: Root) -> PoseState {
        let mut state = PoseState {
            pose: *pose,
            root,
            positions_in_world: [Vec3::ZERO; JOINT_COUNT],
            rotations_in_world: [Quat::IDENTITY; JOINT_COUNT],
        };
        let mut local = [Quat::IDENTITY; JOINT_COUNT];
        state.local_rotations(&mut local);
        let pelvis = state.pelvis_in_world();
        skeleton::forward_kinematics(
            &mut state.positions_in_world,
            &mut state.rotations_in_world,
            pelvis,
            &local,
            &skeleton::rest_offsets_m(),
        );
        state
    }

    /// Local rotations of this state (joint 0 = pelvis rotation in the world).
    pub fn local_rotations(&self, out: &mut [Quat; JOINT_COUNT]) {
        let mut r6 = [0.0f32; ROT6D];
        for (j, q) in out.iter_mut().enumerate() {
            r6.copy_from_slice(&self.pose[POSE_ROT6D + j * ROT6D..POSE_ROT6D + (j + 1) * ROT6D]);
            *q = quat_from_rot6d_in_place(&mut r6);
        }
        out[0] = Quat::from_rotation_z(self.root.yaw) * out[0];
    }

    pub fn pelvis_in_world(&self) -> Vec3 {
        Vec3::new(self.root.pelvis_xy_in_world.x, self.root.pelvis_xy_in_world.y, self.pose[POSE_HEIGHT])
    }

    fn write_positions_and_velocities(&mut self, previous_positions_in_world: &[Vec3; JOINT_COUNT], fps: f32) {
        let heading_from_world = heading_from_world(self.root.yaw);
        let origin = Vec3::new(self.root.pelvis_xy_in_world.x, self.root.pelvis_xy_in_world.y, 0.0);
        for j in 0..JOINT_COUNT {
            let p = heading_from_world * (self.positions_in_world[j] - origin);
            let v = heading_from_world * ((self.positions_in_world[j] - previous_positions_in_world[j]) * fps);
            self.pose[POSE_POSITIONS + j * 3..POSE_POSITIONS + j * 3 + 3].copy_from_slice(&p.to_array());
            self.pose[POSE_VELOCITIES + j * 3..POSE_VELOCITIES + j * 3 + 3].copy_from_slice(&v.to_array());
        }
    }

    /// The pose update p(i+1) = p(i) + δ, in place (`models/FORMAT.md`, "Update"). Nothing is allocated.
    /// Non-finite entries of δ count as zero: one bad network output must not poison the state.
    pub fn apply_delta(&mut self, delta: &[f32; DELTA_DIM], fps: f32) {
        let mut delta = *delta;
        for d in delta.iter_mut() {
            if !d.is_finite() {
                *d = 0.0;
            }
        }
        let previous_positions = self.positions_in_world;
        // Root motion is expressed in the heading frame of the frame it leaves.
        let step = Vec2::new(delta[DELTA_ROOT_XY], delta[DELTA_ROOT_XY + 1]);
        let (s, c) = self.root.yaw.sin_cos();
        let step_in_world = Vec2::new(c * step.x - s * step.y, s * step.x + c * step.y);
        let pelvis_xy = self.root.pelvis_xy_in_world + step_in_world;
        let yaw = wrap_angle(self.root.yaw + delta[DELTA_YAW]);
        self.pose[POSE_HEIGHT] += delta[DELTA_HEIGHT];
        for i in 0..JOINT_COUNT * ROT6D {
            self.pose[POSE_ROT6D + i] += delta[DELTA_ROT6D + i];
        }
        self.finish_update(Root { pelvis_xy_in_world: pelvis_xy, yaw }, &previous_positions, fps);
    }

    /// Steps 3–5 of the update on the pose's height and 6D rotations: re-orthonormalise, re-split the pelvis so
    /// the tilt keeps zero yaw (as in the training data), forward kinematics, positions and velocities.
    fn finish_update(&mut self, root: Root, previous_positions_in_world: &[Vec3; JOINT_COUNT], fps: f32) {
        let mut local_rotations = [Quat::IDENTITY; JOINT_COUNT];
        for (j, q) in local_rotations.iter_mut().enumerate() {
            *q = quat_from_rot6d_in_place(&mut self.pose[POSE_ROT6D + j * ROT6D..POSE_ROT6D + (j + 1) * ROT6D]);
        }
        let world_from_pelvis = Quat::from_rotation_z(root.yaw) * local_rotations[0];
        let yaw = heading_yaw(world_from_pelvis);
        rot6d_from_quat(heading_from_world(yaw) * world_from_pelvis, &mut self.pose[POSE_ROT6D..POSE_ROT6D + ROT6D]);
        local_rotations[0] = world_from_pelvis;
        self.root = Root { pelvis_xy_in_world: root.pelvis_xy_in_world, yaw };
        let pelvis = Vec3::new(root.pelvis_xy_in_world.x, root.pelvis_xy_in_world.y, self.pose[POSE_HEIGHT]);
        skeleton::forward_kinematics(
            &mut self.positions_in_world,
            &mut self.rotations_in_world,
            pelvis,
            &local_rotations,
            &skeleton::rest_offsets_m(),
        );
        self.write_positions_and_velocities(previous_positions_in_world, fps);
    }

    /// World positions of the previous frame, recovered from this frame's velocities (exact inverse of
    /// `write_positions_and_velocities`).
    pub fn previous_positions_in_world(&self, fps: f32) -> [Vec3; JOINT_COUNT] {
        let world_from_heading = Quat::from_rotation_z(self.root.yaw);
        let mut out = self.positions_in_world;
        for (j, p) in out.iter_mut().enumerate() {
            let v = Vec3::from_slice(&self.pose[POSE_VELOCITIES + j * 3..POSE_VELOCITIES + j * 3 + 3]);
            *p -= world_from_heading * v / fps;
        }
        out
    }

    /// Replaces the RGF features f = p[0..133] (pelvis height and 6D rotations) and re-runs the update's steps
    /// 3–5 (re-orthonormalise, re-split the pelvis yaw, forward kinematics, positions and velocities), as
    /// Algorithm 1's line 10 "update pose with corrected features".
    pub fn set_rgf_features(&mut self, features: &[f32; RGF_DIM], fps: f32) {
        let previous = self.previous_positions_in_world(fps);
        self.pose[..RGF_DIM].copy_from_slice(features);
        self.finish_update(self.root, &previous, fps);
    }

    /// Moves the pelvis (and the whole body with it) by `by` on the floor, keeping the rotations; velocities
    /// stay relative to the previous frame. A translation: the heading-frame positions do not change, so no
    /// forward kinematics is re-run.
    pub fn shift_root_xy(&mut self, by: Vec2, fps: f32) {
        let shift = by.extend(0.0);
        self.root.pelvis_xy_in_world += by;
        for p in self.positions_in_world.iter_mut() {
            *p += shift;
        }
        let dv = heading_from_world(self.root.yaw) * (shift * fps);
        for j in 0..JOINT_COUNT {
            let v = &mut self.pose[POSE_VELOCITIES + j * 3..POSE_VELOCITIES + j * 3 + 3];
            for (x, d) in v.iter_mut().zip(dv.to_array()) {
                *x += d;
            }
        }
    }

    /// The delta that takes `self` to `next` (ground truth for training; `apply_delta` inverts it up to the
    /// 6D re-orthonormalisation, which is exact for valid rotations).
    pub fn delta_to(&self, next: &PoseState, out: &mut [f32; DELTA_DIM]) {
        let step = next.root.pelvis_xy_in_world - self.root.pelvis_xy_in_world;
        let (s, c) = self.root.yaw.sin_cos();
        out[DELTA_ROOT_XY] = c * step.x + s * step.y;
        out[DELTA_ROOT_XY + 1] = -s * step.x + c * step.y;
        out[DELTA_YAW] = wrap_angle(next.root.yaw - self.root.yaw);
        out[DELTA_HEIGHT] = next.pose[POSE_HEIGHT] - self.pose[POSE_HEIGHT];
        for i in 0..JOINT_COUNT * ROT6D {
            out[DELTA_ROT6D + i] = next.pose[POSE_ROT6D + i] - self.pose[POSE_ROT6D + i];
        }
    }
}

/// States of every frame of a canonical-rig motion (on the canonical proportions). Frame 0 gets zero velocity,
/// so dataset builders start their windows at frame 1.
pub fn states_from_motion(motion: &Motion) -> Vec<PoseState> {
    debug_assert_eq!(motion.joint_count(), JOINT_COUNT);
    let fps = motion.fps();
    let mut states: Vec<PoseState> = Vec::with_capacity(motion.frame_count);
    let mut local = [Quat::IDENTITY; JOINT_COUNT];
    for frame in 0..motion.frame_count {
        local.copy_from_slice(motion.frame_rotations(frame));
        let pelvis = motion.frame_translations(frame)[0];
        let previous = states.last().map(|s| s.positions_in_world);
        states.push(PoseState::from_local(&local, pelvis, previous.as_ref(), fps));
    }
    states
}

/// Per-channel standardisation statistics (supplementary A.3). Channels with a spread below `MIN_STD` (e.g.
/// the pelvis XY in its own heading frame, always zero) are left unscaled: std is stored as 1.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Standardisation {
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
}

pub const MIN_STD: f32 = 1e-4;

impl Standardisation {
    /// Statistics over rows of width `dim` (f64 accumulation).
    pub fn from_rows(rows: &[f32], dim: usize) -> Standardisation {
        let n = rows.len() / dim.max(1);
        let mut sum = vec![0.0f64; dim];
        let mut sum_sq = vec![0.0f64; dim];
        for row in rows.chunks_exact(dim) {
            for ((s, q), &x) in sum.iter_mut().zip(sum_sq.iter_mut()).zip(row) {
                *s += x as f64;
                *q += (x as f64) * (x as f64);
            }
        }
        let n_f = (n.max(1)) as f64;
        let mean: Vec<f32> = sum.iter().map(|s| (s / n_f) as f32).collect();
        let std = sum
            .iter()
            .zip(&sum_sq)
            .map(|(s, q)| {
                let m = s / n_f;
                let var = (q / n_f - m * m).max(0.0);
                let sd = var.sqrt() as f32;
                if sd < MIN_STD {
                    1.0
                } else {
                    sd
                }
            })
            .collect();
        Standardisation { mean, std }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random_quat(seed: u32) -> Quat {
        let f = |k: u32| ((seed.wrapping_mul(2654435761).wrapping_add(k * 40503) % 10007) as f32 / 10007.0) - 0.5;
        Quat::from_euler(glam::EulerRot::ZXY, f(1) * 2.0, f(2) * 1.5, f(3) * 1.5)
    }

    fn random_pose(seed: u32) -> ([Quat; JOINT_COUNT], Vec3) {
        let mut q = [Quat::IDENTITY; JOINT_COUNT];
        for (j, r) in q.iter_mut().enumerate() {
            *r = random_quat(seed * 31 + j as u32);
        }
        (q, Vec3::new(seed as f32 * 0.1, -0.3, 0.9))
    }

    #[test]
    fn rot6d_round_trips() {
        for s in 0..50 {
            let q = random_quat(s);
            let mut r6 = [0.0; 6];
            rot6d_from_quat(q, &mut r6);
            let back = quat_from_rot6d_in_place(&mut r6);
            assert!(back.dot(q).abs() > 1.0 - 1e-6, "seed {s}");
        }
    }

    #[test]
    fn heading_of_a_pure_yaw_is_that_yaw() {
        for a in [-3.0f32, -1.0, 0.0, 0.5, 2.9] {
            assert!((heading_yaw(Quat::from_rotation_z(a)) - a).abs() < 1e-5);
        }
    }

    #[test]
    fn pose_features_round_trip_through_local_rotations() {
        let (local, pelvis) = random_pose(3);
        let state = PoseState::from_local(&local, pelvis, None, 30.0);
        let mut back = [Quat::IDENTITY; JOINT_COUNT];
        state.local_rotations(&mut back);
        for j in 0..JOINT_COUNT {
            assert!(back[j].dot(local[j]).abs() > 1.0 - 1e-5, "joint {j}");
        }
        assert!((state.pelvis_in_world() - pelvis).length() < 1e-6);
        // The pelvis sits at the heading-frame origin in XY.
        assert!(state.pose[POSE_POSITIONS].abs() < 1e-6 && state.pose[POSE_POSITIONS + 1].abs() < 1e-6);
    }

    #[test]
    fn delta_then_update_reproduces_the_next_frame() {
        let fps = 30.0;
        let (l0, p0) = random_pose(5);
        let (l1, p1) = random_pose(6);
        let (l2, p2) = random_pose(7);
        let s0 = PoseState::from_local(&l0, p0, None, fps);
        let s1 = PoseState::from_local(&l1, p1, Some(&s0.positions_in_world), fps);
        let s2 = PoseState::from_local(&l2, p2, Some(&s1.positions_in_world), fps);
        let mut delta = [0.0; DELTA_DIM];
        s1.delta_to(&s2, &mut delta);
        let mut s = s1.clone();
        s.apply_delta(&delta, fps);
        for i in 0..POSE_DIM {
            assert!((s.pose[i] - s2.pose[i]).abs() < 2e-4, "channel {i}: {} vs {}", s.pose[i], s2.pose[i]);
        }
        assert!((s.root.yaw - s2.root.yaw).abs() < 1e-5);
        for j in 0..JOINT_COUNT {
            assert!((s.positions_in_world[j] - s2.positions_in_world[j]).length() < 1e-5);
        }
    }

    #[test]
    fn setting_unchanged_rgf_features_changes_nothing() {
        let fps = 30.0;
        let (l0, p0) = random_pose(11);
        let (l1, p1) = random_pose(12);
        let s0 = PoseState::from_local(&l0, p0, None, fps);
        let s1 = PoseState::from_local(&l1, p1, Some(&s0.positions_in_world), fps);
        let mut s = s1.clone();
        let mut f = [0.0; RGF_DIM];
        f.copy_from_slice(&s1.pose[..RGF_DIM]);
        s.set_rgf_features(&f, fps);
        for i in 0..POSE_DIM {
            assert!((s.pose[i] - s1.pose[i]).abs() < 1e-4, "channel {i}");
        }
        // A raised pelvis moves every joint up and shows as upward velocity.
        f[POSE_HEIGHT] += 0.1;
        s.set_rgf_features(&f, fps);
        assert!((s.positions_in_world[15].z - s1.positions_in_world[15].z - 0.1).abs() < 1e-5);
        let vz = s.pose[POSE_VELOCITIES + 2] - s1.pose[POSE_VELOCITIES + 2];
        assert!((vz - 3.0).abs() < 1e-3, "{vz}");
    }

    #[test]
    fn update_survives_garbage_deltas() {
        let (l0, p0) = random_pose(9);
        let mut s = PoseState::from_local(&l0, p0, None, 30.0);
        let mut delta = [0.0; DELTA_DIM];
        delta[DELTA_ROT6D..DELTA_ROT6D + 6].copy_from_slice(&[-1.0, 0.0, 0.0, 0.0, -1.0, 0.0]);
        delta[DELTA_YAW] = f32::NAN;
        s.apply_delta(&delta, 30.0);
        assert!(s.root.yaw.is_finite());
        assert!(s.pose[POSE_ROT6D..POSE_POSITIONS].iter().all(|x| x.is_finite()));
    }

    #[test]
    fn standardisation_leaves_constant_channels_unscaled() {
        let rows = [1.0, 5.0, 1.0, 7.0, 1.0, 9.0];
        let s = Standardisation::from_rows(&rows, 2);
        assert_eq!(s.mean, vec![1.0, 7.0]);
        assert_eq!(s.std[0], 1.0);
        assert!((s.std[1] - (8.0f32 / 3.0).sqrt()).abs() < 1e-5);
    }
}
