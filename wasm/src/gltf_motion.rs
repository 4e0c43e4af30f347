//! glTF 2.0 binary (GLB) export of a motion: one node per joint and one animation (per-joint rotation
//! channels, the root's translation), Y-up metres as glTF requires.
//!
//! The crate's Z-up data is written unchanged under a top node that rotates Z-up into Y-up, so every joint's
//! local transform in the file equals the crate's `parent_from_joint`.

use glam::{Quat, Vec3};
use serde_json::{json, Value};

use crate::motion::Motion;

const GLB_MAGIC: u32 = 0x4654_6C67; // "glTF"
const GLB_VERSION: u32 = 2;
const CHUNK_JSON: u32 = 0x4E4F_534A; // "JSON"
const CHUNK_BIN: u32 = 0x004E_4942; // "BIN\0"
const FLOAT: u32 = 5126;

/// Name of the top node that turns the crate's Z-up into glTF's Y-up.
pub const ROOT_NODE_NAME: &str = "zup_to_yup";

/// Writes `motion` as a GLB file: nodes `[zup_to_yup, joint 0, joint 1, …]`, one animation named `motion`.
/// A motion without frames gets the rest pose and no animation.
pub fn write_glb(motion: &Motion, animation_name: &str) -> Vec<u8> {
    let n = motion.joint_count();
    let frames = motion.frame_count.min(motion.local_rotations.len().checked_div(n).unwrap_or(0));
    let frames = frames.min(motion.local_translations.len().checked_div(n).unwrap_or(0));

    let mut bin: Vec<u8> = Vec::new();
    let mut views: Vec<Value> = Vec::new();
    let mut accessors: Vec<Value> = Vec::new();
    // Appends one tightly packed float view + accessor; returns the accessor index.
    let mut push = |floats: &[f32], kind: &str, count: usize, min_max: Option<(f32, f32)>| -> usize {
        let offset = bin.len();
        for v in floats {
            bin.extend_from_slice(&v.to_le_bytes());
        }
        views.push(json!({ "buffer": 0, "byteOffset": offset, "byteLength": floats.len() * 4 }));
        let mut accessor =
            json!({ "bufferView": views.len() - 1, "componentType": FLOAT, "count": count, "type": kind });
        if let Some((lo, hi)) = min_max {
            accessor["min"] = json!([lo]);
            accessor["max"] = json!([hi]);
        }
        accessors.push(accessor);
        accessors.len() - 1
    };

    // Node 0 rotates Z-up into Y-up (−90° about X maps +Z to +Y); joint j is node j + 1.
    let zup_to_yup = Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2);
    let mut nodes = vec![json!({ "name": ROOT_NODE_NAME, "rotation": zup_to_yup.to_array(), "children": [] })];
    let first_rotations: &[Quat] = if frames > 0 { motion.frame_rotations(0) } else { &[] };
    let first_translations: &[Vec3] = if frames > 0 { motion.frame_translations(0) } else { &[] };
    for (j, joint) in motion.joints.iter().enumerate() {
        let translation = first_translations.get(j).copied().unwrap_or(joint.offset_in_parent_m);
        let rotation = first_rotations.get(j).copied().unwrap_or(Quat::IDENTITY);
        nodes.push(json!({
            "name": joint.name,
            "translation": translation.to_array(),
            "rotation": rotation.normalize().to_array(),
        }));
    }
    for (j, joint) in motion.joints.iter().enumerate() {
        let parent_node = joint.parent.map_or(0, |p| p + 1);
        if let Some(node) = nodes.get_mut(parent_node) {
            match node.get_mut("children").and_then(Value::as_array_mut) {
                Some(list) => list.push(json!(j + 1)),
                None => node["children"] = json!([j + 1]),
            }
        }
    }

    let mut animations = Vec::new();
    if frames > 0 {
        let dt = motion.frame_time_secs;
        let times: Vec<f32> = (0..frames).map(|f| f as f32 * dt).collect();
        let time_accessor = push(&times, "SCALAR", frames, Some((0.0, (frames - 1) as f32 * dt)));
        let mut samplers = Vec::new();
        let mut channels = Vec::new();
        let mut floats = Vec::with_capacity(frames * 4);
        for j in 0..n {
            floats.clear();
            for f in 0..frames {
                floats.extend_from_slice(&motion.local_rotations[f * n + j].normalize().to_array());
            }
            let output = push(&floats, "VEC4", frames, None);
            samplers.push(json!({ "input": time_accessor, "output": output, "interpolation": "LINEAR" }));
            channels.push(json!({ "sampler": samplers.len() - 1, "target": { "node": j + 1, "path": "rotation" } }));
            // Roots (and any joint whose translation is animated) get a translation channel.
            let first = motion.local_translations[j];
            let moves = (0..frames).any(|f| motion.local_translations[f * n + j].distance(first) > 1e-6);
            if motion.joints[j].parent.is_none() || moves {
                floats.clear();
                for f in 0..frames {
                    floats.extend_from_slice(&motion.local_translations[f * n + j].to_array());
                }
                let output = push(&floats, "VEC3", frames, None);
                samplers.push(json!({ "input": time_accessor, "output": output, "interpolation": "LINEAR" }));
                channels
                    .push(json!({ "sampler": samplers.len() - 1, "target": { "node": j + 1, "path": "translation" } }));
            }
        }
        animations.push(json!({ "name": animation_name, "samplers": samplers, "channels": channels }));
    }

    let mut document = json!({
        "asset": { "version": "2.0", "generator": "comet" },
        "scene": 0,
        "scenes": [{ "nodes": [0] }],
        "nodes": nodes,
    });
    if !bin.is_empty() {
        document["buffers"] = json!([{ "byteLength": bin.len() }]);
        document["bufferViews"] = json!(views);
        document["accessors"] = json!(accessors);
    }
    if !animations.is_empty() {
        document["animations"] = json!(animations);
    }
    let mut json_bytes = document.to_string().into_bytes();
    while json_bytes.len() % 4 != 0 {
        json_bytes.push(b' ');
    }
    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    let bin_chunk = if bin.is_empty() { 0 } else { 8 + bin.len() };
    let total = 12 + 8 + json_bytes.len() + bin_chunk;
    let mut out = Vec::with_capacity(total);
    for word in [GLB_MAGIC, GLB_VERSION, total as u32, json_bytes.len() as u32, CHUNK_JSON] {
        out.extend_from_slice(&word.to_le_bytes());
    }
    out.extend_from_slice(&json_bytes);
    if !bin.is_empty() {
        out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
        out.extend_from_slice(&CHUNK_BIN.to_le_bytes());
        out.extend_from_slice(&bin);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton;

    fn u32_at(bytes: &[u8], at: usize) -> u32 {
        u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap())
    }

    fn walking(frames: usize) -> Motion {
        let mut m = skeleton::empty_motion(30.0);
        let offsets = skeleton::rest_offsets_m();
        for f in 0..frames {
            let mut r = [Quat::IDENTITY; skeleton::JOINT_COUNT];
            r[4] = Quat::from_rotation_y(0.3 * f as f32);
            m.local_rotations.extend_from_slice(&r);
            m.local_translations.push(Vec3::new(0.05 * f as f32, 0.0, 0.93));
            m.local_translations.extend_from_slice(&offsets[1..]);
            m.frame_count += 1;
        }
        m
    }

    #[test]
    fn glb_chunks_accessors_and_keys_read_back() {
        let m = walking(10);
        let glb = write_glb(&m, "motion");
        assert_eq!(u32_at(&glb, 0), GLB_MAGIC);
        assert_eq!(u32_at(&glb, 4), 2);
        assert_eq!(u32_at(&glb, 8) as usize, glb.len());
        let json_len = u32_at(&glb, 12) as usize;
        assert_eq!(u32_at(&glb, 16), CHUNK_JSON);
        let doc: Value = serde_json::from_slice(&glb[20..20 + json_len]).unwrap();
        let bin_at = 20 + json_len;
        let bin_len = u32_at(&glb, bin_at) as usize;
        assert_eq!(u32_at(&glb, bin_at + 4), CHUNK_BIN);
        let bin = &glb[bin_at + 8..bin_at + 8 + bin_len];
        assert_eq!(doc["buffers"][0]["byteLength"].as_u64().unwrap() as usize, bin_len);
        assert_eq!(doc["nodes"].as_array().unwrap().len(), skeleton::JOINT_COUNT + 1);
        assert_eq!(doc["nodes"][0]["children"], json!([1]));
        // 22 rotation channels + the pelvis translation.
        let channels = doc["animations"][0]["channels"].as_array().unwrap();
        assert_eq!(channels.len(), skeleton::JOINT_COUNT + 1);
        // Every accessor fits in its view and the view in the buffer.
        for a in doc["accessors"].as_array().unwrap() {
            assert_eq!(a["count"], 10);
            let view = &doc["bufferViews"][a["bufferView"].as_u64().unwrap() as usize];
            let width = match a["type"].as_str().unwrap() {
                "SCALAR" => 1,
                "VEC3" => 3,
                "VEC4" => 4,
                t => panic!("{t}"),
            };
            assert_eq!(view["byteLength"].as_u64().unwrap(), 10 * width * 4);
            assert!(view["byteOffset"].as_u64().unwrap() + view["byteLength"].as_u64().unwrap() <= bin_len as u64);
        }
        // The left knee's rotation at frame 3 is the one we wrote.
        let knee = channels.iter().find(|c| c["target"]["node"] == 5 && c["target"]["path"] == "rotation").unwrap();
        let sampler = &doc["animations"][0]["samplers"][knee["sampler"].as_u64().unwrap() as usize];
        let accessor = &doc["accessors"][sampler["output"].as_u64().unwrap() as usize];
        let view = &doc["bufferViews"][accessor["bufferView"].as_u64().unwrap() as usize];
        let at = view["byteOffset"].as_u64().unwrap() as usize + 3 * 16;
        let q: Vec<f32> =
            (0..4).map(|i| f32::from_le_bytes(bin[at + 4 * i..at + 4 * i + 4].try_into().unwrap())).collect();
        let expected = Quat::from_rotation_y(0.9).to_array();
        for (a, b) in q.iter().zip(expected) {
            assert!((a - b).abs() < 1e-6);
        }
    }

    #[test]
    fn an_empty_motion_is_a_valid_rest_pose_file() {
        let glb = write_glb(&skeleton::empty_motion(30.0), "motion");
        assert_eq!(u32_at(&glb, 8) as usize, glb.len());
        let json_len = u32_at(&glb, 12) as usize;
        assert_eq!(glb.len(), 20 + json_len);
        let doc: Value = serde_json::from_slice(&glb[20..]).unwrap();
        assert!(doc.get("animations").is_none());
    }
}
