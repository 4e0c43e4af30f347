//! ASF/AMC import: an Acclaim skeleton (ASF) and its motion frames (AMC), as in HDM05 and the raw CMU database.
//!
//! Conventions (CMU / Acclaim documentation): each bone's `direction` and `axis` are given in the global frame
//! of the rest pose. With `C` the bone's axis rotation and `M` the rotation of its AMC dofs, the bone turns by
//! `C * M * C^-1` in a frame that is world-aligned at rest, and the bone vector is `direction * length` in that
//! frame. A [`Motion`] joint sits at the *start* of each bone (the root, then one joint per bone, then one
//! `<bone>_end` joint at the tip of every leaf bone), so `lfemur` is the hip, `ltibia` the knee, `lfoot` the
//! ankle and `ltoes` the ball of the foot. Lengths: `:units length L` means one unit is `1/L` inch; angles
//! follow `:units angle deg|rad` (the AMC's own `:DEGREES`/`:RADIANS` wins for the frames). The Y-up data
//! becomes Z-up metres at parse time.
//!
//! Both readers stay inside the input budget ([`crate::limits`]): bones, dofs, tokens per line, frames and
//! magnitudes are checked before anything is stored, and an AMC frame must give every bone that has dofs.
// User data reaches this module: a panic here is a bug (TESTING.md, "No panics on user data").
#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used, clippy::panic))]

use std::collections::HashMap;

use glam::{Quat, Vec3};
use thiserror::Error;

use crate::limits::{self, BudgetError};
use crate::motion::{zup_from_yup, Joint, Motion};

/// HDM05 and CMU AMC files are sampled at 120 Hz; the AMC format does not record it.
pub const AMC_DEFAULT_FPS: f32 = 120.0;

const METRES_PER_INCH: f32 = 0.0254;

