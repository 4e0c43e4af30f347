//! The skinned character: a stylised mannequin generated from the canonical rig, and linear-blend skinning
//! (`vertex_in_world = Σ wᵢ · world_from_jointᵢ · joint_from_bindᵢ · vertex_in_bind`).
//!
//! Every character, ours or a user's, is stored in canonical space: bind positions in the canonical world
//! (Z-up, metres, facing +X) and one `joint_from_bind` per canonical joint. The pose's world transforms at the
//! canonical T-pose are pure translations, so a mesh is "at rest" when `world_from_joint · joint_from_bind`
//! is the identity for every joint.

use glam::{Mat4, Quat, Vec3};

use crate::engine::Pose;
use crate::render::scene::rest_pose;
use crate::skeleton::{CanonicalJoint, JOINT_COUNT};

/// Influences per vertex (glTF's `JOINTS_0`/`WEIGHTS_0`).
pub const INFLUENCES: usize = 4;

/// A triangle mesh skinned to the canonical joints.
#[derive(Clone, Debug, PartialEq)]
pub struct SkinnedMesh {
    pub positions_in_bind: Vec<Vec3>,
    pub normals_in_bind: Vec<Vec3>,
    /// Linear RGB.
    pub colours: Vec<[f32; 3]>,
    /// Canonical joint indices.
    pub joints: Vec<[u8; INFLUENCES]>,
    /// Sum to 1 per vertex.
    pub weights: Vec<[f32; INFLUENCES]>,
    pub indices: Vec<u32>,
    pub joint_from_bind: [Mat4; JOINT_COUNT],
}

impl SkinnedMesh {
    pub fn vertex_count(&self) -> usize {
        self.positions_in_bind.len()
    }

    pub fn triangle_count(&self) -> usize {
        self.indices.len() / 3
    }
}

/// Per-joint skinning matrices for `pose`: `world_from_joint · joint_from_bind`. Output first; no allocation.
pub fn skinning_matrices(
    world_from_bind: &mut [Mat4; JOINT_COUNT],
    pose: &Pose,
    joint_from_bind: &[Mat4; JOINT_COUNT],
) {
    for j in 0..JOINT_COUNT {
        let world_from_joint =
            Mat4::from_rotation_translation(pose.rotations_in_world[j].normalize(), pose.positions_in_world[j]);
        world_from_bind[j] = world_from_joint * joint_from_bind[j];
    }
}

/// One vertex through linear-blend skinning (the CPU twin of `character.wgsl`).
pub fn skin_point(
    world_from_bind: &[Mat4; JOINT_COUNT],
    joints: [u8; INFLUENCES],
    weights: [f32; INFLUENCES],
    point_in_bind: Vec3,
) -> Vec3 {
    let mut out = Vec3::ZERO;
    for (j, w) in joints.iter().zip(weights) {
        if let Some(m) = world_from_bind.get(usize::from(*j)) {
            out += w * m.transform_point3(point_in_bind);
        }
    }
    out
}

/// A limb segment of the mannequin: a tapered capsule from `start` to `end` owned by `joint`, blending into
/// its parent near the start and into its child near the end.
struct Part {
    joint: CanonicalJoint,
    parent_blend: Option<CanonicalJoint>,
    child_blend: Option<CanonicalJoint>,
    start_in_world: Vec3,
    end_in_world: Vec3,
    radius_start_m: f32,
    radius_end_m: f32,
    /// The cross-section is an ellipse `aspect` times wider along this direction.
    wide_axis: Vec3,
    aspect: f32,
    colour: [f32; 3],
}

/// Around each capsule / per hemisphere: 14 × 2·(3+1) rings keeps the whole body near 3.4k triangles.
const SEGMENTS: usize = 14;
const CAP_RINGS: usize = 3;

const SHIRT: [f32; 3] = [0.16, 0.33, 0.62];
const TROUSERS: [f32; 3] = [0.10, 0.11, 0.14];
const SKIN: [f32; 3] = [0.78, 0.60, 0.46];
const SHOES: [f32; 3] = [0.06, 0.06, 0.07];

/// The stylised mannequin fitted to the canonical rest pose (soles on z = 0).
pub fn mannequin() -> SkinnedMesh {
    let rest = rest_pose();
    let mut mesh = SkinnedMesh {
        positions_in_bind: Vec::new(),
        normals_in_bind: Vec::new(),
        colours: Vec::new(),
        joints: Vec::new(),
        weights: Vec::new(),
        indices: Vec::new(),
        joint_from_bind: [Mat4::IDENTITY; JOINT_COUNT],
    };
    for (j, m) in mesh.joint_from_bind.iter_mut().enumerate() {
        *m = Mat4::from_translation(-rest.positions_in_world[j]);
    }
    for part in mannequin_parts(&rest.positions_in_world) {
        push_capsule(&mut mesh, &part);
    }
    mesh
}

