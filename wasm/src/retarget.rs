//! Retargeting: maps any humanoid rig onto the canonical 22-joint rig (supplementary A, "a unified
//! representation") by joint names, then solves canonical rotations that reproduce the source's joint positions.
//!
//! Detection normalises names (case, `mixamorig:`/`CC_Base_`/`DEF-` prefixes, separators, side markers such as
//! `Left`, `.L`, `_l`, `L_`, a leading `l`/`r`) and looks each canonical joint up in a synonym list. The pelvis is
//! the lowest common ancestor of both hips and the neck; `spine1..3` are points at the canonical arc-length
//! fractions along the source chain from the pelvis to the neck; a missing toe joint is synthesised as a point
//! fixed in the ankle's frame, ahead of and below the ankle in the rest pose (canonical foot shape, scaled).
//!
//! The solve is position based, so rest poses (T-pose, A-pose, Bandai's bones along local X) do not matter: the
//! source is scaled so that its leg + torso length matches the canonical rig's, the pelvis and upper-chest
//! frames come from the hips / shoulders and the spine, and every other joint turns by the shortest arc from its
//! parent's frame that points its bone at the target (so twist is inherited from the parent and stays smooth).
// User data reaches this module: a panic here is a bug (TESTING.md, "No panics on user data").
#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used, clippy::panic))]

use glam::{Mat3, Quat, Vec3};
use thiserror::Error;

use crate::limits;
use crate::motion::{Joint, Motion};
use crate::skeleton::{self, CanonicalJoint as C, JOINT_COUNT, PARENTS};

#[derive(Debug, Error, PartialEq)]
pub enum RetargetError {
    #[error("unknown rig: could not map canonical joints {}", .0.join(", "))]
    Unmapped(Vec<String>),
    #[error("the mapping was detected on a different skeleton")]
    MappingMismatch,
    #[error("the motion has no frames")]
    NoFrames,
    #[error("frame {0}: a joint position is not finite")]
    NonFinite(usize),
    #[error("degenerate skeleton: {0}")]
    Degenerate(String),
}

/// Where a canonical joint is on the source skeleton.
#[derive(Clone, Debug, PartialEq)]
pub enum SourcePoint {
    Joint(usize),
    /// A point on the segment from joint `from` to joint `to`, at fraction `t`.
    Between {
        from: usize,
        to: usize,
        t: f32,
    },
    /// A point fixed in `joint`'s frame (a synthesised joint).
    Fixed {
        joint: usize,
        offset_in_joint_m: Vec3,
    },
}

/// The result of [`detect`]: a rig name and, per canonical joint, where it is on the source.
#[derive(Clone, Debug, PartialEq)]
pub struct RigMapping {
    /// "bandai-namco", "cmu-przestr", "cmu-asf", "cmu-motionbuilder", "cmu-bvh11", "mixamo",
    /// "character-creator", "100style", "rigify", "unreal", "canonical" (our own export) or "generic".
    pub rig: String,
    /// Per canonical joint, in canonical order.
    pub points: Vec<SourcePoint>,
    /// Source joint names, to check that a mapping is used on the skeleton it was made for.
    pub source_joint_names: Vec<String>,
    /// Scale applied to source positions so the source's height matches the canonical one.
    pub scale: f32,
    /// Source joints whose rotations carry the pelvis (the hips' common ancestor) and the upper chest (the
    /// shoulders' common ancestor): the canonical pelvis and `spine3` turn rigidly with them, so the hips,
    /// collars and neck stay where the source has them.
    pub pelvis_frame_joint: usize,
    pub chest_frame_joint: usize,
}