#[derive(Debug, Error, PartialEq)]
pub enum AsfError {
    #[error("ASF line {line}: {message}")]
    Asf { line: usize, message: String },
    #[error("AMC line {line}: {message}")]
    Amc { line: usize, message: String },
    #[error("ASF has no {0} section")]
    MissingSection(&'static str),
    #[error("AMC has no frames")]
    NoFrames,
    #[error("frame rate {0} is not positive and finite")]
    BadFps(f32),
    #[error("{file} line {line}: {source} (input budget)")]
    OverBudget { file: &'static str, line: usize, source: BudgetError },
}

/// Most whitespace-separated tokens on one ASF line (a hierarchy line names a parent and its children).
const MAX_TOKENS_PER_LINE: usize = limits::MAX_JOINTS + 1;
/// Most dofs of one bone or of the root: each of tx ty tz rx ry rz l at most once.
const MAX_DOFS_PER_BONE: usize = 7;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Dof {
    Tx,
    Ty,
    Tz,
    Rx,
    Ry,
    Rz,
    /// Bone-length change; read and ignored (no file here animates it).
    L,
}

impl Dof {
    fn parse(token: &str) -> Option<Dof> {
        match token.to_ascii_lowercase().as_str() {
            "tx" => Some(Dof::Tx),
            "ty" => Some(Dof::Ty),
            "tz" => Some(Dof::Tz),
            "rx" => Some(Dof::Rx),
            "ry" => Some(Dof::Ry),
            "rz" => Some(Dof::Rz),
            "l" => Some(Dof::L),
            _ => None,
        }
    }
}

/// One ASF bone, already in Z-up metres and radians.
#[derive(Clone, Debug, PartialEq)]
pub struct AsfBone {
    pub name: String,
    /// Bone vector `direction * length` in the world-aligned rest frame, metres.
    pub vector_m: Vec3,
    /// `C`: the bone's local axes in the world frame.
    pub world_from_axis: Quat,
    /// Euler axis order of `axis` and of the dof rotation, first-applied first (0 = X, 1 = Y, 2 = Z).
    order: [usize; 3],
    dofs: Vec<Dof>,
    parent: Option<usize>,
}

/// A parsed ASF skeleton.
#[derive(Clone, Debug, PartialEq)]
pub struct AsfSkeleton {
    pub bones: Vec<AsfBone>,
    /// Metres per ASF length unit.
    pub metres_per_unit: f32,
    angles_in_degrees: bool,
    root_dofs: Vec<Dof>,
    root_order: [usize; 3],
    world_from_root_axis: Quat,
}

fn asf_err(line: usize, message: impl Into<String>) -> AsfError {
    AsfError::Asf { line, message: message.into() }
}

fn amc_err(line: usize, message: impl Into<String>) -> AsfError {
    AsfError::Amc { line, message: message.into() }
}

/// A token for a message: control characters escaped, cut to a printable length.
fn quoted(token: &str) -> String {
    format!("\"{}\"", limits::printable(token, 40))
}

/// A finite number within [`limits::MAX_ABS_VALUE`] (a root translation of 3e38 would turn into zeros and
/// infinities in the conversion to metres).
fn bounded(token: &str) -> Option<f32> {
    token.parse::<f32>().ok().filter(|v| v.is_finite() && v.abs() <= limits::MAX_ABS_VALUE)
}

fn number(token: &str, line: usize) -> Result<f32, AsfError> {
    bounded(token).ok_or_else(|| {
        asf_err(
            line,
            format!("expected a number of magnitude at most {}, found {}", limits::MAX_ABS_VALUE, quoted(token)),
        )
    })
}

/// The dofs listed on a line: known names, none twice.
fn dof_list(tokens: &[&str], line: usize, what: &str) -> Result<Vec<Dof>, AsfError> {
    if tokens.len() > MAX_DOFS_PER_BONE {
        return Err(asf_err(
            line,
            format!("{what} lists {} dofs, at most {MAX_DOFS_PER_BONE} are allowed", tokens.len()),
        ));
    }
    let mut dofs = Vec::with_capacity(tokens.len());
    for t in tokens {
        let dof = Dof::parse(t).ok_or_else(|| asf_err(line, format!("unknown {what} dof {}", quoted(t))))?;
        if dofs.contains(&dof) {
            return Err(asf_err(line, format!("{what} dof {} listed twice", quoted(t))));
        }
        dofs.push(dof);
    }
    Ok(dofs)
}

fn vec3(tokens: &[&str], line: usize) -> Result<Vec3, AsfError> {
    if tokens.len() < 3 {
        return Err(asf_err(line, "expected three numbers"));
    }
    Ok(Vec3::new(number(tokens[0], line)?, number(tokens[1], line)?, number(tokens[2], line)?))
}

fn axis_order(token: &str, line: usize) -> Result<[usize; 3], AsfError> {
    let mut order = [0usize; 3];
    let bytes = token.as_bytes();
    if bytes.len() != 3 {
        return Err(asf_err(line, format!("bad axis order {}", quoted(token))));
    }
    for (slot, b) in order.iter_mut().zip(bytes) {
        *slot = match b.to_ascii_uppercase() {
            b'X' => 0,
            b'Y' => 1,
            b'Z' => 2,
            _ => return Err(asf_err(line, format!("bad axis order {}", quoted(token)))),
        };
    }
    let mut seen = order;
    seen.sort_unstable();
    if seen != [0, 1, 2] {
        return Err(asf_err(line, format!("bad axis order {}", quoted(token))));
    }
    Ok(order)
}

/// Rotation applying the per-axis angles (radians, indexed X, Y, Z) in `order`, first-listed first.
fn euler(order: [usize; 3], angles_rad: [f32; 3]) -> Quat {
    let mut q = Quat::IDENTITY;
    for &axis in &order {
        let r = match axis {
            0 => Quat::from_rotation_x(angles_rad[0]),
            1 => Quat::from_rotation_y(angles_rad[1]),
            _ => Quat::from_rotation_z(angles_rad[2]),
        };
        q = r * q;
    }
    q
}

fn to_rad(v: f32, degrees: bool) -> f32 {
    if degrees {
        v.to_radians()
    } else {
        v
    }
}

/// Converts a world rotation of the Y-up file into the crate's Z-up frame.
fn zup_rotation(q: Quat) -> Quat {
    let c = zup_from_yup();
    (c * q * c.conjugate()).normalize()
}

#[derive(Default)]
struct BoneDraft {
    name: Option<String>,
    direction: Option<Vec3>,
    length: Option<f32>,
    axis: Option<(Vec3, [usize; 3])>,
    dofs: Vec<Dof>,
    line: usize,
}

/// Parses an ASF skeleton.
pub fn parse_asf(text: &str) -> Result<AsfSkeleton, AsfError> {
    limits::check_file_bytes(text.len()).map_err(|source| AsfError::OverBudget { file: "ASF", line: 1, source })?;
    let mut length_scale = 1.0f32;
    let mut angles_in_degrees = true;
    let mut root_dofs = Vec::new();
    let mut root_order = [0, 1, 2];
    let mut root_axis_order = [0, 1, 2];
    let mut root_orientation = Vec3::ZERO;
    let mut drafts: Vec<BoneDraft> = Vec::new();
    // Borrowed from the text; at most one child entry per bone (more would be a bone with two parents).
    let mut hierarchy: Vec<(&str, Vec<&str>, usize)> = Vec::new();
    let mut hierarchy_children = 0usize;
    let mut section = String::new();
    let mut current: Option<BoneDraft> = None;
    let mut saw_bonedata = false;
    let mut saw_hierarchy = false;

    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let content = raw.split('#').next().unwrap_or("").trim();
        if content.is_empty() {
            continue;
        }
        let tokens: Vec<&str> = content.split_whitespace().take(MAX_TOKENS_PER_LINE + 1).collect();
        if tokens.len() > MAX_TOKENS_PER_LINE {
            return Err(asf_err(line, format!("more than {MAX_TOKENS_PER_LINE} values on one line")));
        }
        let Some(&key) = tokens.first() else { continue };
        if let Some(name) = key.strip_prefix(':') {
            section = name.to_ascii_lowercase();
            saw_bonedata |= section == "bonedata";
            saw_hierarchy |= section == "hierarchy";
            if current.is_some() {
                return Err(asf_err(line, "bone block not closed with `end`"));
            }
            continue;
        }
        let rest = &tokens[1..];
        match section.as_str() {
            "units" => match key.to_ascii_lowercase().as_str() {
                "length" => {
                    let v = number(rest.first().copied().unwrap_or(""), line)?;
                    // Beyond 1e-6..1e6 the unit would scale bones past what `f32` kinematics keep finite.
                    if !(1e-6..=1e6).contains(&v) {
                        return Err(asf_err(line, format!("length unit must be between 1e-6 and 1e6, found {v}")));
                    }
                    length_scale = v;
                }
                "angle" => {
                    angles_in_degrees = match rest.first().map(|s| s.to_ascii_lowercase()) {
                        Some(s) if s.starts_with("deg") => true,
                        Some(s) if s.starts_with("rad") => false,
                        _ => return Err(asf_err(line, "angle unit must be deg or rad")),
                    }
                }
                _ => {}
            },
            "root" => match key.to_ascii_lowercase().as_str() {
                "order" => {
                    root_dofs = dof_list(rest, line, "root")?;
                    let rotation_axes: Vec<usize> = root_dofs
                        .iter()
                        .filter_map(|d| match d {
                            Dof::Rx => Some(0),
                            Dof::Ry => Some(1),
                            Dof::Rz => Some(2),
                            _ => None,
                        })
                        .collect();
                    if let [a, b, c] = rotation_axes[..] {
                        root_order = [a, b, c];
                        let mut s = root_order;
                        s.sort_unstable();
                        if s != [0, 1, 2] {
                            return Err(asf_err(line, "root order repeats a rotation axis"));
                        }
                    }
                }
                "axis" => root_axis_order = axis_order(rest.first().copied().unwrap_or(""), line)?,
                "orientation" => root_orientation = vec3(rest, line)?,
                _ => {}
            },
            "bonedata" => match key.to_ascii_lowercase().as_str() {
                "begin" => {
                    if current.is_some() {
                        return Err(asf_err(line, "`begin` inside a bone block"));
                    }
                    // The root, every bone and a tip per leaf become joints: at most 2 × bones + 1.
                    limits::check_joints(2 * (drafts.len() + 1) + 1).map_err(|source| AsfError::OverBudget {
                        file: "ASF",
                        line,
                        source,
                    })?;
                    current = Some(BoneDraft { line, ..Default::default() });
                }
                "end" => {
                    let Some(d) = current.take() else {
                        return Err(asf_err(line, "`end` without `begin`"));
                    };
                    drafts.push(d);
                }
                k => {
                    let Some(d) = current.as_mut() else {
                        return Err(asf_err(line, format!("{} outside a bone block", quoted(k))));
                    };
                    match k {
                        "name" => d.name = rest.first().map(|s| s.to_string()),
                        "direction" => d.direction = Some(vec3(rest, line)?),
                        "length" => d.length = Some(number(rest.first().copied().unwrap_or(""), line)?),
                        "axis" => {
                            let angles = vec3(rest, line)?;
                            let order = axis_order(rest.get(3).copied().unwrap_or("XYZ"), line)?;
                            d.axis = Some((angles, order));
                        }
                        "dof" => d.dofs = dof_list(rest, line, "bone")?,
                        // limits, bodymass, cofmass, id and the limit continuation lines carry nothing for FK.
                        _ => {}
                    }
                }
            },
            "hierarchy" => {
                let k = key.to_ascii_lowercase();
                if k == "begin" || k == "end" {
                    continue;
                }
                hierarchy_children += rest.len();
                if hierarchy_children > limits::MAX_JOINTS || hierarchy.len() > 2 * limits::MAX_JOINTS {
                    return Err(AsfError::OverBudget { file: "ASF", line, source: BudgetError::Joints });
                }
                hierarchy.push((key, rest.to_vec(), line));
            }
            _ => {}
        }
    }
    if current.is_some() {
        return Err(asf_err(text.lines().count(), "file ends inside a bone block"));
    }
    if !saw_bonedata {
        return Err(AsfError::MissingSection(":bonedata"));
    }
    if !saw_hierarchy {
        return Err(AsfError::MissingSection(":hierarchy"));
    }

    let metres_per_unit = METRES_PER_INCH / length_scale;
    let to_zup = zup_from_yup();
    // Bones by name, still in file order.
    let mut by_name: HashMap<String, usize> = HashMap::new();
    let mut file_bones = Vec::with_capacity(drafts.len());
    let mut bone_lines = Vec::with_capacity(drafts.len());
    for d in drafts {
        let name = d.name.ok_or_else(|| asf_err(d.line, "bone without a name"))?;
        if name == "root" || by_name.contains_key(&name) {
            return Err(asf_err(d.line, format!("duplicate bone {}", quoted(&name))));
        }
        let direction =
            d.direction.ok_or_else(|| asf_err(d.line, format!("bone {} has no direction", quoted(&name))))?;
        let length = d.length.ok_or_else(|| asf_err(d.line, format!("bone {} has no length", quoted(&name))))?;
        bone_lines.push(d.line);
        let (angles, order) = d.axis.unwrap_or((Vec3::ZERO, [0, 1, 2]));
        let direction = direction.try_normalize().unwrap_or(Vec3::ZERO);
        let angles_rad = [
            to_rad(angles.x, angles_in_degrees),
            to_rad(angles.y, angles_in_degrees),
            to_rad(angles.z, angles_in_degrees),
        ];
        by_name.insert(name.clone(), file_bones.len());
        file_bones.push(AsfBone {
            name,
            vector_m: to_zup * (direction * length * metres_per_unit),
            world_from_axis: zup_rotation(euler(order, angles_rad)),
            order,
            dofs: d.dofs,
            parent: None,
        });
    }
    // Parents from the hierarchy (usize::MAX marks the root as parent).
    let mut parent_of: Vec<Option<usize>> = vec![None; file_bones.len()];
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); file_bones.len() + 1];
    for (parent, kids, line) in &hierarchy {
        let p = if *parent == "root" {
            file_bones.len()
        } else {
            *by_name.get(*parent).ok_or_else(|| asf_err(*line, format!("unknown bone {}", quoted(parent))))?
        };
        for kid in kids {
            let c = *by_name.get(*kid).ok_or_else(|| asf_err(*line, format!("unknown bone {}", quoted(kid))))?;
            if parent_of[c].is_some() {
                return Err(asf_err(*line, format!("bone {} has two parents", quoted(kid))));
            }
            parent_of[c] = Some(p);
            children[p].push(c);
        }
    }
    // Parents-first order by a walk from the root; a cycle or a detached bone never gets visited. Each bone has
    // at most one parent, so each is pushed at most once and the walk is linear.
    let mut order = Vec::with_capacity(file_bones.len());
    let mut visited = vec![false; file_bones.len()];
    let mut stack: Vec<usize> = children[file_bones.len()].iter().rev().copied().collect();
    while let Some(b) = stack.pop() {
        if std::mem::replace(&mut visited[b], true) {
            continue;
        }
        order.push(b);
        stack.extend(children[b].iter().rev().copied());
    }
    if let Some(missing) = visited.iter().position(|&v| !v) {
        let name = file_bones.get(missing).map(|b| quoted(&b.name)).unwrap_or_default();
        let line = bone_lines.get(missing).copied().unwrap_or(1);
        return Err(asf_err(line, format!("bone {name} is not connected to the root")));
    }
    let mut new_index = vec![0usize; file_bones.len()];
    for (new, &old) in order.iter().enumerate() {
        new_index[old] = new;
    }
    let mut bones = Vec::with_capacity(order.len());
    for &old in &order {
        let mut bone = file_bones[old].clone();
        bone.parent = match parent_of[old] {
            Some(p) if p == file_bones.len() => None,
            Some(p) => Some(new_index[p]),
            None => None,
        };
        bones.push(bone);
    }
    let root_angles = [
        to_rad(root_orientation.x, angles_in_degrees),
        to_rad(root_orientation.y, angles_in_degrees),
        to_rad(root_orientation.z, angles_in_degrees),
    ];
    Ok(AsfSkeleton {
        bones,
        metres_per_unit,
        angles_in_degrees,
        root_dofs,
        root_order,
        world_from_root_axis: zup_rotation(euler(root_axis_order, root_angles)),
    })
}