fn mannequin_parts(p: &[Vec3; JOINT_COUNT]) -> Vec<Part> {
    use CanonicalJoint as J;
    let at = |j: J| p[j.index()];
    let part = |joint, parent_blend, child_blend, s, e, r0, r1, wide_axis, aspect, colour| Part {
        joint,
        parent_blend,
        child_blend,
        start_in_world: s,
        end_in_world: e,
        radius_start_m: r0,
        radius_end_m: r1,
        wide_axis,
        aspect,
        colour,
    };
    let pelvis_z = at(J::Pelvis).z;
    let head = at(J::Head);
    let mut parts = vec![
        part(
            J::Pelvis,
            None,
            None,
            Vec3::new(-0.005, 0.07, pelvis_z + 0.01),
            Vec3::new(-0.005, -0.07, pelvis_z + 0.01),
            0.1,
            0.1,
            Vec3::Z,
            1.15,
            TROUSERS,
        ),
        part(
            J::Spine1,
            Some(J::Pelvis),
            Some(J::Spine2),
            Vec3::new(0.0, 0.0, pelvis_z + 0.07),
            at(J::Spine2),
            0.095,
            0.105,
            Vec3::Y,
            1.35,
            SHIRT,
        ),
        part(
            J::Spine3,
            Some(J::Spine2),
            None,
            at(J::Spine2),
            at(J::Spine3) + Vec3::new(0.0, 0.0, 0.03),
            0.105,
            0.11,
            Vec3::Y,
            1.45,
            SHIRT,
        ),
        part(
            J::Neck,
            Some(J::Spine3),
            Some(J::Head),
            at(J::Neck) - Vec3::new(0.0, 0.0, 0.02),
            head,
            0.042,
            0.04,
            Vec3::Y,
            1.0,
            SKIN,
        ),
        part(
            J::Head,
            None,
            None,
            head + Vec3::new(0.015, 0.0, 0.065),
            head + Vec3::new(0.02, 0.0, 0.12),
            0.085,
            0.088,
            Vec3::Y,
            0.92,
            SKIN,
        ),
        // A nose, so the facing reads at a glance.
        part(
            J::Head,
            None,
            None,
            head + Vec3::new(0.09, 0.0, 0.095),
            head + Vec3::new(0.112, 0.0, 0.088),
            0.016,
            0.012,
            Vec3::Z,
            1.0,
            SKIN,
        ),
    ];
    for side in [1.0f32, -1.0] {
        let (collar, shoulder, elbow, wrist, hip, knee, ankle, foot) = if side > 0.0 {
            (
                J::LeftCollar,
                J::LeftShoulder,
                J::LeftElbow,
                J::LeftWrist,
                J::LeftHip,
                J::LeftKnee,
                J::LeftAnkle,
                J::LeftFoot,
            )
        } else {
            (
                J::RightCollar,
                J::RightShoulder,
                J::RightElbow,
                J::RightWrist,
                J::RightHip,
                J::RightKnee,
                J::RightAnkle,
                J::RightFoot,
            )
        };
        let lateral = Vec3::new(0.0, side, 0.0);
        let y = at(ankle).y;
        parts.extend([
            part(
                collar,
                Some(J::Spine3),
                Some(shoulder),
                at(collar) - lateral * 0.03,
                at(shoulder),
                0.05,
                0.05,
                Vec3::Z,
                1.0,
                SHIRT,
            ),
            part(shoulder, Some(collar), Some(elbow), at(shoulder), at(elbow), 0.048, 0.038, Vec3::Z, 1.0, SHIRT),
            part(elbow, Some(shoulder), Some(wrist), at(elbow), at(wrist), 0.037, 0.029, Vec3::Z, 1.0, SKIN),
            part(
                wrist,
                Some(elbow),
                None,
                at(wrist) + lateral * 0.015,
                at(wrist) + lateral * 0.08,
                0.025,
                0.022,
                Vec3::X,
                1.5,
                SKIN,
            ),
            part(
                hip,
                Some(J::Pelvis),
                Some(knee),
                at(hip) - Vec3::new(0.0, 0.0, 0.02),
                at(knee),
                0.072,
                0.05,
                Vec3::Y,
                1.0,
                TROUSERS,
            ),
            part(
                knee,
                Some(hip),
                Some(ankle),
                at(knee),
                at(ankle) + Vec3::new(0.0, 0.0, 0.02),
                0.049,
                0.035,
                Vec3::Y,
                1.0,
                TROUSERS,
            ),
            part(
                ankle,
                Some(knee),
                Some(foot),
                Vec3::new(-0.045, y, 0.038),
                Vec3::new(at(foot).x + 0.025, y, 0.03),
                0.038,
                0.03,
                Vec3::Y,
                1.3,
                SHOES,
            ),
        ]);
    }
    parts
}

