//! The committed character asset (`web/public/character.glb`) is what `make_character` writes today, loads
//! with the gltf crate onto the 22 canonical joints, and skins to itself at rest.

use std::path::PathBuf;

use comet::render::character::{mannequin, skin_point, skinning_matrices};
use comet::render::glb::{load_glb, write_glb, CharacterError};
use comet::render::scene::rest_pose;
use comet::skeleton::{JOINT_COUNT, JOINT_NAMES};
use glam::Mat4;

fn asset_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..").join("web").join("public").join("character.glb")
}

#[test]
fn committed_asset_is_up_to_date() {
    let committed =
        std::fs::read(asset_path()).expect("web/public/character.glb (run `cargo run --example make_character`)");
    let fresh = write_glb(&mannequin(), "mannequin");
    assert!(committed == fresh, "web/public/character.glb is stale: run `cargo run --example make_character`");
}

#[test]
fn committed_asset_has_the_canonical_skeleton() {
    let bytes = std::fs::read(asset_path()).expect("asset");
    let gltf = gltf::Gltf::from_slice(&bytes).expect("valid glTF");
    let skin = gltf.document.skins().next().expect("a skin");
    let names: Vec<String> = skin.joints().map(|n| n.name().unwrap_or_default().to_owned()).collect();
    assert_eq!(names.len(), JOINT_COUNT);
    assert_eq!(names, JOINT_NAMES.map(str::to_owned).to_vec());
    let mesh = gltf.document.meshes().next().expect("mesh");
    let primitive = mesh.primitives().next().expect("primitive");
    for semantic in ["POSITION", "NORMAL", "JOINTS_0", "WEIGHTS_0"] {
        assert!(primitive.attributes().any(|(s, _)| s.to_string() == semantic), "{semantic}");
    }
}

#[test]
fn committed_asset_loads_with_unit_weights_and_rests_in_place() {
    let bytes = std::fs::read(asset_path()).expect("asset");
    let mesh = load_glb(&bytes).expect("load");
    let original = mannequin();
    assert_eq!(mesh.vertex_count(), original.vertex_count());
    assert_eq!(mesh.indices, original.indices);
    for (w, j) in mesh.weights.iter().zip(&mesh.joints) {
        assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-5, "{w:?}");
        assert!(j.iter().all(|&j| usize::from(j) < JOINT_COUNT));
    }
    for (a, b) in mesh.positions_in_bind.iter().zip(&original.positions_in_bind) {
        assert!((*a - *b).length() < 1e-5, "{a} vs {b}");
    }
    let mut m = [Mat4::IDENTITY; JOINT_COUNT];
    skinning_matrices(&mut m, &rest_pose(), &mesh.joint_from_bind);
    for i in 0..mesh.vertex_count() {
        let p = skin_point(&m, mesh.joints[i], mesh.weights[i], mesh.positions_in_bind[i]);
        assert!((p - mesh.positions_in_bind[i]).length() < 1e-4);
    }
}

#[test]
fn garbage_and_unskinned_files_give_clear_errors() {
    assert!(matches!(load_glb(b"glTF garbage"), Err(CharacterError::Parse(_))));
    // A valid glTF without a skin.
    let json = br#"{"asset":{"version":"2.0"},"nodes":[{"name":"box"}],"scenes":[{"nodes":[0]}]}"#;
    assert_eq!(load_glb(json), Err(CharacterError::NoSkin));
}