impl AsfSkeleton {
    /// The [`Motion`] hierarchy: `root`, one joint per bone (at the bone's start), one `<bone>_end` per leaf.
    pub fn joints(&self) -> Vec<Joint> {
        let mut joints = vec![Joint { name: "root".into(), parent: None, offset_in_parent_m: Vec3::ZERO }];
        let mut has_child = vec![false; self.bones.len()];
        for bone in &self.bones {
            if let Some(p) = bone.parent {
                has_child[p] = true;
            }
        }
        for bone in &self.bones {
            let (parent, offset) = match bone.parent {
                None => (0, Vec3::ZERO),
                Some(p) => (p + 1, self.bones[p].vector_m),
            };
            joints.push(Joint { name: bone.name.clone(), parent: Some(parent), offset_in_parent_m: offset });
        }
        for (b, bone) in self.bones.iter().enumerate() {
            if !has_child[b] {
                joints.push(Joint {
                    name: format!("{}_end", bone.name),
                    parent: Some(b + 1),
                    offset_in_parent_m: bone.vector_m,
                });
            }
        }
        joints
    }
}

/// Parses AMC frames for `skeleton` at `fps` (AMC does not store it; see [`AMC_DEFAULT_FPS`]).
pub fn parse_amc(skeleton: &AsfSkeleton, text: &str, fps: f32) -> Result<Motion, AsfError> {
    if !(fps.is_finite() && fps > 0.0) {
        return Err(AsfError::BadFps(fps));
    }
    let over = |line: usize| move |source| AsfError::OverBudget { file: "AMC", line, source };
    limits::check_file_bytes(text.len()).map_err(over(1))?;
    limits::check_frame_time(1.0 / fps).map_err(over(1))?;
    // Dof values per frame, laid out root first then bone by bone.
    let mut dof_start = Vec::with_capacity(skeleton.bones.len() + 1);
    let mut total = skeleton.root_dofs.len();
    for bone in &skeleton.bones {
        dof_start.push(total);
        total += bone.dofs.len();
    }
    limits::check_dofs(total).map_err(over(1))?;
    let joint_count = skeleton.joints().len();
    let index: HashMap<&str, usize> = skeleton.bones.iter().enumerate().map(|(i, b)| (b.name.as_str(), i)).collect();
    let mut degrees = skeleton.angles_in_degrees;
    let mut values: Vec<f32> = Vec::new();
    let mut frame_count = 0usize;
    // Which parts (root last) the current frame has given, and the line of its frame number: a frame that skips
    // a bone with dofs is truncated, not zero.
    let mut given = vec![false; skeleton.bones.len() + 1];
    let mut frame_line = 0usize;
    let check_complete = |given: &[bool], frame_line: usize| -> Result<(), AsfError> {
        let root_missing = !skeleton.root_dofs.is_empty() && !given[skeleton.bones.len()];
        let bone_missing = skeleton.bones.iter().zip(given).position(|(b, &g)| !b.dofs.is_empty() && !g);
        match (root_missing, bone_missing) {
            (false, None) => Ok(()),
            (true, _) => Err(amc_err(frame_line, "frame lacks the root's values (truncated?)")),
            (false, Some(b)) => {
                Err(amc_err(frame_line, format!("frame lacks bone {} (truncated?)", quoted(&skeleton.bones[b].name))))
            }
        }
    };
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let content = raw.split('#').next().unwrap_or("").trim();
        if content.is_empty() {
            continue;
        }
        if let Some(keyword) = content.strip_prefix(':') {
            match keyword.trim().to_ascii_uppercase().as_str() {
                "DEGREES" => degrees = true,
                "RADIANS" => degrees = false,
                _ => {}
            }
            continue;
        }
        let mut tokens = content.split_whitespace();
        let Some(first) = tokens.next() else { continue };
        if first.bytes().all(|b| b.is_ascii_digit()) {
            if frame_count > 0 {
                check_complete(&given, frame_line)?;
            }
            if let Some(extra) = tokens.next() {
                return Err(amc_err(line, format!("unexpected {} after the frame number", quoted(extra))));
            }
            limits::check_frames(frame_count + 1, joint_count).map_err(over(line))?;
            frame_count += 1;
            frame_line = line;
            given.fill(false);
            values.resize(frame_count * total, 0.0);
            continue;
        }
        if frame_count == 0 {
            return Err(amc_err(line, "bone data before the first frame number"));
        }
        let (start, dofs, part) = if first == "root" {
            (0, &skeleton.root_dofs, skeleton.bones.len())
        } else {
            let b = *index.get(first).ok_or_else(|| amc_err(line, format!("unknown bone {}", quoted(first))))?;
            (dof_start[b], &skeleton.bones[b].dofs, b)
        };
        if std::mem::replace(&mut given[part], true) {
            return Err(amc_err(line, format!("{} given twice in one frame", quoted(first))));
        }
        let base = (frame_count - 1) * total + start;
        let mut n = 0;
        for token in tokens {
            if n >= dofs.len() {
                return Err(amc_err(line, format!("{} has more than {} values", quoted(first), dofs.len())));
            }
            let Some(v) = bounded(token) else {
                return Err(amc_err(
                    line,
                    format!(
                        "expected a number of magnitude at most {}, found {}",
                        limits::MAX_ABS_VALUE,
                        quoted(token)
                    ),
                ));
            };
            values[base + n] = v;
            n += 1;
        }
        if n != dofs.len() {
            return Err(amc_err(line, format!("{} has {n} values, expected {}", quoted(first), dofs.len())));
        }
    }
    if frame_count == 0 {
        return Err(AsfError::NoFrames);
    }
    check_complete(&given, frame_line)?;
    limits::check_clip(frame_count, joint_count, 1.0 / fps).map_err(over(frame_line))?;

    let joints = skeleton.joints();
    let n = joints.len();
    let mut local_rotations = Vec::with_capacity(frame_count * n);
    let mut local_translations = Vec::with_capacity(frame_count * n);
    let to_zup = zup_from_yup();
    let root_c = skeleton.world_from_root_axis;
    for frame in 0..frame_count {
        let row = &values[frame * total..(frame + 1) * total];
        let (t, r) = dof_motion(&skeleton.root_dofs, &row[..skeleton.root_dofs.len()], skeleton.root_order, degrees);
        local_translations.push(to_zup * (t * skeleton.metres_per_unit));
        local_rotations.push((root_c * zup_rotation(r) * root_c.conjugate()).normalize());
        for (b, bone) in skeleton.bones.iter().enumerate() {
            let start = dof_start[b];
            let (t, r) = dof_motion(&bone.dofs, &row[start..start + bone.dofs.len()], bone.order, degrees);
            let c = bone.world_from_axis;
            // `C M C^-1`: the dof rotation happens about the bone's own axes.
            local_rotations.push((c * zup_rotation(r) * c.conjugate()).normalize());
            let offset = joints[b + 1].offset_in_parent_m;
            local_translations.push(offset + c * (to_zup * (t * skeleton.metres_per_unit)));
        }
        for joint in &joints[skeleton.bones.len() + 1..] {
            local_rotations.push(Quat::IDENTITY);
            local_translations.push(joint.offset_in_parent_m);
        }
    }
    Ok(Motion { joints, frame_time_secs: 1.0 / fps, frame_count, local_rotations, local_translations })
}