impl RigMapping {
    /// Names of the source joints a canonical joint is taken from.
    pub fn source_joints(&self, joint: C) -> Vec<&str> {
        let name = |i: usize| self.source_joint_names.get(i).map(String::as_str).unwrap_or("?");
        match self.points.get(joint.index()) {
            Some(SourcePoint::Joint(i)) => vec![name(*i)],
            Some(SourcePoint::Between { from, to, .. }) => vec![name(*from), name(*to)],
            Some(SourcePoint::Fixed { joint, .. }) => vec![name(*joint)],
            None => Vec::new(),
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Side {
    Left,
    Right,
}

/// Synonyms per sided canonical joint, most specific first.
const HIP: &[&str] = &["thigh", "upleg", "upperleg", "femur", "hip"];
const KNEE: &[&str] = &["knee", "shin", "calf", "tibia", "lowerleg", "leg", "loleg"];
const ANKLE: &[&str] = &["ankle", "foot", "talus"];
const TOE: &[&str] = &["toebase", "toe", "toes", "ball"];
const SHOULDER: &[&str] = &["upperarm", "humerus", "shldr", "arm", "uparm", "shoulder"];
const COLLAR: &[&str] = &["collar", "clavicle", "shoulder"];
const ELBOW: &[&str] = &["forearm", "elbow", "lowerarm", "radius", "loarm"];
const WRIST: &[&str] = &["wrist", "hand"];
const NECK: &[&str] = &["lowerneck", "neck", "neck01", "neck1", "necktwist01"];
const HEAD: &[&str] = &["head"];

fn is_sided_core(core: &str) -> bool {
    [HIP, KNEE, ANKLE, TOE, SHOULDER, COLLAR, ELBOW, WRIST].iter().any(|list| list.contains(&core))
}

/// (side, core) of a joint name: lowercased, prefixes and separators removed, the side marker taken out.
fn name_key(name: &str) -> (Option<Side>, String) {
    let mut s = name.to_ascii_lowercase();
    if let Some(i) = s.rfind(':') {
        s = s[i + 1..].to_string();
    }
    for prefix in ["mixamorig", "cc_base_", "def-", "def_", "bip001", "bip01", "valvebiped."] {
        if let Some(rest) = s.strip_prefix(prefix) {
            s = rest.to_string();
        }
    }
    let mut side = None;
    let mut core = String::new();
    for token in s.split(|c: char| !c.is_ascii_alphanumeric()).filter(|t| !t.is_empty()) {
        match token {
            "l" | "left" if side.is_none() => side = Some(Side::Left),
            "r" | "right" if side.is_none() => side = Some(Side::Right),
            t => core.push_str(t),
        }
    }
    if side.is_none() {
        if let Some(rest) = core.strip_prefix("left") {
            return (Some(Side::Left), rest.to_string());
        }
        if let Some(rest) = core.strip_prefix("right") {
            return (Some(Side::Right), rest.to_string());
        }
        for (letter, s) in [("l", Side::Left), ("r", Side::Right)] {
            if let Some(rest) = core.strip_prefix(letter) {
                if is_sided_core(rest) {
                    return (Some(s), rest.to_string());
                }
            }
        }
    }
    (side, core)
}

fn rig_name(names: &[String]) -> &'static str {
    let has = |f: &dyn Fn(&str) -> bool| names.iter().any(|n| f(n));
    if crate::skeleton::JOINT_NAMES.iter().all(|c| names.iter().any(|n| n == c)) {
        // Our own export (`comet retarget`, the app's BVH export).
        "canonical"
    } else if has(&|n| n.to_ascii_lowercase().starts_with("mixamorig")) {
        "mixamo"
    } else if has(&|n| n.starts_with("CC_Base_")) {
        "character-creator"
    } else if has(&|n| n == "joint_Root") && has(&|n| n == "UpperArm_L") {
        "bandai-namco"
    } else if has(&|n| n == "lShldr") {
        "cmu-przestr"
    } else if has(&|n| n == "lfemur") {
        "cmu-asf"
    } else if has(&|n| n == "LeftUpLeg") && has(&|n| n == "LHipJoint" || n == "LowerBack") {
        "cmu-motionbuilder"
    } else if has(&|n| n == "LeftHip") && has(&|n| n == "lowerback") {
        "cmu-bvh11"
    } else if has(&|n| n == "Chest4") && has(&|n| n == "LeftToe") {
        "100style"
    } else if has(&|n| n.to_ascii_lowercase().ends_with(".l")) {
        "rigify"
    } else if has(&|n| n == "upperarm_l" || n == "calf_l") {
        "unreal"
    } else if has(&|n| n == "LeftUpLeg") {
        "mixamo"
    } else {
        "generic"
    }
}

fn is_ancestor(joints: &[Joint], ancestor: usize, mut j: usize) -> bool {
    while let Some(p) = joints.get(j).and_then(|x| x.parent) {
        if p == ancestor {
            return true;
        }
        j = p;
    }
    false
}

/// The deepest joint that is `a` or above it and also `b` or above it.
fn common_ancestor(joints: &[Joint], a: usize, b: usize) -> Option<usize> {
    let mut cur = Some(a);
    while let Some(x) = cur {
        if x == b || is_ancestor(joints, x, b) {
            return Some(x);
        }
        cur = joints.get(x).and_then(|j| j.parent);
    }
    None
}

/// Joint chain from `ancestor` down to `j`, both included; `None` when `ancestor` is not above `j`.
fn chain(joints: &[Joint], ancestor: usize, j: usize) -> Option<Vec<usize>> {
    let mut out = vec![j];
    let mut cur = j;
    while cur != ancestor {
        cur = joints.get(cur)?.parent?;
        out.push(cur);
    }
    out.reverse();
    Some(out)
}

/// Rest-pose world positions (all local rotations identity).
fn rest_positions(joints: &[Joint]) -> Vec<Vec3> {
    let mut p = vec![Vec3::ZERO; joints.len()];
    for (j, joint) in joints.iter().enumerate() {
        p[j] = joint.parent.filter(|&q| q < j).map_or(Vec3::ZERO, |q| p[q]) + joint.offset_in_parent_m;
    }
    p
}

fn chain_length(rest: &[Vec3], chain: &[usize]) -> f32 {
    chain.windows(2).map(|w| (rest[w[1]] - rest[w[0]]).length()).sum()
}

/// Canonical arc-length fractions of spine1, spine2, spine3 between the pelvis and the neck.
fn canonical_spine_fractions() -> [f32; 3] {
    let o = skeleton::rest_offsets_m();
    let lengths = [o[C::Spine1.index()].length(), o[C::Spine2.index()].length(), o[C::Spine3.index()].length()];
    let total = lengths.iter().sum::<f32>() + o[C::Neck.index()].length();
    [lengths[0] / total, (lengths[0] + lengths[1]) / total, (lengths[0] + lengths[1] + lengths[2]) / total]
}

/// Leg (thigh + shin) + torso (pelvis → neck → head) length, the height measure matched by scaling.
fn canonical_height_measure() -> f32 {
    let o = skeleton::rest_offsets_m();
    let l = |j: C| o[j.index()].length();
    l(C::LeftKnee) + l(C::LeftAnkle) + l(C::Spine1) + l(C::Spine2) + l(C::Spine3) + l(C::Neck) + l(C::Head)
}

/// Finds where each canonical joint is on `motion`'s skeleton.
pub fn detect(motion: &Motion) -> Result<RigMapping, RetargetError> {
    let joints = &motion.joints;
    let keys: Vec<(Option<Side>, String)> = joints.iter().map(|j| name_key(&j.name)).collect();
    let mut used = vec![false; joints.len()];
    let mut find = |side: Option<Side>, synonyms: &[&str], below: Option<usize>| -> Option<usize> {
        for syn in synonyms {
            let hit = keys.iter().enumerate().position(|(i, (s, core))| {
                !used[i] && *s == side && core == syn && below.is_none_or(|b| is_ancestor(joints, b, i))
            });
            if let Some(i) = hit {
                used[i] = true;
                return Some(i);
            }
        }
        None
    };
    let mut found: [Option<usize>; JOINT_COUNT] = [None; JOINT_COUNT];
    for (side, hip, knee, ankle, toe, collar, shoulder, elbow, wrist) in [
        (
            Side::Left,
            C::LeftHip,
            C::LeftKnee,
            C::LeftAnkle,
            C::LeftFoot,
            C::LeftCollar,
            C::LeftShoulder,
            C::LeftElbow,
            C::LeftWrist,
        ),
        (
            Side::Right,
            C::RightHip,
            C::RightKnee,
            C::RightAnkle,
            C::RightFoot,
            C::RightCollar,
            C::RightShoulder,
            C::RightElbow,
            C::RightWrist,
        ),
    ] {
        let s = Some(side);
        found[hip.index()] = find(s, HIP, None);
        found[knee.index()] = find(s, KNEE, found[hip.index()]);
        found[ankle.index()] = find(s, ANKLE, found[knee.index()]);
        found[toe.index()] = find(s, TOE, found[ankle.index()]);
        found[shoulder.index()] = find(s, SHOULDER, None);
        found[elbow.index()] = find(s, ELBOW, found[shoulder.index()]);
        found[wrist.index()] = find(s, WRIST, found[elbow.index()]);
        // The collar must sit above the shoulder: `LeftShoulder` is the collar when `LeftArm` exists.
        found[collar.index()] = found[shoulder.index()].and_then(|sh| {
            COLLAR.iter().find_map(|syn| {
                keys.iter()
                    .enumerate()
                    .position(|(i, (ks, core))| *ks == s && core == syn && i != sh && is_ancestor(joints, i, sh))
            })
        });
    }
    found[C::Neck.index()] = find(None, NECK, None);
    found[C::Head.index()] = find(None, HEAD, found[C::Neck.index()]);

    let required = [
        C::LeftHip,
        C::RightHip,
        C::LeftKnee,
        C::RightKnee,
        C::LeftAnkle,
        C::RightAnkle,
        C::Neck,
        C::Head,
        C::LeftShoulder,
        C::RightShoulder,
        C::LeftElbow,
        C::RightElbow,
        C::LeftWrist,
        C::RightWrist,
    ];
    let missing: Vec<String> =
        required.iter().filter(|j| found[j.index()].is_none()).map(|j| j.name().to_string()).collect();
    if !missing.is_empty() {
        return Err(RetargetError::Unmapped(missing));
    }
    let get = |j: C| found[j.index()].unwrap_or(0);
    // Pelvis: the deepest joint above both hips and the neck.
    let (lhip, rhip, neck) = (get(C::LeftHip), get(C::RightHip), get(C::Neck));
    let pelvis = chain(joints, 0, lhip)
        .unwrap_or_default()
        .into_iter()
        .rev()
        .find(|&a| (a == rhip || is_ancestor(joints, a, rhip)) && is_ancestor(joints, a, neck) && a != lhip)
        .ok_or_else(|| RetargetError::Unmapped(vec!["pelvis".into()]))?;
    let rest = rest_positions(joints);
    let spine = chain(joints, pelvis, neck).ok_or_else(|| RetargetError::Unmapped(vec!["spine1".into()]))?;
    let spine_length = chain_length(&rest, &spine);
    // Height measure: thigh + shin (mean of both legs) + pelvis→neck arc + neck→head.
    let leg = |hip: C, knee: C, ankle: C| {
        (rest[get(knee)] - rest[get(hip)]).length() + (rest[get(ankle)] - rest[get(knee)]).length()
    };
    let legs = 0.5 * (leg(C::LeftHip, C::LeftKnee, C::LeftAnkle) + leg(C::RightHip, C::RightKnee, C::RightAnkle));
    let measure = legs + spine_length + (rest[get(C::Head)] - rest[neck]).length();
    if !(measure.is_finite() && measure > 1e-4) {
        return Err(RetargetError::Degenerate(format!("leg + torso length is {measure}")));
    }
    let scale = canonical_height_measure() / measure;
    let pelvis_frame_joint = common_ancestor(joints, lhip, rhip).unwrap_or(pelvis);
    let chest_frame_joint = common_ancestor(joints, get(C::LeftShoulder), get(C::RightShoulder)).unwrap_or(neck);
    let poses = Poses::sample(motion);

    let mut points: Vec<SourcePoint> = (0..JOINT_COUNT).map(|j| SourcePoint::Joint(found[j].unwrap_or(0))).collect();
    points[C::Pelvis.index()] = SourcePoint::Joint(pelvis);
    // The canonical spine1 is rigid with the pelvis (only its rotation is free), so its point must not go past
    // the part of the source spine that moves rigidly with the hips: CMU rigs bend the lower back at the root
    // itself, Character Creator at a waist joint beside the hips' pelvis joint. The bend then goes to spine1.
    let mut rigid_arc = 0.0;
    for w in spine.windows(2) {
        if !poses.is_rigid_in(pelvis_frame_joint, w[1], scale) {
            break;
        }
        rigid_arc += (rest[w[1]] - rest[w[0]]).length();
    }
    for (k, fraction) in canonical_spine_fractions().into_iter().enumerate() {
        let target = if k == 0 { (fraction * spine_length).min(rigid_arc) } else { fraction * spine_length };
        points[[C::Spine1, C::Spine2, C::Spine3][k].index()] = point_at_arc(&spine, &rest, target);
    }

    // Missing toes: a point fixed in the ankle's frame, ahead of and below the ankle with the canonical foot's
    // shape scaled to this leg. Its direction comes from the frames where the ankle stands still low (the foot
    // is flat there): forward is the rest pose's forward as the ankle turns it, levelled. Without such frames,
    // the rest pose is taken to stand with the feet flat and forward.
    let left = (rest[lhip] - rest[rhip]).try_normalize().unwrap_or(Vec3::Y);
    let forward = left.cross(Vec3::Z).try_normalize().unwrap_or(Vec3::X);
    let canonical_toe = skeleton::rest_offsets_m()[C::LeftFoot.index()];
    let toe_in_world = (forward * canonical_toe.x + Vec3::Z * canonical_toe.z) / scale;
    for (toe, ankle) in [(C::LeftFoot, C::LeftAnkle), (C::RightFoot, C::RightAnkle)] {
        if found[toe.index()].is_none() {
            let fitted = poses.flat_foot_offset(get(ankle), forward, canonical_toe, scale);
            points[toe.index()] =
                SourcePoint::Fixed { joint: get(ankle), offset_in_joint_m: fitted.unwrap_or(toe_in_world) };
        }
    }
    // Missing collars: 30% of the way from the neck base to the shoulder.
    for (collar, shoulder) in [(C::LeftCollar, C::LeftShoulder), (C::RightCollar, C::RightShoulder)] {
        if found[collar.index()].is_none() {
            points[collar.index()] = SourcePoint::Between { from: neck, to: get(shoulder), t: 0.3 };
        }
    }
    let source_joint_names: Vec<String> = joints.iter().map(|j| j.name.clone()).collect();
    Ok(RigMapping {
        rig: rig_name(&source_joint_names).to_string(),
        points,
        source_joint_names,
        scale,
        pelvis_frame_joint,
        chest_frame_joint,
    })
}

/// The point at arc length `arc` along `chain` (rest pose), clamped to its ends.
fn point_at_arc(chain: &[usize], rest: &[Vec3], arc: f32) -> SourcePoint {
    let (first, last) = (chain.first().copied().unwrap_or(0), chain.last().copied().unwrap_or(0));
    let mut walked = 0.0;
    for w in chain.windows(2) {
        let len = (rest[w[1]] - rest[w[0]]).length();
        if len > 1e-6 && walked + len >= arc {
            let t = limits::clamp_or_lo((arc - walked) / len, 0.0, 1.0);
            return SourcePoint::Between { from: w[0], to: w[1], t };
        }
        walked += len;
    }
    if arc <= 0.0 {
        SourcePoint::Between { from: first, to: first, t: 0.0 }
    } else {
        SourcePoint::Between { from: last, to: last, t: 0.0 }
    }
}

/// World poses of up to [`Poses::MAX_FRAMES`] frames spread over a clip, for the data-driven parts of
/// [`detect`].
struct Poses {
    joint_count: usize,
    frame_time_secs: f32,
    /// Frame stride between consecutive samples.
    stride: usize,
    positions: Vec<Vec3>,
    rotations: Vec<Quat>,
}

impl Poses {
    const MAX_FRAMES: usize = 600;

    fn sample(motion: &Motion) -> Poses {
        let n = motion.joint_count();
        let usable = motion.local_rotations.len() >= motion.frame_count * n
            && motion.local_translations.len() >= motion.frame_count * n
            && motion.joints.iter().enumerate().all(|(j, joint)| joint.parent.is_none_or(|p| p < j));
        let frames = if usable { motion.frame_count } else { 0 };
        let stride = frames.div_ceil(Self::MAX_FRAMES).max(1);
        let count = frames.div_ceil(stride);
        let mut positions = vec![Vec3::ZERO; count * n];
        let mut rotations = vec![Quat::IDENTITY; count * n];
        for k in 0..count {
            let range = k * n..(k + 1) * n;
            motion.world_pose(k * stride, &mut positions[range.clone()], &mut rotations[range]);
        }
        Poses { joint_count: n, frame_time_secs: motion.frame_time_secs, stride, positions, rotations }
    }

    fn count(&self) -> usize {
        self.positions.len() / self.joint_count.max(1)
    }

    fn at(&self, k: usize, j: usize) -> (Vec3, Quat) {
        let i = k * self.joint_count + j;
        (self.positions.get(i).copied().unwrap_or(Vec3::NAN), self.rotations.get(i).copied().unwrap_or(Quat::NAN))
    }

    /// Whether `joint`'s position stays fixed (within 2 mm after `scale`) in `frame_joint`'s frame; true without
    /// frames (nothing says otherwise).
    fn is_rigid_in(&self, frame_joint: usize, joint: usize, scale: f32) -> bool {
        let local = |k: usize| {
            let (origin, rotation) = self.at(k, frame_joint);
            rotation.conjugate() * (self.at(k, joint).0 - origin) * scale
        };
        let first = local(0);
        (0..self.count()).all(|k| {
            let d = (local(k) - first).length();
            d.is_finite() && d < 2e-3
        })
    }

    /// The toe offset in `ankle`'s frame that puts the canonical foot shape (`canonical_toe`, forward and down,
    /// divided by `scale`) flat on the frames where the ankle stands still near its lowest; `None` without them.
    fn flat_foot_offset(&self, ankle: usize, rest_forward: Vec3, canonical_toe: Vec3, scale: f32) -> Option<Vec3> {
        let count = self.count();
        if count < 2 || !(scale > 0.0) {
            return None;
        }
        let mut heights: Vec<f32> = (0..count).map(|k| self.at(k, ankle).0.z).filter(|z| z.is_finite()).collect();
        heights.sort_by(f32::total_cmp);
        let low = *heights.get(heights.len() / 10)?;
        let dt = self.frame_time_secs * self.stride as f32;
        let mut sum = Vec3::ZERO;
        for k in 1..count {
            let ((p, q), (before, _)) = (self.at(k, ankle), self.at(k - 1, ankle));
            let speed = (p - before).truncate().length() * scale / dt;
            if !(speed < 0.2 && (p.z - low) * scale < 0.03) {
                continue;
            }
            let Some(forward) = (q * rest_forward).truncate().try_normalize() else { continue };
            let in_world = (forward.extend(0.0) * canonical_toe.x + Vec3::Z * canonical_toe.z) / scale;
            sum += q.conjugate() * in_world;
        }
        let length = Vec3::new(canonical_toe.x, 0.0, canonical_toe.z).length() / scale;
        sum.try_normalize().map(|d| d * length).filter(|d| d.is_finite())
    }
}

fn point_position(point: &SourcePoint, positions: &[Vec3], rotations: &[Quat]) -> Vec3 {
    let at = |i: usize| positions.get(i).copied().unwrap_or(Vec3::NAN);
    match *point {
        SourcePoint::Joint(i) => at(i),
        SourcePoint::Between { from, to, t } => at(from).lerp(at(to), t),
        SourcePoint::Fixed { joint, offset_in_joint_m } => {
            at(joint) + rotations.get(joint).copied().unwrap_or(Quat::NAN) * offset_in_joint_m
        }
    }
}

/// Canonical joint target positions of every frame (`frame_count * 22`): the mapped source points, scaled by
/// `mapping.scale`, before re-grounding.
pub fn source_targets(motion: &Motion, mapping: &RigMapping) -> Result<Vec<Vec3>, RetargetError> {
    Ok(sample(motion, mapping)?.0)
}

/// Targets (as [`source_targets`]) and the world rotations of the pelvis and chest frame joints per frame.
fn sample(motion: &Motion, mapping: &RigMapping) -> Result<(Vec<Vec3>, Vec<[Quat; 2]>), RetargetError> {
    if mapping.points.len() != JOINT_COUNT
        || mapping.source_joint_names.len() != motion.joint_count()
        || motion.joints.iter().zip(&mapping.source_joint_names).any(|(j, n)| &j.name != n)
    {
        return Err(RetargetError::MappingMismatch);
    }
    let n = motion.joint_count();
    if motion.local_rotations.len() < motion.frame_count * n || motion.local_translations.len() < motion.frame_count * n
    {
        return Err(RetargetError::Degenerate("fewer transforms than frames × joints".into()));
    }
    if motion.joints.iter().enumerate().any(|(j, joint)| joint.parent.is_some_and(|p| p >= j)) {
        return Err(RetargetError::Degenerate("joints are not stored parents-first".into()));
    }
    let mut positions = vec![Vec3::ZERO; n];
    let mut rotations = vec![Quat::IDENTITY; n];
    let mut out = Vec::with_capacity(motion.frame_count * JOINT_COUNT);
    let mut frames = Vec::with_capacity(motion.frame_count);
    let rotation = |rotations: &[Quat], j: usize| rotations.get(j).copied().unwrap_or(Quat::NAN);
    for frame in 0..motion.frame_count {
        motion.world_pose(frame, &mut positions, &mut rotations);
        let pair = [rotation(&rotations, mapping.pelvis_frame_joint), rotation(&rotations, mapping.chest_frame_joint)];
        if !pair.iter().all(|q| q.is_finite()) {
            return Err(RetargetError::NonFinite(frame));
        }
        frames.push(pair);
        for point in &mapping.points {
            let p = point_position(point, &positions, &rotations) * mapping.scale;
            if !p.is_finite() {
                return Err(RetargetError::NonFinite(frame));
            }
            out.push(p);
        }
    }
    Ok((out, frames))
}

/// Rotation whose X, Y, Z axes are forward, `left` and up, with up taken from `up_hint` made orthogonal to
/// `left`; `None` when the two are degenerate.
fn frame_from_left_up(left: Vec3, up_hint: Vec3) -> Option<Quat> {
    let y = left.try_normalize()?;
    let z = (up_hint - y * y.dot(up_hint)).try_normalize()?;
    let x = y.cross(z);
    Some(Quat::from_mat3(&Mat3::from_cols(x, y, z)).normalize())
}

/// The canonical child whose direction a single-child joint's rotation follows.
fn primary_child(j: usize) -> Option<usize> {
    match j {
        j if j == C::Pelvis.index() || j == C::Spine3.index() => None,
        _ => (0..JOINT_COUNT).find(|&c| PARENTS[c] == Some(j)),
    }
}

/// Solves one frame's world rotations from its targets; `world_rotations` holds the previous frame's and is
/// the fallback for degenerate directions. `branch_frames` (pelvis, spine3), when given, replace the frames
/// built from the hips / shoulders and the spine. Without `offsets` each bone aims from its parent's target;
/// with them it aims from the joint's forward-kinematics position, so an error at a branch point does not carry
/// down the limb (each bone only keeps the error along itself).
fn solve_frame(
    world_rotations: &mut [Quat; JOINT_COUNT],
    targets: &[Vec3],
    rest_directions: &[Vec3; JOINT_COUNT],
    branch_frames: Option<[Quat; 2]>,
    offsets: Option<&[Vec3; JOINT_COUNT]>,
) {
    let t = |j: C| targets[j.index()];
    world_rotations[0] = match branch_frames {
        Some([pelvis, _]) => pelvis,
        None => frame_from_left_up(t(C::LeftHip) - t(C::RightHip), t(C::Spine1) - t(C::Pelvis))
            .unwrap_or(world_rotations[0]),
    };
    let mut positions = [Vec3::ZERO; JOINT_COUNT];
    positions[0] = targets[0];
    for j in 1..JOINT_COUNT {
        let p = PARENTS[j].unwrap_or(0);
        let parent = world_rotations[p];
        positions[j] = match offsets {
            Some(o) => positions[p] + parent * o[j],
            None => targets[j],
        };
        world_rotations[j] = if j == C::Spine3.index() {
            match branch_frames {
                Some([_, chest]) => chest,
                None => frame_from_left_up(t(C::LeftShoulder) - t(C::RightShoulder), t(C::Neck) - t(C::Spine3))
                    .unwrap_or(parent),
            }
        } else if let Some(c) = primary_child(j) {
            let from = parent * rest_directions[c];
            let aim = match offsets {
                // Two-bone solve over spine1 → spine2 → spine3: spine3 lands on its target even when the
                // source bends below spine1 (which the rigid pelvis cannot follow); spine2 bends towards its own
                // target.
                Some(o) if j == C::Spine1.index() => spine_knee(
                    positions[j],
                    t(C::Spine3),
                    t(C::Spine2),
                    o[C::Spine2.index()].length(),
                    o[C::Spine3.index()].length(),
                ),
                _ => targets[c],
            };
            match (aim - positions[j]).try_normalize() {
                // Shortest arc from the parent's frame: the twist is the parent's.
                Some(to) => (Quat::from_rotation_arc(from, to) * parent).normalize(),
                None => parent,
            }
        } else {
            parent
        };
    }
}

/// Middle joint of a two-bone chain from `start` (bone lengths `l1`, `l2`) reaching for `end`, bending towards
/// `pole`; the reach is clamped when `end` is out of range. Degenerate chains (a zero, huge or non-finite bone,
/// a target on the start) return `pole` unchanged: their lengths come from user data, and the reach range
/// `[|l1 − l2|, l1 + l2]` is empty or meaningless there.
fn spine_knee(start: Vec3, end: Vec3, pole: Vec3, l1: f32, l2: f32) -> Vec3 {
    let Some(u) = (end - start).try_normalize() else {
        return pole;
    };
    let (lo, hi) = ((l1 - l2).abs() + 1e-6, l1 + l2 - 1e-6);
    if !(l1 > 1e-6 && l2 > 1e-6 && lo < hi && hi <= limits::MAX_WORLD_M && start.is_finite() && pole.is_finite()) {
        return pole;
    }
    let d = limits::clamp_or_lo((end - start).length(), lo, hi);
    let cos_a = limits::clamp_or_lo((l1 * l1 + d * d - l2 * l2) / (2.0 * l1 * d).max(1e-9), -1.0, 1.0);
    let sin_a = (1.0 - cos_a * cos_a).max(0.0).sqrt();
    let to_pole = pole - start;
    let v = (to_pole - u * u.dot(to_pole)).try_normalize().unwrap_or_else(|| u.any_orthonormal_vector());
    start + l1 * (cos_a * u + sin_a * v)
}

/// Mean of unit quaternions (signs aligned to the first), identity when degenerate.
fn mean_rotation(rotations: impl Iterator<Item = Quat>) -> Quat {
    let mut first: Option<Quat> = None;
    let mut sum = glam::Vec4::ZERO;
    for q in rotations {
        let reference = *first.get_or_insert(q);
        let v = glam::Vec4::from(q);
        sum += if v.dot(glam::Vec4::from(reference)) < 0.0 { -v } else { v };
    }
    match sum.try_normalize() {
        Some(v) => Quat::from_vec4(v),
        None => Quat::IDENTITY,
    }
}

/// Choices of [`retarget_with`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RetargetOptions {
    /// Run [`plant_feet`] after the solve (the default).
    pub plant_feet: bool,
}

impl Default for RetargetOptions {
    fn default() -> Self {
        RetargetOptions { plant_feet: true }
    }
}

/// Retargets `motion` onto the canonical topology with the source's (scaled) bone lengths, re-grounded so the
/// feet stand on z = 0 (see [`reground`]), planted feet on the floor (see [`plant_feet`]).
pub fn retarget(motion: &Motion, mapping: &RigMapping) -> Result<Motion, RetargetError> {
    retarget_with(motion, mapping, RetargetOptions::default())
}

/// [`retarget`] with explicit options.
pub fn retarget_with(motion: &Motion, mapping: &RigMapping, options: RetargetOptions) -> Result<Motion, RetargetError> {
    if motion.frame_count == 0 {
        return Err(RetargetError::NoFrames);
    }
    let (mut targets, source_frames) = sample(motion, mapping)?;
    let frames = motion.frame_count;
    let rest = skeleton::rest_offsets_m();
    let mut rest_directions = [Vec3::ZERO; JOINT_COUNT];
    for j in 0..JOINT_COUNT {
        rest_directions[j] = rest[j].try_normalize().unwrap_or(Vec3::Z);
    }
    // Pass 1: frames from target directions alone. The pelvis and chest frames then become the source's
    // pelvis / chest rotations times a constant calibration (their mean offset from the pass-1 frames), so they
    // turn rigidly with the bones that carry the hips and collars.
    let mut world = vec![Quat::IDENTITY; frames * JOINT_COUNT];
    let mut current = [Quat::IDENTITY; JOINT_COUNT];
    for frame in 0..frames {
        let range = frame * JOINT_COUNT..(frame + 1) * JOINT_COUNT;
        solve_frame(&mut current, &targets[range.clone()], &rest_directions, None, None);
        world[range].copy_from_slice(&current);
    }
    level_toes(&mut targets, &world, motion.frame_time_secs);
    let calibration = |k: usize, j: usize| {
        mean_rotation((0..frames).map(|f| (source_frames[f][k].conjugate() * world[f * JOINT_COUNT + j]).normalize()))
    };
    let (pelvis_calibration, chest_calibration) = (calibration(0, 0), calibration(1, C::Spine3.index()));
    let branch_frames: Vec<[Quat; 2]> = source_frames
        .iter()
        .map(|[p, c]| [(*p * pelvis_calibration).normalize(), (*c * chest_calibration).normalize()])
        .collect();
    for (f, b) in branch_frames.iter().enumerate() {
        world[f * JOINT_COUNT] = b[0];
        world[f * JOINT_COUNT + C::Spine3.index()] = b[1];
    }
    // Offsets: chain bones get their mean length along the canonical rest direction; the branches of the
    // pelvis and the upper chest keep their mean vector in the parent's frame.
    let mut offsets = [Vec3::ZERO; JOINT_COUNT];
    for j in 1..JOINT_COUNT {
        let p = PARENTS[j].unwrap_or(0);
        let mut sum = Vec3::ZERO;
        let mut length = 0.0;
        for frame in 0..frames {
            let d = targets[frame * JOINT_COUNT + j] - targets[frame * JOINT_COUNT + p];
            sum += world[frame * JOINT_COUNT + p].conjugate() * d;
            length += d.length();
        }
        offsets[j] = if primary_child(p) == Some(j) {
            rest_directions[j] * (length / frames as f32)
        } else {
            sum / frames as f32
        };
    }
    // Pass 2: aim every bone from where forward kinematics puts its joint.
    for frame in 0..frames {
        let range = frame * JOINT_COUNT..(frame + 1) * JOINT_COUNT;
        let b = Some(branch_frames[frame]);
        solve_frame(&mut current, &targets[range.clone()], &rest_directions, b, Some(&offsets));
        world[range].copy_from_slice(&current);
    }
    let mut joints = skeleton::canonical_joints();
    for (joint, offset) in joints.iter_mut().zip(offsets) {
        joint.offset_in_parent_m = offset;
    }
    let mut local_rotations = Vec::with_capacity(frames * JOINT_COUNT);
    let mut local_translations = Vec::with_capacity(frames * JOINT_COUNT);
    for frame in 0..frames {
        let w = &world[frame * JOINT_COUNT..(frame + 1) * JOINT_COUNT];
        for j in 0..JOINT_COUNT {
            match PARENTS[j] {
                None => {
                    local_rotations.push(w[j]);
                    local_translations.push(targets[frame * JOINT_COUNT]);
                }
                Some(p) => {
                    local_rotations.push((w[p].conjugate() * w[j]).normalize());
                    local_translations.push(offsets[j]);
                }
            }
        }
    }
    let mut out = Motion {
        joints,
        frame_time_secs: motion.frame_time_secs,
        frame_count: frames,
        local_rotations,
        local_translations,
    };
    reground(&mut out);
    if options.plant_feet {
        plant_feet(&mut out);
    }
    Ok(out)
}

/// Frames over which a foot's planting correction fades in before a contact and out after it.
const PLANT_BLEND_FRAMES: usize = 4;

/// What [`plant_feet`] changed.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PlantReport {
    /// Foot-frames whose leg was moved.
    pub corrected: usize,
    /// Largest vertical correction of an ankle, metres.
    pub max_correction_m: f32,
}

