//! The determinism guarantee (TESTING.md): on one build, the same model, initial pose, plan and seed give
//! byte-identical output; another seed gives another motion. Native and WASM builds are not bit-identical
//! (float paths differ), so nothing here compares across builds.

use comet::engine::{Engine, EngineConfig};
use comet::features::PoseState;
use comet::feedback::Reference;
use comet::generate::{self, Plan};
use comet::gmm::Gmm;
use comet::model::Model;
use comet::skeleton::JOINT_COUNT;
use glam::{Quat, Vec3};

fn model_dir() -> std::path::PathBuf {
    std::env::var_os("COMET_MODEL_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models"))
}

/// The committed model with its walking reference when present, else an untrained one (still seeded).
fn engine(seed: u64) -> Engine {
    let dir = model_dir();
    let start = PoseState::from_local(&[Quat::IDENTITY; JOINT_COUNT], Vec3::new(0.0, 0.0, 0.93), None, 30.0);
    let loaded = std::fs::read(dir.join("comet.onnx"))
        .ok()
        .zip(std::fs::read_to_string(dir.join("comet.json")).ok())
        .and_then(|(onnx, meta)| Model::load(&onnx, &meta).ok());
    let reference = std::fs::read_to_string(dir.join("rgf-walk-gmm.json"))
        .ok()
        .and_then(|t| Gmm::from_json(&t).ok())
        .map(Reference::Mixture);
    let config = EngineConfig { seed, ..EngineConfig::default() };
    match loaded {
        Some(model) => Engine::new(model, start, config, reference).expect("engine"),
        None => {
            eprintln!("no model in {}: determinism checked on an untrained model", dir.display());
            Engine::new(Model::untrained(3), start, config, None).expect("engine")
        }
    }
}

/// The generated clip as the bytes `comet generate -o` writes, plus the raw bits of every transform.
fn generate_bytes(seed: u64) -> (String, Vec<u32>) {
    let mut engine = engine(seed);
    let plan = Plan::RandomPelvisGoals { every_secs: 1.5, min_m: 1.0, max_m: 3.0, seed };
    let (motion, _) = generate::run(&mut engine, &plan, 150, None);
    let bits = motion
        .local_rotations
        .iter()
        .flat_map(|q| q.to_array())
        .chain(motion.local_translations.iter().flat_map(|t| t.to_array()))
        .map(f32::to_bits)
        .collect();
    (comet::bvh::write(&motion, &comet::bvh::ExportOptions::default()), bits)
}

#[test]
fn the_same_seed_gives_byte_identical_output() {
    let (text_a, bits_a) = generate_bytes(11);
    let (text_b, bits_b) = generate_bytes(11);
    assert!(bits_a == bits_b, "two runs with seed 11 differ");
    assert_eq!(text_a, text_b);
    let (_, bits_c) = generate_bytes(12);
    assert!(bits_a != bits_c, "seeds 11 and 12 gave the same motion: the seed is not used");
}