/// Translation (file units, file axes) and rotation (Y-up file frame) of one joint's dof values.
fn dof_motion(dofs: &[Dof], values: &[f32], order: [usize; 3], degrees: bool) -> (Vec3, Quat) {
    let mut t = Vec3::ZERO;
    let mut angles = [0.0f32; 3];
    for (dof, &v) in dofs.iter().zip(values) {
        match dof {
            Dof::Tx => t.x = v,
            Dof::Ty => t.y = v,
            Dof::Tz => t.z = v,
            Dof::Rx => angles[0] = to_rad(v, degrees),
            Dof::Ry => angles[1] = to_rad(v, degrees),
            Dof::Rz => angles[2] = to_rad(v, degrees),
            Dof::L => {}
        }
    }
    (t, euler(order, angles))
}

/// Imports an ASF/AMC pair (bytes as read from disk) into a Z-up, metre [`Motion`] at `fps`.
pub fn import(asf_bytes: &[u8], amc_bytes: &[u8], fps: f32) -> Result<Motion, AsfError> {
    limits::check_file_bytes(asf_bytes.len()).map_err(|source| AsfError::OverBudget {
        file: "ASF",
        line: 1,
        source,
    })?;
    limits::check_file_bytes(amc_bytes.len()).map_err(|source| AsfError::OverBudget {
        file: "AMC",
        line: 1,
        source,
    })?;
    let skeleton = parse_asf(&String::from_utf8_lossy(asf_bytes))?;
    parse_amc(&skeleton, &String::from_utf8_lossy(amc_bytes), fps)
}