/// Puts each planted foot on the floor: marker-based sources (HDM05, CMU) let a standing toe or heel wander a few
/// centimetres up and down, so one floor height cannot hold every contact. Per frame and foot, a contact (the
/// lower of ankle and toe moving horizontally slower than [`CONTACT_SPEED_M_PER_S`], within [`CONTACT_BAND_M`]
/// of z = 0) gets the vertical offset that brings that joint to z = 0, faded in and out over
/// [`PLANT_BLEND_FRAMES`] around the contact so nothing pops; a two-bone solve of hip and knee (the knee bending
/// toward where it was) moves the ankle by it, and the ankle keeps its world orientation so the toe follows. The
/// motion is canonical-topology; corrections are at most [`CONTACT_BAND_M`].
pub fn plant_feet(motion: &mut Motion) -> PlantReport {
    let n = motion.joint_count();
    let frames = motion.frame_count;
    let mut report = PlantReport::default();
    if n != JOINT_COUNT || frames < 2 {
        return report;
    }
    let positions = motion.world_positions();
    let dt = motion.frame_time_secs.max(1e-6);
    let legs = [
        [C::LeftHip, C::LeftKnee, C::LeftAnkle, C::LeftFoot],
        [C::RightHip, C::RightKnee, C::RightAnkle, C::RightFoot],
    ];
    let mut world_positions = [Vec3::ZERO; JOINT_COUNT];
    let mut world_rotations = [Quat::IDENTITY; JOINT_COUNT];
    for leg in legs {
        let [hip, knee, ankle, toe] = leg.map(C::index);
        // Raw offsets at the contacts, NaN elsewhere.
        let mut offset = vec![f32::NAN; frames];
        for f in 1..frames {
            let z = |j: usize| positions[f * n + j].z;
            let lowest = if z(ankle) < z(toe) { ankle } else { toe };
            let (now, before) = (positions[f * n + lowest], positions[(f - 1) * n + lowest]);
            let speed = (now - before).truncate().length() / dt;
            if speed < CONTACT_SPEED_M_PER_S && now.z < CONTACT_BAND_M && now.z > -CONTACT_BAND_M {
                offset[f] = -now.z;
            }
        }
        // Fade: a frame near contacts takes the nearest contact's offset, scaled down with the distance.
        let mut blended = vec![0.0f32; frames];
        for f in 0..frames {
            if offset[f].is_finite() {
                blended[f] = offset[f];
                continue;
            }
            for d in 1..=PLANT_BLEND_FRAMES {
                let near = [f.checked_sub(d), (f + d < frames).then_some(f + d)]
                    .into_iter()
                    .flatten()
                    .map(|g| offset[g])
                    .find(|o| o.is_finite());
                if let Some(o) = near {
                    blended[f] = o * (1.0 - d as f32 / (PLANT_BLEND_FRAMES + 1) as f32);
                    break;
                }
            }
        }
        for (f, &dz) in blended.iter().enumerate() {
            if dz.abs() < 1e-5 {
                continue;
            }
            motion.world_pose(f, &mut world_positions, &mut world_rotations);
            let (p_hip, p_knee, p_ankle) = (world_positions[hip], world_positions[knee], world_positions[ankle]);
            let goal = p_ankle + Vec3::Z * dz;
            let (thigh, shin) = ((p_knee - p_hip).length(), (p_ankle - p_knee).length());
            let new_knee = spine_knee(p_hip, goal, p_knee, thigh, shin);
            let (Some(from_thigh), Some(to_thigh)) =
                ((p_knee - p_hip).try_normalize(), (new_knee - p_hip).try_normalize())
            else {
                continue;
            };
            let hip_turn = Quat::from_rotation_arc(from_thigh, to_thigh);
            let hip_world = (hip_turn * world_rotations[hip]).normalize();
            let shin_now = hip_turn * (p_ankle - p_knee);
            let (Some(from_shin), Some(to_shin)) = (shin_now.try_normalize(), (goal - new_knee).try_normalize()) else {
                continue;
            };
            let knee_world =
                (Quat::from_rotation_arc(from_shin, to_shin) * hip_turn * world_rotations[knee]).normalize();
            let parent = world_rotations[PARENTS[hip].unwrap_or(0)];
            let rotations = &mut motion.local_rotations[f * n..(f + 1) * n];
            rotations[hip] = (parent.conjugate() * hip_world).normalize();
            rotations[knee] = (hip_world.conjugate() * knee_world).normalize();
            rotations[ankle] = (knee_world.conjugate() * world_rotations[ankle]).normalize();
            report.corrected += 1;
            report.max_correction_m = report.max_correction_m.max(dz.abs());
        }
    }
    report
}