fn smoothstep(e0: f32, e1: f32, x: f32) -> f32 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Appends one tapered, elliptic capsule. Pole rings are single points, so their bands emit one triangle
/// per segment instead of two.
fn push_capsule(mesh: &mut SkinnedMesh, part: &Part) {
    let axis_vec = part.end_in_world - part.start_in_world;
    let length_m = axis_vec.length();
    let axis = axis_vec.try_normalize().unwrap_or(Vec3::Z);
    let wide = (part.wide_axis - axis * part.wide_axis.dot(axis))
        .try_normalize()
        .unwrap_or_else(|| axis.any_orthonormal_vector());
    let narrow = axis.cross(wide);
    // (axial position, radius, normal's axial and radial components) per ring, start pole to end pole.
    let mut rings = Vec::with_capacity(2 * (CAP_RINGS + 1));
    for k in 0..=CAP_RINGS {
        let phi = -std::f32::consts::FRAC_PI_2 + k as f32 * std::f32::consts::FRAC_PI_2 / CAP_RINGS as f32;
        rings.push((part.radius_start_m * phi.sin(), part.radius_start_m * phi.cos(), phi.sin(), phi.cos()));
    }
    for k in 0..=CAP_RINGS {
        let phi = k as f32 * std::f32::consts::FRAC_PI_2 / CAP_RINGS as f32;
        rings.push((length_m + part.radius_end_m * phi.sin(), part.radius_end_m * phi.cos(), phi.sin(), phi.cos()));
    }
    let base = mesh.positions_in_bind.len() as u32;
    for &(x, r, na, nr) in &rings {
        let t = if length_m > 0.0 { (x / length_m).clamp(0.0, 1.0) } else { 0.5 };
        let w_parent = if part.parent_blend.is_some() { 0.5 * (1.0 - smoothstep(0.0, 0.3, t)) } else { 0.0 };
        let w_child = if part.child_blend.is_some() { 0.5 * smoothstep(0.7, 1.0, t) } else { 0.0 };
        let own = part.joint as u8;
        let weights = [1.0 - w_parent - w_child, w_parent, w_child, 0.0];
        let blended = [own, part.parent_blend.map_or(own, |j| j as u8), part.child_blend.map_or(own, |j| j as u8), own];
        // An influence of zero weight names joint 0, as glTF asks of unused joint slots (validators warn of a
        // joint listed with no effect).
        let joints: [u8; INFLUENCES] = std::array::from_fn(|k| if weights[k] > 0.0 { blended[k] } else { 0 });
        for s in 0..=SEGMENTS {
            let theta = s as f32 / SEGMENTS as f32 * std::f32::consts::TAU;
            let (sin, cos) = theta.sin_cos();
            let radial = wide * cos * part.aspect + narrow * sin;
            let radial_normal = wide * cos / part.aspect + narrow * sin;
            mesh.positions_in_bind.push(part.start_in_world + axis * x + radial * r);
            mesh.normals_in_bind.push((axis * na + radial_normal.normalize() * nr).normalize());
            mesh.colours.push(part.colour);
            mesh.joints.push(joints);
            mesh.weights.push(weights);
        }
    }
    let stride = (SEGMENTS + 1) as u32;
    let last_band = rings.len() - 2;
    for ring in 0..=last_band {
        for s in 0..SEGMENTS as u32 {
            let a = base + ring as u32 * stride + s;
            let b = a + 1;
            let c = a + stride;
            let d = c + 1;
            // Counter-clockwise seen from outside (axis × wide = narrow keeps the winding outward).
            if ring != 0 {
                mesh.indices.extend([a, b, d]);
            }
            if ring != last_band {
                mesh.indices.extend([a, d, c]);
            }
        }
    }
}

/// Rotates `joint` and its whole subtree about the joint by `world_rotation`, as forward kinematics would;
/// for tests and previews.
pub fn rotate_joint(pose: &mut Pose, joint: CanonicalJoint, world_rotation: Quat) {
    let pivot = pose.positions_in_world[joint.index()];
    for j in 0..JOINT_COUNT {
        if j == joint.index() || is_descendant(j, joint.index()) {
            pose.rotations_in_world[j] = world_rotation * pose.rotations_in_world[j];
            pose.positions_in_world[j] = pivot + world_rotation * (pose.positions_in_world[j] - pivot);
        }
    }
}

