//! The pose update (models/FORMAT.md, "Update") as golden cases shared with the trainer: this test checks the
//! committed `models/goldens/update.json` against the Rust update; the trainer's pytest checks its torch update
//! against the same file. `COMET_WRITE_GOLDENS=1 cargo test --test update_golden` rewrites it.

use comet::features::{PoseState, DELTA_DIM, DELTA_ROT6D, POSE_DIM};
use comet::skeleton::JOINT_COUNT;
use glam::{EulerRot, Quat, Vec3};
use serde_json::{json, Value};

const FPS: f32 = 30.0;
const CASES: usize = 24;

/// A tiny deterministic generator (so the cases need no RNG dependency and never change).
struct Lcg(u64);
impl Lcg {
    fn next_f32(&mut self) -> f32 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }
}

fn case(rng: &mut Lcg, index: usize) -> (PoseState, [f32; DELTA_DIM]) {
    let mut local = [Quat::IDENTITY; JOINT_COUNT];
    for (j, q) in local.iter_mut().enumerate() {
        let spread = if j == 0 { 3.0 } else { 0.8 };
        *q = Quat::from_euler(EulerRot::ZXY, rng.next_f32() * spread, rng.next_f32() * 0.5, rng.next_f32() * 0.5);
    }
    let pelvis = Vec3::new(rng.next_f32() * 3.0, rng.next_f32() * 3.0, 0.9 + rng.next_f32() * 0.1);
    let previous = PoseState::from_local(&local, pelvis, None, FPS);
    let mut local_next = local;
    for q in local_next.iter_mut() {
        *q = Quat::from_euler(EulerRot::XYZ, rng.next_f32() * 0.05, rng.next_f32() * 0.05, rng.next_f32() * 0.05) * *q;
    }
    let state = PoseState::from_local(
        &local_next,
        pelvis + Vec3::new(0.03, 0.01, 0.0),
        Some(&previous.positions_in_world),
        FPS,
    );
    let mut delta = [0.0f32; DELTA_DIM];
    for (i, d) in delta.iter_mut().enumerate() {
        let scale = if i < DELTA_ROT6D { 0.04 } else { 0.03 };
        *d = rng.next_f32() * scale;
    }
    // A few cases push the 6D far from a rotation or turn sharply, so re-orthonormalisation and the yaw re-split
    // are exercised, not only the near-identity path.
    if index % 6 == 5 {
        for d in delta[DELTA_ROT6D..].iter_mut() {
            *d *= 10.0;
        }
        delta[2] = 0.5;
    }
    (state, delta)
}

fn floats(v: &Value) -> Vec<f32> {
    v.as_array().map(|a| a.iter().map(|x| x.as_f64().unwrap_or(f64::NAN) as f32).collect()).unwrap_or_default()
}

#[test]
fn update_matches_the_shared_goldens() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/goldens/update.json");
    let mut rng = Lcg(20261214);
    let mut cases = Vec::new();
    for i in 0..CASES {
        let (state, delta) = case(&mut rng, i);
        let mut next = state.clone();
        next.apply_delta(&delta, FPS);
        cases.push((state, delta, next));
    }
    if std::env::var_os("COMET_WRITE_GOLDENS").is_some() || !path.exists() {
        let list: Vec<Value> = cases
            .iter()
            .map(|(s, d, n)| {
                json!({
                    "pose": s.pose.to_vec(), "root": [s.root.pelvis_xy_in_world.x, s.root.pelvis_xy_in_world.y, s.root.yaw],
                    "delta": d.to_vec(),
                    "pose_next": n.pose.to_vec(), "root_next": [n.root.pelvis_xy_in_world.x, n.root.pelvis_xy_in_world.y, n.root.yaw],
                })
            })
            .collect();
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, json!({ "fps": FPS, "cases": list }).to_string()).unwrap();
        eprintln!("wrote {}", path.display());
    }
    let golden: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let golden_cases = golden["cases"].as_array().unwrap();
    assert_eq!(golden_cases.len(), CASES);
    for (i, ((state, delta, next), g)) in cases.iter().zip(golden_cases).enumerate() {
        assert_eq!(floats(&g["pose"]).len(), POSE_DIM);
        for (name, ours, theirs) in [
            ("pose", state.pose.to_vec(), floats(&g["pose"])),
            ("delta", delta.to_vec(), floats(&g["delta"])),
            ("pose_next", next.pose.to_vec(), floats(&g["pose_next"])),
        ] {
            let worst = ours.iter().zip(&theirs).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
            assert!(worst < 1e-5, "case {i}: {name} differs from the golden by {worst}");
        }
        let root = floats(&g["root_next"]);
        assert!((root[2] - next.root.yaw).abs() < 1e-5, "case {i}: yaw");
    }
}