/// A foot joint moving horizontally slower than this is planted (a contact when it is also near the floor).
pub const CONTACT_SPEED_M_PER_S: f32 = 0.2;
/// Height band above the floor in which a planted foot joint counts as a contact.
pub const CONTACT_BAND_M: f32 = 0.05;

/// Heights of the foot contacts of a canonical-topology motion: per frame (from the second) and foot, the lower
/// of the ankle and toe joints when it moves horizontally slower than [`CONTACT_SPEED_M_PER_S`] and is below
/// `floor_z + CONTACT_BAND_M`. Appended to `out` (cleared first) as heights above `floor_z`.
pub fn contact_heights(positions: &[Vec3], frame_time_secs: f32, floor_z: f32, out: &mut Vec<f32>) {
    out.clear();
    let frames = positions.len() / JOINT_COUNT;
    let dt = frame_time_secs.max(1e-6);
    for f in 1..frames {
        for [ankle, toe] in [[C::LeftAnkle, C::LeftFoot], [C::RightAnkle, C::RightFoot]] {
            let at = |f: usize, j: C| positions[f * JOINT_COUNT + j.index()];
            let lowest = if at(f, ankle).z < at(f, toe).z { ankle } else { toe };
            let (now, before) = (at(f, lowest), at(f - 1, lowest));
            let speed = (now - before).truncate().length() / dt;
            if speed < CONTACT_SPEED_M_PER_S && now.z < floor_z + CONTACT_BAND_M && now.z.is_finite() {
                out.push(now.z - floor_z);
            }
        }
    }
}