fn is_descendant(mut j: usize, ancestor: usize) -> bool {
    while let Some(p) = crate::skeleton::PARENTS.get(j).copied().flatten() {
        if p == ancestor {
            return true;
        }
        j = p;
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mannequin_is_modest_and_well_formed() {
        let mesh = mannequin();
        let n = mesh.vertex_count();
        assert!((2_000..8_000).contains(&mesh.triangle_count()), "{} triangles", mesh.triangle_count());
        assert_eq!(mesh.normals_in_bind.len(), n);
        assert_eq!(mesh.joints.len(), n);
        assert_eq!(mesh.weights.len(), n);
        assert!(mesh.indices.iter().all(|&i| (i as usize) < n));
        for (w, j) in mesh.weights.iter().zip(&mesh.joints) {
            assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-5);
            assert!(j.iter().all(|&j| usize::from(j) < JOINT_COUNT));
            assert!(j.iter().zip(w).all(|(&j, &w)| w > 0.0 || j == 0), "a zero-weight influence names joint {j:?}");
        }
        let min_z = mesh.positions_in_bind.iter().map(|p| p.z).fold(f32::INFINITY, f32::min);
        let max_z = mesh.positions_in_bind.iter().map(|p| p.z).fold(f32::NEG_INFINITY, f32::max);
        assert!(min_z.abs() < 0.01, "soles at {min_z}");
        assert!((1.45..1.75).contains(&max_z), "height {max_z}");
    }

    #[test]
    fn triangles_face_outwards() {
        // Each triangle's normal agrees with its vertices' normals: the winding is counter-clockwise outside.
        let mesh = mannequin();
        let mut agree = 0;
        for tri in mesh.indices.chunks_exact(3) {
            let [a, b, c] = [0, 1, 2].map(|k| tri[k] as usize);
            let p = &mesh.positions_in_bind;
            let face = (p[b] - p[a]).cross(p[c] - p[a]);
            let n = mesh.normals_in_bind[a] + mesh.normals_in_bind[b] + mesh.normals_in_bind[c];
            if face.dot(n) > 0.0 {
                agree += 1;
            }
        }
        assert_eq!(agree, mesh.triangle_count());
    }

    #[test]
    fn rest_pose_maps_vertices_to_themselves() {
        let mesh = mannequin();
        let mut m = [Mat4::IDENTITY; JOINT_COUNT];
        skinning_matrices(&mut m, &rest_pose(), &mesh.joint_from_bind);
        for i in 0..mesh.vertex_count() {
            let p = skin_point(&m, mesh.joints[i], mesh.weights[i], mesh.positions_in_bind[i]);
            assert!((p - mesh.positions_in_bind[i]).length() < 1e-5);
        }
    }

    #[test]
    fn rotating_a_joint_moves_only_its_weighted_vertices() {
        let mesh = mannequin();
        let elbow = CanonicalJoint::LeftElbow;
        let mut pose = rest_pose();
        rotate_joint(&mut pose, elbow, Quat::from_rotation_z(1.2));
        let mut m = [Mat4::IDENTITY; JOINT_COUNT];
        skinning_matrices(&mut m, &pose, &mesh.joint_from_bind);
        let moving = [CanonicalJoint::LeftElbow, CanonicalJoint::LeftWrist].map(|j| j as u8);
        let (mut moved, mut still) = (0, 0);
        for i in 0..mesh.vertex_count() {
            let influenced = mesh.joints[i].iter().zip(mesh.weights[i]).any(|(j, w)| w > 1e-6 && moving.contains(j));
            let d = (skin_point(&m, mesh.joints[i], mesh.weights[i], mesh.positions_in_bind[i])
                - mesh.positions_in_bind[i])
                .length();
            // Points on the rotation axis (vertical through the elbow) stay put even when weighted.
            let off_axis = (mesh.positions_in_bind[i] - pose.positions_in_world[elbow.index()]).truncate().length();
            if influenced && off_axis > 1e-3 {
                assert!(d > 1e-4, "vertex {i} weighted to the forearm did not move");
                moved += 1;
            } else {
                assert!(d < 1e-5, "vertex {i} moved by {d} without weight on the forearm");
                still += 1;
            }
        }
        assert!(moved > 100 && still > moved, "moved {moved}, still {still}");
    }
}