#[cfg(test)]
mod tests {
    use super::*;

    // One unit = 1/0.45 inch; a leg straight down and an arm along +X whose axis is turned 90° about Z, so its
    // `rx` dof turns about the world Y axis.
    const ASF: &str = "\
# tiny test skeleton
:version 1.10
:name test
:units
  mass 1.0
  length 0.45
  angle deg
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name lfemur
     direction 0 -1 0
     length 10
     axis 0 0 0 XYZ
     dof rx ry rz
     limits (-160.0 20.0)
            (-70.0 70.0)
            (-60.0 70.0)
  end
  begin
     id 2
     name ltibia
     direction 0 -1 0
     length 5
     axis 0 0 0 XYZ
     dof rx
  end
  begin
     id 3
     name arm
     direction 1 0 0
     length 10
     axis 0 0 90 XYZ
     dof rx
  end
  begin
     id 4
     name hand
     direction 1 0 0
     length 5
     axis 0 0 0 XYZ
  end
:hierarchy
  begin
    root lfemur arm
    lfemur ltibia
    arm hand
  end
";

    const AMC: &str = "\
:FULLY-SPECIFIED
:DEGREES
1
root 0 20 0 0 0 0
lfemur 0 0 0
ltibia 0
arm 0
2
root 1 20 0 0 90 0
lfemur 90 0 0
ltibia 0
arm 90
";