/// Shifts the pelvis vertically so the feet stand on z = 0 where they are planted: the floor is the median
/// height of the contacts ([`contact_heights`]), found from the 5th percentile of the lowest foot joint (so a
/// toe dipping through the floor on a few frames, marker noise, does not set it) and refined twice. A clip
/// without planted feet keeps the 5th percentile.
fn reground(motion: &mut Motion) {
    let n = motion.joint_count();
    if n != JOINT_COUNT || motion.frame_count == 0 {
        return;
    }
    let Some(floor) = contact_floor(&motion.world_positions(), motion.frame_time_secs) else {
        return;
    };
    for f in 0..motion.frame_count {
        motion.local_translations[f * n].z -= floor;
    }
}

/// The floor height of canonical-topology positions, as [`reground`] finds it; `None` without finite feet.
fn contact_floor(positions: &[Vec3], frame_time_secs: f32) -> Option<f32> {
    let frames = positions.len() / JOINT_COUNT;
    let mut lowest: Vec<f32> = (0..frames)
        .map(|f| {
            skeleton::FOOT_JOINTS.iter().map(|j| positions[f * JOINT_COUNT + j.index()].z).fold(f32::INFINITY, f32::min)
        })
        .filter(|z| z.is_finite())
        .collect();
    if lowest.is_empty() {
        return None;
    }
    lowest.sort_by(f32::total_cmp);
    let mut floor = lowest[(lowest.len() - 1) * 5 / 100];
    let mut heights = Vec::new();
    for _ in 0..3 {
        contact_heights(positions, frame_time_secs, floor, &mut heights);
        if heights.is_empty() {
            break;
        }
        heights.sort_by(f32::total_cmp);
        floor += heights[heights.len() / 2];
    }
    Some(floor)
}

