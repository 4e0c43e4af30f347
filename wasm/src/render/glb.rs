//! Characters as glTF 2.0 binaries: our GLB writer (JSON chunk + BIN chunk, one skinned mesh) and the loader
//! that brings any skinned GLB whose joints map onto the canonical rig into canonical space.
//!
//! glTF is Y-up with the character facing +Z (its left on +X); the crate is Z-up facing +X (left +Y), so
//! `canonical = (z, x, y)` of glTF. Joint names map by the canonical names (`pelvis`, `left_hip`, …) or
//! Mixamo's (`mixamorig:Hips`, any `prefix:`), see [`canonical_joint_for_name`]. Skin joints without a
//! canonical twin (fingers, toe ends, extra spine bones) hand their weights to their nearest mapped ancestor.

use glam::{Mat3, Mat4, Quat, Vec3};
use serde_json::json;
use thiserror::Error;

use crate::render::character::{SkinnedMesh, INFLUENCES};
use crate::skeleton::{rest_offsets_m, CanonicalJoint, JOINT_COUNT, JOINT_NAMES, PARENTS};

/// More than this many vertices is not a character for a browser demo.
pub const MAX_VERTICES: usize = 500_000;

#[derive(Debug, Error, PartialEq)]
pub enum CharacterError {
    #[error("not a readable glTF binary: {0}")]
    Parse(String),
    #[error("the file has no skin: a character needs a mesh rigged to a skeleton")]
    NoSkin,
    #[error("buffer data is not inside the file: export a single self-contained .glb")]
    ExternalBuffer,
    #[error(
        "skeleton joints missing: {0} (name the skin's joints like the canonical rig, e.g. `left_hip`, or \
         Mixamo's, e.g. `mixamorig:LeftUpLeg`)"
    )]
    MissingJoints(String),
    #[error("the skinned mesh has no {0}")]
    MissingAttribute(&'static str),
    #[error("the mesh is too large: {0} vertices (at most {MAX_VERTICES})")]
    TooLarge(usize),
    #[error("invalid mesh data: {0}")]
    Invalid(&'static str),
}

/// glTF axes from canonical axes, and back.
fn canonical_from_gltf() -> Mat3 {
    Mat3::from_cols(Vec3::Y, Vec3::Z, Vec3::X)
}

/// Mixamo's joint names (after any `prefix:`) for each canonical joint, in canonical order.
const MIXAMO_NAMES: [&str; JOINT_COUNT] = [
    "Hips",
    "LeftUpLeg",
    "RightUpLeg",
    "Spine",
    "LeftLeg",
    "RightLeg",
    "Spine1",
    "LeftFoot",
    "RightFoot",
    "Spine2",
    "LeftToeBase",
    "RightToeBase",
    "Neck",
    "LeftShoulder",
    "RightShoulder",
    "Head",
    "LeftArm",
    "RightArm",
    "LeftForeArm",
    "RightForeArm",
    "LeftHand",
    "RightHand",
];

/// The canonical joint a node name stands for: a canonical name, or a Mixamo name with any `prefix:`.
pub fn canonical_joint_for_name(name: &str) -> Option<CanonicalJoint> {
    CanonicalJoint::from_name(name).or_else(|| {
        let bare = name.rsplit(':').next().unwrap_or(name);
        MIXAMO_NAMES.iter().position(|n| *n == bare).map(|i| CanonicalJoint::ALL[i])
    })
}

// ----------------------------------------------------------------------------------------------------------
// Writer

const GLB_MAGIC: u32 = 0x4654_6C67;
const CHUNK_JSON: u32 = 0x4E4F_534A;
const CHUNK_BIN: u32 = 0x004E_4942;
const FLOAT: u32 = 5126;
const UNSIGNED_BYTE: u32 = 5121;
const UNSIGNED_SHORT: u32 = 5123;
const UNSIGNED_INT: u32 = 5125;
const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;

struct BinBuilder {
    bytes: Vec<u8>,
    views: Vec<serde_json::Value>,
}

impl BinBuilder {
    /// Appends 4-byte-aligned data as a new buffer view and returns its index.
    fn push(&mut self, data: &[u8], target: Option<u32>) -> usize {
        while self.bytes.len() % 4 != 0 {
            self.bytes.push(0);
        }
        let mut view = json!({ "buffer": 0, "byteOffset": self.bytes.len(), "byteLength": data.len() });
        if let Some(t) = target {
            view["target"] = json!(t);
        }
        self.bytes.extend_from_slice(data);
        self.views.push(view);
        self.views.len() - 1
    }
}

fn f32_bytes(values: impl IntoIterator<Item = f32>) -> Vec<u8> {
    values.into_iter().flat_map(f32::to_le_bytes).collect()
}

/// A GLB of `mesh` (canonical space) with one node per canonical joint, named exactly like the rig, in glTF
/// axes. The joints' bind transforms are `joint_from_bind⁻¹`.
pub fn write_glb(mesh: &SkinnedMesh, mesh_name: &str) -> Vec<u8> {
    let c = Mat4::from_mat3(canonical_from_gltf());
    let c_inv = c.inverse();
    let global_in_gltf: Vec<Mat4> = mesh.joint_from_bind.iter().map(|m| c_inv * m.inverse() * c).collect();
    let mut bin = BinBuilder { bytes: Vec::new(), views: Vec::new() };
    let to_gltf = |v: Vec3| canonical_from_gltf().transpose() * v;

    let positions: Vec<Vec3> = mesh.positions_in_bind.iter().map(|&p| to_gltf(p)).collect();
    let (min, max) = positions.iter().fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &p| (lo.min(p), hi.max(p)));
    let v_pos = bin.push(&f32_bytes(positions.iter().flat_map(|p| p.to_array())), Some(ARRAY_BUFFER));
    let v_nrm =
        bin.push(&f32_bytes(mesh.normals_in_bind.iter().flat_map(|&n| to_gltf(n).to_array())), Some(ARRAY_BUFFER));
    let v_col = bin.push(&f32_bytes(mesh.colours.iter().flatten().copied()), Some(ARRAY_BUFFER));
    let v_jnt = bin.push(&mesh.joints.iter().flatten().copied().collect::<Vec<u8>>(), Some(ARRAY_BUFFER));
    let v_wgt = bin.push(&f32_bytes(mesh.weights.iter().flatten().copied()), Some(ARRAY_BUFFER));
    let wide_indices = mesh.vertex_count() > usize::from(u16::MAX);
    let index_bytes: Vec<u8> = if wide_indices {
        mesh.indices.iter().flat_map(|i| i.to_le_bytes()).collect()
    } else {
        mesh.indices.iter().flat_map(|&i| (i as u16).to_le_bytes()).collect()
    };
    let v_idx = bin.push(&index_bytes, Some(ELEMENT_ARRAY_BUFFER));
    let v_ibm = bin.push(&f32_bytes(global_in_gltf.iter().flat_map(|g| g.inverse().to_cols_array())), None);

    let n = mesh.vertex_count();
    let accessors = json!([
        { "bufferView": v_pos, "componentType": FLOAT, "count": n, "type": "VEC3",
          "min": min.to_array(), "max": max.to_array() },
        { "bufferView": v_nrm, "componentType": FLOAT, "count": n, "type": "VEC3" },
        { "bufferView": v_col, "componentType": FLOAT, "count": n, "type": "VEC3" },
        { "bufferView": v_jnt, "componentType": UNSIGNED_BYTE, "count": n, "type": "VEC4" },
        { "bufferView": v_wgt, "componentType": FLOAT, "count": n, "type": "VEC4" },
        { "bufferView": v_idx, "componentType": if wide_indices { UNSIGNED_INT } else { UNSIGNED_SHORT },
          "count": mesh.indices.len(), "type": "SCALAR" },
        { "bufferView": v_ibm, "componentType": FLOAT, "count": JOINT_COUNT, "type": "MAT4" },
    ]);

    let mut nodes: Vec<serde_json::Value> = (0..JOINT_COUNT)
        .map(|j| {
            let parent_global = PARENTS[j].map_or(Mat4::IDENTITY, |p| global_in_gltf[p]);
            let (_, rotation, translation) =
                (parent_global.inverse() * global_in_gltf[j]).to_scale_rotation_translation();
            let children: Vec<usize> = (0..JOINT_COUNT).filter(|&k| PARENTS[k] == Some(j)).collect();
            let mut node = json!({ "name": JOINT_NAMES[j], "translation": translation.to_array(),
                                   "rotation": rotation.normalize().to_array() });
            if !children.is_empty() {
                node["children"] = json!(children);
            }
            node
        })
        .collect();
    nodes.push(json!({ "name": mesh_name, "mesh": 0, "skin": 0 }));

    let document = json!({
        "asset": { "version": "2.0", "generator": "comet make_character" },
        "scene": 0,
        "scenes": [{ "nodes": [0, JOINT_COUNT] }],
        "nodes": nodes,
        "skins": [{ "name": "canonical", "joints": (0..JOINT_COUNT).collect::<Vec<_>>(),
                    "inverseBindMatrices": 6, "skeleton": 0 }],
        "meshes": [{ "name": mesh_name, "primitives": [{
            "attributes": { "POSITION": 0, "NORMAL": 1, "COLOR_0": 2, "JOINTS_0": 3, "WEIGHTS_0": 4 },
            "indices": 5, "material": 0 }] }],
        "materials": [{ "name": "matte", "pbrMetallicRoughness":
            { "baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.7 } }],
        "accessors": accessors,
        "bufferViews": bin.views,
        "buffers": [{ "byteLength": bin.bytes.len() }],
    });

    let mut json_bytes = document.to_string().into_bytes();
    while json_bytes.len() % 4 != 0 {
        json_bytes.push(b' ');
    }
    let mut bin_bytes = bin.bytes;
    while bin_bytes.len() % 4 != 0 {
        bin_bytes.push(0);
    }
    let total = 12 + 8 + json_bytes.len() + 8 + bin_bytes.len();
    let mut out = Vec::with_capacity(total);
    for word in [GLB_MAGIC, 2, total as u32, json_bytes.len() as u32, CHUNK_JSON] {
        out.extend_from_slice(&word.to_le_bytes());
    }
    out.extend_from_slice(&json_bytes);
    out.extend_from_slice(&(bin_bytes.len() as u32).to_le_bytes());
    out.extend_from_slice(&CHUNK_BIN.to_le_bytes());
    out.extend_from_slice(&bin_bytes);
    out
}

// ----------------------------------------------------------------------------------------------------------
// Loader

/// Each canonical joint's main child, whose direction aligns a bind pose with the canonical T-pose.
fn main_child(j: usize) -> Option<usize> {
    use CanonicalJoint as J;
    let child = match CanonicalJoint::ALL.get(j).copied()? {
        J::Pelvis => J::Spine1,
        J::Spine3 => J::Neck,
        J::LeftFoot | J::RightFoot | J::Head | J::LeftWrist | J::RightWrist => return None,
        _ => return PARENTS.iter().position(|p| *p == Some(j)).map(|c| c),
    };
    Some(child.index())
}

/// Bone lengths along pelvis → head and left hip → ankle, a pose-independent size.
fn chain_length(joint_positions: &[Vec3; JOINT_COUNT]) -> f32 {
    use CanonicalJoint as J;
    let chain = [J::Pelvis, J::Spine1, J::Spine2, J::Spine3, J::Neck, J::Head];
    let leg = [J::LeftHip, J::LeftKnee, J::LeftAnkle];
    let len = |c: &[J]| {
        c.windows(2).map(|w| (joint_positions[w[1].index()] - joint_positions[w[0].index()]).length()).sum::<f32>()
    };
    len(&chain) + len(&leg)
}

/// Loads the first skin of a GLB and every mesh primitive skinned with it, into canonical space: scaled to the
/// canonical size and with each bone's bind direction turned onto the canonical T-pose.
pub fn load_glb(bytes: &[u8]) -> Result<SkinnedMesh, CharacterError> {
    let gltf = gltf::Gltf::from_slice(bytes).map_err(|e| CharacterError::Parse(e.to_string()))?;
    let blob = gltf.blob.as_deref();
    let buffer_data = |buffer: gltf::Buffer<'_>| match buffer.source() {
        gltf::buffer::Source::Bin => blob,
        gltf::buffer::Source::Uri(_) => None,
    };
    let document = &gltf.document;
    let skin = document.skins().next().ok_or(CharacterError::NoSkin)?;

    // Node parents and global (bind) transforms, as the file's default pose.
    let node_count = document.nodes().len();
    let mut parent: Vec<Option<usize>> = vec![None; node_count];
    for node in document.nodes() {
        for child in node.children() {
            if let Some(slot) = parent.get_mut(child.index()) {
                *slot = Some(node.index());
            }
        }
    }
    let local: Vec<Mat4> = document.nodes().map(|n| Mat4::from_cols_array_2d(&n.transform().matrix())).collect();
    let global = |mut i: usize| {
        let mut m = Mat4::IDENTITY;
        // A cycle cannot pass glTF validation, but a bound keeps a bad file from hanging us.
        for _ in 0..node_count {
            m = local[i] * m;
            match parent[i] {
                Some(p) => i = p,
                None => break,
            }
        }
        m
    };

    // Canonical joint of each skin joint; unmapped joints inherit their nearest mapped ancestor's.
    let skin_nodes: Vec<usize> = skin.joints().map(|n| n.index()).collect();
    let mut node_to_canonical: Vec<Option<usize>> = vec![None; node_count];
    let mut canonical_node: [Option<usize>; JOINT_COUNT] = [None; JOINT_COUNT];
    for &node in &skin_nodes {
        let name = document.nodes().nth(node).and_then(|n| n.name().map(str::to_owned)).unwrap_or_default();
        if let Some(j) = canonical_joint_for_name(&name) {
            if canonical_node[j.index()].is_none() {
                canonical_node[j.index()] = Some(node);
                node_to_canonical[node] = Some(j.index());
            }
        }
    }
    let missing: Vec<&str> =
        (0..JOINT_COUNT).filter(|&j| canonical_node[j].is_none()).map(|j| JOINT_NAMES[j]).collect();
    if !missing.is_empty() {
        return Err(CharacterError::MissingJoints(missing.join(", ")));
    }
    let skin_to_canonical: Vec<u8> = skin_nodes
        .iter()
        .map(|&node| {
            let mut i = node;
            for _ in 0..node_count {
                if let Some(j) = node_to_canonical[i] {
                    return j as u8;
                }
                match parent[i] {
                    Some(p) => i = p,
                    None => break,
                }
            }
            0
        })
        .collect();

    // Bind-world from mesh space per skin joint: global · inverse bind (the identity for most exporters).
    let reader = skin.reader(buffer_data);
    let inverse_binds: Vec<Mat4> = match reader.read_inverse_bind_matrices() {
        Some(iter) => iter.map(|m| Mat4::from_cols_array_2d(&m)).collect(),
        None => vec![Mat4::IDENTITY; skin_nodes.len()],
    };
    if inverse_binds.len() < skin_nodes.len() {
        return Err(CharacterError::Invalid("fewer inverse bind matrices than joints"));
    }
    let world_from_mesh: Vec<Mat4> = skin_nodes.iter().zip(&inverse_binds).map(|(&n, ibm)| global(n) * *ibm).collect();

    // Canonical joint positions at bind, before scaling.
    let c = canonical_from_gltf();
    let mut bind_joints = [Vec3::ZERO; JOINT_COUNT];
    for (j, node) in canonical_node.iter().enumerate() {
        bind_joints[j] = c * global(node.unwrap_or(0)).w_axis.truncate();
    }
    let user_size = chain_length(&bind_joints);
    if !(user_size.is_finite() && user_size > 1e-6) {
        return Err(CharacterError::Invalid("the skeleton has no extent"));
    }
    let rest = crate::render::scene::rest_pose();
    let scale = chain_length(&rest.positions_in_world) / user_size;
    for p in bind_joints.iter_mut() {
        *p *= scale;
    }

    let mut mesh = SkinnedMesh {
        positions_in_bind: Vec::new(),
        normals_in_bind: Vec::new(),
        colours: Vec::new(),
        joints: Vec::new(),
        weights: Vec::new(),
        indices: Vec::new(),
        joint_from_bind: [Mat4::IDENTITY; JOINT_COUNT],
    };
    let rest_offsets = rest_offsets_m();
    let mut align = [Quat::IDENTITY; JOINT_COUNT];
    for j in 0..JOINT_COUNT {
        align[j] = match main_child(j) {
            Some(child) => match (bind_joints[child] - bind_joints[j]).try_normalize() {
                Some(bind_dir) => Quat::from_rotation_arc(bind_dir, rest_offsets[child].normalize()),
                None => Quat::IDENTITY,
            },
            None => PARENTS[j].map_or(Quat::IDENTITY, |p| align[p]),
        };
        mesh.joint_from_bind[j] = Mat4::from_quat(align[j]) * Mat4::from_translation(-bind_joints[j]);
    }

    for node in document.nodes() {
        let (Some(m), Some(s)) = (node.mesh(), node.skin()) else { continue };
        if s.index() != skin.index() {
            continue;
        }
        for primitive in m.primitives() {
            if primitive.mode() != gltf::mesh::Mode::Triangles {
                continue;
            }
            append_primitive(&mut mesh, &primitive, buffer_data, &world_from_mesh, &skin_to_canonical, scale)?;
        }
    }
    if mesh.indices.is_empty() {
        return Err(CharacterError::MissingAttribute("triangles skinned to its skeleton"));
    }
    Ok(mesh)
}

fn append_primitive<'a, 's, F>(
    mesh: &mut SkinnedMesh,
    primitive: &'a gltf::Primitive<'a>,
    buffer_data: F,
    world_from_mesh: &[Mat4],
    skin_to_canonical: &[u8],
    scale: f32,
) -> Result<(), CharacterError>
where
    F: Clone + Fn(gltf::Buffer<'a>) -> Option<&'s [u8]>,
{
    let reader = primitive.reader(buffer_data);
    if primitive.get(&gltf::Semantic::Positions).is_some_and(|a| a.view().is_some_and(|v| reader_missing(&v))) {
        return Err(CharacterError::ExternalBuffer);
    }
    let positions: Vec<[f32; 3]> =
        reader.read_positions().ok_or(CharacterError::MissingAttribute("POSITION"))?.collect();
    let n = positions.len();
    let base = mesh.positions_in_bind.len();
    if base + n > MAX_VERTICES {
        return Err(CharacterError::TooLarge(base + n));
    }
    let normals: Vec<[f32; 3]> = match reader.read_normals() {
        Some(it) => it.collect(),
        None => vec![[0.0, 0.0, 0.0]; n],
    };
    let joints: Vec<[u16; 4]> =
        reader.read_joints(0).ok_or(CharacterError::MissingAttribute("JOINTS_0"))?.into_u16().collect();
    let weights: Vec<[f32; 4]> =
        reader.read_weights(0).ok_or(CharacterError::MissingAttribute("WEIGHTS_0"))?.into_f32().collect();
    let base_colour = primitive.material().pbr_metallic_roughness().base_color_factor();
    let colours: Vec<[f32; 3]> = match reader.read_colors(0) {
        Some(it) => it.into_rgb_f32().collect(),
        None => vec![[1.0; 3]; n],
    };
    if normals.len() != n || joints.len() != n || weights.len() != n || colours.len() != n {
        return Err(CharacterError::Invalid("vertex attributes of different lengths"));
    }
    let c = canonical_from_gltf();
    for i in 0..n {
        let mut bind_from_mesh = Mat4::ZERO;
        let mut merged: [(u8, f32); INFLUENCES * 2] = [(0, 0.0); INFLUENCES * 2];
        let mut used = 0;
        for (&joint, &w) in joints[i].iter().zip(&weights[i]) {
            if !(w.is_finite() && w > 0.0) {
                continue;
            }
            let k = usize::from(joint);
            let (Some(m), Some(&canon)) = (world_from_mesh.get(k), skin_to_canonical.get(k)) else {
                return Err(CharacterError::Invalid("a vertex refers to a joint the skin lacks"));
            };
            bind_from_mesh += *m * w;
            match merged[..used].iter_mut().find(|(j, _)| *j == canon) {
                Some(slot) => slot.1 += w,
                None => {
                    merged[used] = (canon, w);
                    used += 1;
                }
            }
        }
        let total: f32 = merged[..used].iter().map(|(_, w)| w).sum();
        if used == 0 || total <= 0.0 {
            // Unweighted vertices follow the pelvis rather than vanish.
            bind_from_mesh = world_from_mesh.first().copied().unwrap_or(Mat4::IDENTITY);
            merged[0] = (0, 1.0);
            used = 1;
        } else {
            bind_from_mesh *= 1.0 / total;
        }
        merged[..used].sort_by(|a, b| b.1.total_cmp(&a.1));
        let kept = &merged[..used.min(INFLUENCES)];
        let kept_total: f32 = kept.iter().map(|(_, w)| w).sum();
        let mut j4 = [0u8; INFLUENCES];
        let mut w4 = [0f32; INFLUENCES];
        for (slot, (j, w)) in kept.iter().enumerate() {
            j4[slot] = *j;
            w4[slot] = w / kept_total;
        }
        let p = c * bind_from_mesh.transform_point3(Vec3::from_array(positions[i])) * scale;
        let normal = (c * bind_from_mesh.transform_vector3(Vec3::from_array(normals[i]))).try_normalize();
        mesh.positions_in_bind.push(p);
        mesh.normals_in_bind.push(normal.unwrap_or(Vec3::Z));
        let [r, g, b] = colours[i];
        mesh.colours.push([r * base_colour[0], g * base_colour[1], b * base_colour[2]]);
        mesh.joints.push(j4);
        mesh.weights.push(w4);
    }
    let first_index = mesh.indices.len();
    match reader.read_indices() {
        Some(it) => mesh.indices.extend(it.into_u32().map(|i| i + base as u32)),
        None => mesh.indices.extend((0..n as u32).map(|i| i + base as u32)),
    }
    mesh.indices.truncate(first_index + (mesh.indices.len() - first_index) / 3 * 3);
    if mesh.indices[first_index..].iter().any(|&i| i as usize >= base + n) {
        return Err(CharacterError::Invalid("an index points past the vertices"));
    }
    // Files without normals get smooth ones from their triangles.
    if normals.iter().all(|n| *n == [0.0; 3]) {
        recompute_normals(mesh, base, first_index);
    }
    Ok(())
}

fn reader_missing(view: &gltf::buffer::View<'_>) -> bool {
    matches!(view.buffer().source(), gltf::buffer::Source::Uri(_))
}

fn recompute_normals(mesh: &mut SkinnedMesh, first_vertex: usize, first_index: usize) {
    let mut acc = vec![Vec3::ZERO; mesh.positions_in_bind.len() - first_vertex];
    for tri in mesh.indices[first_index..].chunks_exact(3) {
        let [a, b, c] = [tri[0], tri[1], tri[2]].map(|i| i as usize);
        let p = &mesh.positions_in_bind;
        let face = (p[b] - p[a]).cross(p[c] - p[a]);
        for i in [a, b, c] {
            acc[i - first_vertex] += face;
        }
    }
    for (n, a) in mesh.normals_in_bind[first_vertex..].iter_mut().zip(acc) {
        *n = a.try_normalize().unwrap_or(Vec3::Z);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::character::{mannequin, skin_point, skinning_matrices};
    use crate::render::scene::rest_pose;

    /// Rewrites the JSON chunk of a GLB.
    fn edit_json(glb: &[u8], edit: impl FnOnce(&mut serde_json::Value)) -> Vec<u8> {
        let json_len = u32::from_le_bytes([glb[12], glb[13], glb[14], glb[15]]) as usize;
        let mut doc: serde_json::Value = serde_json::from_slice(&glb[20..20 + json_len]).expect("json");
        edit(&mut doc);
        let mut json = doc.to_string().into_bytes();
        while json.len() % 4 != 0 {
            json.push(b' ');
        }
        let bin = &glb[20 + json_len..];
        let mut out = Vec::new();
        for word in [GLB_MAGIC, 2, (12 + 8 + json.len() + bin.len()) as u32, json.len() as u32, CHUNK_JSON] {
            out.extend_from_slice(&word.to_le_bytes());
        }
        out.extend_from_slice(&json);
        out.extend_from_slice(bin);
        out
    }

    fn rest_positions(mesh: &SkinnedMesh) -> Vec<Vec3> {
        let mut m = [Mat4::IDENTITY; JOINT_COUNT];
        skinning_matrices(&mut m, &rest_pose(), &mesh.joint_from_bind);
        (0..mesh.vertex_count())
            .map(|i| skin_point(&m, mesh.joints[i], mesh.weights[i], mesh.positions_in_bind[i]))
            .collect()
    }

    #[test]
    fn names_map_from_canonical_and_mixamo() {
        assert_eq!(canonical_joint_for_name("left_hip"), Some(CanonicalJoint::LeftHip));
        assert_eq!(canonical_joint_for_name("mixamorig:LeftUpLeg"), Some(CanonicalJoint::LeftHip));
        assert_eq!(canonical_joint_for_name("mixamorig7:Spine2"), Some(CanonicalJoint::Spine3));
        assert_eq!(canonical_joint_for_name("RightHand"), Some(CanonicalJoint::RightWrist));
        assert_eq!(canonical_joint_for_name("mixamorig:LeftHandIndex1"), None);
    }

    #[test]
    fn glb_header_and_chunks_are_aligned() {
        let glb = write_glb(&mannequin(), "m");
        assert_eq!(&glb[0..4], b"glTF");
        assert_eq!(u32::from_le_bytes([glb[8], glb[9], glb[10], glb[11]]) as usize, glb.len());
        assert_eq!(glb.len() % 4, 0);
        let json_len = u32::from_le_bytes([glb[12], glb[13], glb[14], glb[15]]) as usize;
        assert_eq!(json_len % 4, 0);
        assert_eq!(&glb[20 + json_len + 4..20 + json_len + 8], b"BIN\0");
    }

    #[test]
    fn a_scaled_mixamo_named_rig_loads_at_canonical_size() {
        let original = mannequin();
        let glb = edit_json(&write_glb(&original, "m"), |doc| {
            for (j, node) in doc["nodes"].as_array_mut().expect("nodes").iter_mut().take(JOINT_COUNT).enumerate() {
                node["name"] = json!(format!("mixamorig:{}", MIXAMO_NAMES[j]));
            }
            // An armature node scaling the whole rig, as centimetre exports do.
            let nodes = doc["nodes"].as_array_mut().expect("nodes");
            nodes.push(json!({ "name": "Armature", "scale": [3.0, 3.0, 3.0], "children": [0] }));
            doc["scenes"][0]["nodes"] = json!([nodes.len() - 1, JOINT_COUNT]);
        });
        let loaded = load_glb(&glb).expect("load");
        for (a, b) in loaded.positions_in_bind.iter().zip(&original.positions_in_bind) {
            assert!((*a - *b).length() < 1e-4, "{a} vs {b}");
        }
    }

    #[test]
    fn an_a_pose_bind_is_turned_onto_the_t_pose() {
        let original = mannequin();
        // Lower the left arm by 40° at the shoulder in the file's pose: an A-pose bind.
        let down = Quat::from_rotation_z(-40f32.to_radians()); // glTF: +X is left, so −Z rotation lowers it.
        let glb = edit_json(&write_glb(&original, "m"), |doc| {
            doc["nodes"][CanonicalJoint::LeftShoulder.index()]["rotation"] = json!(down.to_array());
        });
        let loaded = load_glb(&glb).expect("load");
        let lowered_wrist = loaded.positions_in_bind[original.vertex_count() - 1];
        let rest = rest_positions(&loaded);
        let mut checked = 0;
        for i in 0..original.vertex_count() {
            let on_hand = original.joints[i].iter().zip(original.weights[i]).all(|(&j, w)| {
                w == 0.0 || j == CanonicalJoint::LeftWrist as u8 || j == CanonicalJoint::LeftElbow as u8
            });
            if on_hand {
                assert!((rest[i] - original.positions_in_bind[i]).length() < 1e-4, "vertex {i}");
                checked += 1;
            }
        }
        assert!(checked > 100, "{checked} forearm and hand vertices");
        assert!(lowered_wrist.is_finite());
        // The bind really was lowered: some left-arm vertex sits well below its T-pose height.
        let dropped = loaded.positions_in_bind.iter().zip(&original.positions_in_bind).any(|(a, b)| b.z - a.z > 0.2);
        assert!(dropped);
    }

    #[test]
    fn a_missing_joint_is_named() {
        let glb = edit_json(&write_glb(&mannequin(), "m"), |doc| {
            doc["nodes"][CanonicalJoint::RightWrist.index()]["name"] = json!("prop");
        });
        assert_eq!(load_glb(&glb), Err(CharacterError::MissingJoints("right_wrist".into())));
    }
}