    const UNIT_M: f32 = 0.0254 / 0.45;

    fn close(a: Vec3, b: Vec3) -> bool {
        (a - b).length() < 1e-4
    }

    #[test]
    fn parses_units_and_hierarchy() {
        let s = parse_asf(ASF).unwrap();
        assert!((s.metres_per_unit - 0.056444).abs() < 1e-5);
        let names: Vec<_> = s.joints().iter().map(|j| j.name.clone()).collect();
        assert_eq!(names, ["root", "lfemur", "ltibia", "arm", "hand", "ltibia_end", "hand_end"]);
    }

    #[test]
    fn rest_frame_is_zup_metres() {
        let m = import(ASF.as_bytes(), AMC.as_bytes(), AMC_DEFAULT_FPS).unwrap();
        assert_eq!(m.frame_count, 2);
        assert!((m.fps() - 120.0).abs() < 1e-3);
        let p = m.world_positions();
        let n = m.joint_count();
        let root = Vec3::new(0.0, 0.0, 20.0 * UNIT_M);
        assert!(close(p[0], root));
        // Knee 10 units below the hip, ankle 5 more; the hand starts 10 units along +X.
        assert!(close(p[2], root - Vec3::Z * 10.0 * UNIT_M));
        assert!(close(p[5], root - Vec3::Z * 15.0 * UNIT_M));
        assert!(close(p[4], root + Vec3::X * 10.0 * UNIT_M));
        assert_eq!(n, 7);
    }