/// Largest toe correction [`level_toes`] makes, metres.
const MAX_TOE_LEVELLING_M: f32 = 0.025;

/// Marker-based skeletons often plant one foot's toe joint a few centimetres lower than the other's (HDM05,
/// CMU): with a single floor one foot then hovers or sinks at every contact. Each toe target is moved, by a
/// vector fixed in its ankle's frame (`world_rotations`, the first-pass solve), so that the median height of its
/// planted frames (toe the foot's lowest joint, moving horizontally slower than [`CONTACT_SPEED_M_PER_S`],
/// within [`CONTACT_BAND_M`] of the floor) is the floor; at most [`MAX_TOE_LEVELLING_M`].
fn level_toes(targets: &mut [Vec3], world_rotations: &[Quat], frame_time_secs: f32) {
    let frames = targets.len() / JOINT_COUNT;
    let Some(floor) = contact_floor(targets, frame_time_secs) else {
        return;
    };
    let dt = frame_time_secs.max(1e-6);
    let mut heights = Vec::new();
    let mut planted = Vec::new();
    for [ankle, toe] in [[C::LeftAnkle, C::LeftFoot], [C::RightAnkle, C::RightFoot]] {
        let (a, t) = (ankle.index(), toe.index());
        heights.clear();
        planted.clear();
        for f in 1..frames {
            let (now, before) = (targets[f * JOINT_COUNT + t], targets[(f - 1) * JOINT_COUNT + t]);
            let speed = (now - before).truncate().length() / dt;
            if now.z <= targets[f * JOINT_COUNT + a].z
                && speed < CONTACT_SPEED_M_PER_S
                && now.z < floor + CONTACT_BAND_M
            {
                heights.push(now.z - floor);
                planted.push(f);
            }
        }
        if heights.is_empty() {
            continue;
        }
        let mut sorted = heights.clone();
        sorted.sort_by(f32::total_cmp);
        let lift = -limits::clamp_or_lo(sorted[sorted.len() / 2], -MAX_TOE_LEVELLING_M, MAX_TOE_LEVELLING_M);
        let in_ankle =
            mean_direction(planted.iter().map(|&f| world_rotations[f * JOINT_COUNT + a].conjugate() * Vec3::Z));
        let Some(in_ankle) = in_ankle else { continue };
        for f in 0..frames {
            targets[f * JOINT_COUNT + t] += world_rotations[f * JOINT_COUNT + a] * (in_ankle * lift);
        }
    }
}

/// Normalised mean of directions; `None` when they cancel out.
fn mean_direction(directions: impl Iterator<Item = Vec3>) -> Option<Vec3> {
    directions.fold(Vec3::ZERO, |sum, d| sum + d).try_normalize()
}

fn leg_length(offsets: impl Fn(C) -> Vec3) -> f32 {
    0.5 * (offsets(C::LeftKnee).length()
        + offsets(C::LeftAnkle).length()
        + offsets(C::RightKnee).length()
        + offsets(C::RightAnkle).length())
}

/// The same rotations on the canonical rest offsets ([`skeleton::rest_offsets_m`]), the pelvis trajectory scaled
/// by the ratio of leg lengths, re-grounded and the feet planted: what the model trains on. Expects a [`retarget`] output; a
/// motion on another topology is returned unchanged.
pub fn with_canonical_proportions(motion: &Motion) -> Motion {
    let n = motion.joint_count();
    let canonical_topology = n == JOINT_COUNT
        && motion.joints.iter().zip(skeleton::JOINT_NAMES).all(|(j, name)| j.name == name)
        && motion.local_translations.len() >= motion.frame_count * n;
    if !canonical_topology {
        return motion.clone();
    }
    let rest = skeleton::rest_offsets_m();
    let source_leg = leg_length(|j| motion.joints[j.index()].offset_in_parent_m);
    let ratio = if source_leg > 1e-6 { leg_length(|j| rest[j.index()]) / source_leg } else { 1.0 };
    let mut out = motion.clone();
    out.joints = skeleton::canonical_joints();
    for f in 0..motion.frame_count {
        for j in 0..JOINT_COUNT {
            let i = f * n + j;
            out.local_translations[i] = if j == 0 { motion.local_translations[i] * ratio } else { rest[j] };
        }
    }
    reground(&mut out);
    // New bone lengths move the feet again: plant them on the new floor.
    plant_feet(&mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A canonical rest pose standing still with its feet 3 cm under the floor: planting lifts every foot onto
    /// it by bending the knees, and the ankles keep their world orientation.
    #[test]
    fn planting_lifts_sunk_feet_onto_the_floor() {
        let frames = 20;
        let joints = skeleton::canonical_joints();
        let mut still = Motion {
            joints,
            frame_time_secs: 1.0 / 30.0,
            frame_count: frames,
            local_rotations: vec![Quat::IDENTITY; frames * JOINT_COUNT],
            local_translations: (0..frames).flat_map(|_| skeleton::rest_offsets_m()).collect(),
        };
        let lowest = |m: &Motion, f: usize| {
            let p = m.world_positions();
            skeleton::FOOT_JOINTS.iter().map(|j| p[f * JOINT_COUNT + j.index()].z).fold(f32::INFINITY, f32::min)
        };
        let sink = lowest(&still, 0) + 0.03;
        for f in 0..frames {
            still.local_translations[f * JOINT_COUNT].z -= sink;
        }
        assert!((lowest(&still, 5) + 0.03).abs() < 1e-5);
        let before = still.clone();
        let report = plant_feet(&mut still);
        assert_eq!(report.corrected, 2 * (frames - 1) + 2, "every frame of both feet but the first, faded in");
        for f in 1..frames {
            assert!(lowest(&still, f).abs() < 2e-3, "frame {f}: lowest foot joint at {} m", lowest(&still, f));
        }
        let (mut p0, mut r0, mut p1, mut r1) = (
            [Vec3::ZERO; JOINT_COUNT],
            [Quat::IDENTITY; JOINT_COUNT],
            [Vec3::ZERO; JOINT_COUNT],
            [Quat::IDENTITY; JOINT_COUNT],
        );
        before.world_pose(10, &mut p0, &mut r0);
        still.world_pose(10, &mut p1, &mut r1);
        for ankle in [C::LeftAnkle, C::RightAnkle] {
            assert!(r0[ankle.index()].angle_between(r1[ankle.index()]) < 1e-3);
            let moved = p1[ankle.index()] - p0[ankle.index()];
            assert!((moved - Vec3::Z * 0.03).length() < 2e-3, "the ankle moved by {moved:?}");
        }
        assert!(p1[C::LeftKnee.index()].distance(p0[C::LeftKnee.index()]) > 0.01, "the knee bends");
    }

    /// Role names in storage order: pelvis, spine joints…, neck, head, then per side collar, shoulder, elbow,
    /// wrist, hip, knee, ankle, toe. Positions are an A-pose (arms 45° down), Z-up, metres.
    fn rig(pelvis: &str, spine: &[&str], neck: &str, head: &str, side: impl Fn(&str, bool) -> String) -> Motion {
        let mut joints: Vec<Joint> = Vec::new();
        let mut world: Vec<Vec3> = Vec::new();
        let mut add = |name: String, parent: Option<usize>, at: Vec3| {
            let offset = parent.map_or(at, |p| at - world[p]);
            joints.push(Joint { name, parent, offset_in_parent_m: offset });
            world.push(at);
            joints.len() - 1
        };
        let root = add(pelvis.to_string(), None, Vec3::new(0.0, 0.0, 0.95));
        let mut top = root;
        for (k, s) in spine.iter().enumerate() {
            top = add(s.to_string(), Some(top), Vec3::new(0.0, 0.0, 1.05 + 0.1 * k as f32));
        }
        let neck_j = add(neck.to_string(), Some(top), Vec3::new(0.0, 0.0, 1.45));
        add(head.to_string(), Some(neck_j), Vec3::new(0.0, 0.0, 1.55));
        let a = std::f32::consts::FRAC_1_SQRT_2;
        for left in [true, false] {
            let y = if left { 1.0 } else { -1.0 };
            let collar = add(side("collar", left), Some(top), Vec3::new(0.0, 0.03 * y, 1.42));
            let shoulder = add(side("shoulder", left), Some(collar), Vec3::new(0.0, 0.18 * y, 1.40));
            let elbow =
                add(side("elbow", left), Some(shoulder), Vec3::new(0.0, (0.18 + 0.28 * a) * y, 1.40 - 0.28 * a));
            add(side("wrist", left), Some(elbow), Vec3::new(0.0, (0.18 + 0.53 * a) * y, 1.40 - 0.53 * a));
            let hip = add(side("hip", left), Some(root), Vec3::new(0.0, 0.09 * y, 0.88));
            let knee = add(side("knee", left), Some(hip), Vec3::new(0.01, 0.1 * y, 0.47));
            let ankle = add(side("ankle", left), Some(knee), Vec3::new(0.0, 0.1 * y, 0.08));
            add(side("toe", left), Some(ankle), Vec3::new(0.13, 0.1 * y, 0.02));
        }
        animate(joints)
    }

    /// Two seconds of smooth motion on every joint plus a walking root.
    fn animate(joints: Vec<Joint>) -> Motion {
        let n = joints.len();
        let frames = 60;
        let mut local_rotations = Vec::with_capacity(frames * n);
        let mut local_translations = Vec::with_capacity(frames * n);
        for f in 0..frames {
            let t = f as f32 / 30.0;
            for (j, joint) in joints.iter().enumerate() {
                let phase = t * 3.0 + j as f32;
                let axis = Vec3::new(phase.sin(), (1.3 * phase).cos(), 0.5).normalize();
                // Spine joints bend less each, as in a real back.
                let lower = joint.name.to_ascii_lowercase();
                let spine = ["spine", "chest", "abdomen"].iter().any(|s| lower.contains(s));
                let amplitude = if spine { 0.12 } else { 0.35 };
                local_rotations.push(Quat::from_axis_angle(axis, amplitude * (2.0 * t + j as f32).sin()));
                let moving = if joint.parent.is_none() { Vec3::new(1.2 * t, 0.0, 0.0) } else { Vec3::ZERO };
                local_translations.push(joint.offset_in_parent_m + moving);
            }
        }
        Motion { joints, frame_time_secs: 1.0 / 30.0, frame_count: frames, local_rotations, local_translations }
    }

    /// Max distance between retargeted joints and the scaled source points, after the vertical re-grounding.
    fn max_error(source: &Motion) -> (String, f32) {
        let mapping = detect(source).unwrap();
        let out = retarget(source, &mapping).unwrap();
        let targets = source_targets(source, &mapping).unwrap();
        let fk = out.world_positions();
        let shift = fk[0] - targets[0];
        let error = fk
            .iter()
            .zip(&targets)
            .enumerate()
            .filter(|(i, _)| !matches!(mapping.points[i % JOINT_COUNT], SourcePoint::Between { .. }))
            .map(|(_, (a, b))| (*a - *b - shift).length())
            .fold(0.0, f32::max);
        (mapping.rig, error)
    }

    #[test]
    fn names_normalise_to_side_and_core() {
        assert_eq!(name_key("mixamorig:LeftUpLeg"), (Some(Side::Left), "upleg".into()));
        assert_eq!(name_key("upper_arm.L"), (Some(Side::Left), "upperarm".into()));
        assert_eq!(name_key("CC_Base_R_Forearm"), (Some(Side::Right), "forearm".into()));
        assert_eq!(name_key("clavicle_l"), (Some(Side::Left), "clavicle".into()));
        assert_eq!(name_key("lShldr"), (Some(Side::Left), "shldr".into()));
        assert_eq!(name_key("rtibia"), (Some(Side::Right), "tibia".into()));
        assert_eq!(name_key("lowerback"), (None, "lowerback".into()));
        assert_eq!(name_key("Toes_L"), (Some(Side::Left), "toes".into()));
        assert_eq!(name_key("thigh_twist_01_l"), (Some(Side::Left), "thightwist01".into()));
    }

    #[test]
    fn mixamo_rig_is_followed() {
        let m = rig(
            "mixamorig:Hips",
            &["mixamorig:Spine", "mixamorig:Spine1", "mixamorig:Spine2"],
            "mixamorig:Neck",
            "mixamorig:Head",
            |role, left| {
                let s = if left { "Left" } else { "Right" };
                let part = match role {
                    "collar" => "Shoulder",
                    "shoulder" => "Arm",
                    "elbow" => "ForeArm",
                    "wrist" => "Hand",
                    "hip" => "UpLeg",
                    "knee" => "Leg",
                    "ankle" => "Foot",
                    _ => "ToeBase",
                };
                format!("mixamorig:{s}{part}")
            },
        );
        let (name, error) = max_error(&m);
        assert_eq!(name, "mixamo");
        assert!(error < 0.03, "max error {error}");
    }

    #[test]
    fn rigify_rig_is_followed() {
        let m = rig("hips", &["spine", "chest"], "neck", "head", |role, left| {
            let part = match role {
                "collar" => "shoulder",
                "shoulder" => "upper_arm",
                "elbow" => "forearm",
                "wrist" => "hand",
                "hip" => "thigh",
                "knee" => "shin",
                "ankle" => "foot",
                _ => "toe",
            };
            format!("{part}.{}", if left { "L" } else { "R" })
        });
        let (name, error) = max_error(&m);
        assert_eq!(name, "rigify");
        assert!(error < 0.03, "max error {error}");
    }

    #[test]
    fn unreal_rig_is_followed() {
        let m = rig(
            "pelvis",
            &["spine_01", "spine_02", "spine_03", "spine_04", "spine_05"],
            "neck_01",
            "head",
            |role, left| {
                let part = match role {
                    "collar" => "clavicle",
                    "shoulder" => "upperarm",
                    "elbow" => "lowerarm",
                    "wrist" => "hand",
                    "hip" => "thigh",
                    "knee" => "calf",
                    "ankle" => "foot",
                    _ => "ball",
                };
                format!("{part}_{}", if left { "l" } else { "r" })
            },
        );
        let mapping = detect(&m).unwrap();
        assert_eq!(mapping.source_joints(C::LeftElbow), ["lowerarm_l"]);
        assert_eq!(mapping.source_joints(C::RightCollar), ["clavicle_r"]);
        let (name, error) = max_error(&m);
        assert_eq!(name, "unreal");
        assert!(error < 0.03, "max error {error}");
        // Scaled to the canonical height, standing on the floor.
        let out = retarget(&m, &mapping).unwrap();
        let canonical = with_canonical_proportions(&out);
        let p = canonical.world_positions();
        assert_eq!(canonical.joints, skeleton::canonical_joints());
        let p = &p;
        let lowest = (0..canonical.frame_count)
            .flat_map(|f| skeleton::FOOT_JOINTS.iter().map(move |j| p[f * JOINT_COUNT + j.index()].z))
            .fold(f32::INFINITY, f32::min);
        assert!(lowest > -0.05 && lowest < 0.01, "lowest foot {lowest}");
    }

    #[test]
    fn missing_toes_are_synthesised() {
        let m = rig("hip", &["abdomen", "chest"], "neck", "head", |role, left| {
            let part = match role {
                "collar" => "Collar",
                "shoulder" => "Shldr",
                "elbow" => "ForeArm",
                "wrist" => "Hand",
                "hip" => "Thigh",
                "knee" => "Shin",
                "ankle" => "Foot",
                _ => "Eye",
            };
            format!("{}{part}", if left { "l" } else { "r" })
        });
        let mapping = detect(&m).unwrap();
        assert!(matches!(mapping.points[C::LeftFoot.index()], SourcePoint::Fixed { .. }));
        let (_, error) = max_error(&m);
        assert!(error < 0.03, "max error {error}");
    }

    #[test]
    fn unknown_rig_lists_missing_joints() {
        let m = rig("a", &["b"], "c", "d", |role, left| format!("{role}{}", if left { "A" } else { "B" }));
        match detect(&m) {
            Err(RetargetError::Unmapped(missing)) => {
                assert!(missing.contains(&"neck".to_string()) && missing.contains(&"left_knee".to_string()));
                assert!(missing.contains(&"right_wrist".to_string()), "{missing:?}");
            }
            other => panic!("expected an unmapped-joints error, got {other:?}"),
        }
    }

    #[test]
    fn bad_input_gives_errors_not_panics() {
        let mut m = rig("pelvis", &["spine_01"], "neck_01", "head", |role, left| {
            let part = match role {
                "collar" => "clavicle",
                "shoulder" => "upperarm",
                "elbow" => "lowerarm",
                "wrist" => "hand",
                "hip" => "thigh",
                "knee" => "calf",
                "ankle" => "foot",
                _ => "ball",
            };
            format!("{part}_{}", if left { "l" } else { "r" })
        });
        let mapping = detect(&m).unwrap();
        // A frame where every joint collapses onto the root: a sane (finite) result.
        let n = m.joint_count();
        for j in 1..n {
            m.local_translations[5 * n + j] = Vec3::ZERO;
        }
        let out = retarget(&m, &mapping).unwrap();
        assert!(out.local_rotations.iter().all(|q| q.is_finite()));
        m.local_rotations[7 * n + 1] = Quat::from_xyzw(f32::NAN, 0.0, 0.0, 1.0);
        assert_eq!(retarget(&m, &mapping), Err(RetargetError::NonFinite(7)));
        let mut other = m.clone();
        other.joints[0].name = "renamed".into();
        assert_eq!(retarget(&other, &mapping), Err(RetargetError::MappingMismatch));
        let mut flat = m.clone();
        for j in &mut flat.joints {
            j.offset_in_parent_m = Vec3::ZERO;
        }
        assert!(matches!(detect(&flat), Err(RetargetError::Degenerate(_))));
        assert_eq!(retarget(&m.slice(0, 0), &mapping), Err(RetargetError::NoFrames));
    }

    #[test]
    fn degenerate_two_bone_chains_keep_the_pole() {
        let (start, end, pole) = (Vec3::ZERO, Vec3::new(0.0, 0.0, -0.5), Vec3::new(0.1, 0.0, -0.4));
        // A zero-length shin made the reach range empty (min > max: a panic natively, a trap in WASM).
        for (l1, l2) in [(0.45, 0.0), (0.0, 0.45), (1e-7, 0.0), (f32::NAN, 0.4), (f32::INFINITY, 0.4), (9e30, 9e30)] {
            assert_eq!(spine_knee(start, end, pole, l1, l2), pole, "{l1} {l2}");
        }
        assert_eq!(spine_knee(Vec3::NAN, end, pole, 0.4, 0.4), pole);
        let knee = spine_knee(start, end, pole, 0.4, 0.4);
        assert!((knee.length() - 0.4).abs() < 1e-4 && (knee - end).length() > 0.39, "{knee}");
    }
}