    #[test]
    fn dofs_turn_about_the_bone_axis() {
        let m = import(ASF.as_bytes(), AMC.as_bytes(), AMC_DEFAULT_FPS).unwrap();
        let p = m.world_positions();
        let n = m.joint_count();
        let f = &p[n..];
        let root = Vec3::new(1.0 * UNIT_M, 0.0, 20.0 * UNIT_M);
        assert!(close(f[0], root));
        // Femur rx = 90 takes the file's −Y (down) to −Z; the root's Ry(90) then takes file −Z to −X, which
        // stays −X in Z-up.
        assert!(close(f[2], root - Vec3::X * 10.0 * UNIT_M), "knee {:?}", f[2]);
        // Arm: with C = Rz(90), C Rx(90) C^-1 turns about file +Y, taking the arm's +X to −Z; the root turn
        // takes that to −X.
        assert!(close(f[4], root - Vec3::X * 10.0 * UNIT_M), "hand {:?}", f[4]);
    }

    #[test]
    fn malformed_input_gives_errors_with_lines() {
        assert_eq!(parse_asf(""), Err(AsfError::MissingSection(":bonedata")));
        let bad_number = ASF.replace("length 10\n", "length ten\n");
        assert!(matches!(parse_asf(&bad_number), Err(AsfError::Asf { line: 18, .. })), "{:?}", parse_asf(&bad_number));
        let unknown = ASF.replace("arm hand", "arm foot");
        assert!(matches!(parse_asf(&unknown), Err(AsfError::Asf { .. })));
        let s = parse_asf(ASF).unwrap();
        assert!(matches!(parse_amc(&s, "1\nlfemur 1 2\n", 120.0), Err(AsfError::Amc { line: 2, .. })));
        assert!(matches!(parse_amc(&s, "1\nnose 1\n", 120.0), Err(AsfError::Amc { line: 2, .. })));
        assert!(matches!(parse_amc(&s, "root 1 2 3 4 5 6\n", 120.0), Err(AsfError::Amc { line: 1, .. })));
        assert!(matches!(parse_amc(&s, "1\nltibia nan\n", 120.0), Err(AsfError::Amc { .. })));
        assert_eq!(parse_amc(&s, ":DEGREES\n", 120.0), Err(AsfError::NoFrames));
        assert_eq!(parse_amc(&s, "1\n", 0.0), Err(AsfError::BadFps(0.0)));
    }

    #[test]
    fn truncated_and_garbage_files_never_panic() {
        for cut in 0..ASF.len() {
            if let Some(prefix) = ASF.get(..cut) {
                let _ = parse_asf(prefix);
            }
        }
        let s = parse_asf(ASF).unwrap();
        for cut in 0..AMC.len() {
            if let Some(prefix) = AMC.get(..cut) {
                let _ = parse_amc(&s, prefix, 120.0);
            }
        }
        let garbage: Vec<u8> = (0..4000u32).map(|i| (i.wrapping_mul(2654435761) >> 13) as u8).collect();
        assert!(import(&garbage, &garbage, 120.0).is_err());
        assert!(import(ASF.as_bytes(), &garbage, 120.0).is_err());
    }
}
