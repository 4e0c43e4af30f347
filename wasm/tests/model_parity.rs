//! Parity of our decoder kernels with the trainer: every step of `models/goldens/decoder.json` (inputs and
//! PyTorch/onnxruntime outputs, written by `python -m comet_train.verify`) is replayed through `Model`'s decoder
//! on the weights of `models/comet.onnx`. Tolerance 1e-4, max abs, standardised outputs.
//! `COMET_MODEL_DIR` points at another folder holding `comet.onnx`, `comet.json` and `decoder.json`.

use std::path::PathBuf;

use comet::intention::{Intention, TOKEN_COUNT};
use comet::model::Model;
use serde_json::Value;

fn model_dir() -> PathBuf {
    std::env::var_os("COMET_MODEL_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models"))
}

fn floats(v: &Value) -> Vec<f32> {
    match v {
        Value::Array(a) => a.iter().flat_map(floats).collect(),
        Value::Number(n) => vec![n.as_f64().unwrap_or(f64::NAN) as f32],
        _ => vec![],
    }
}

#[test]
fn decoder_matches_the_trainer_goldens() {
    let dir = model_dir();
    let golden_path = [dir.join("goldens/decoder.json"), dir.join("decoder.json")].into_iter().find(|p| p.exists());
    let (Ok(onnx), Ok(meta), Some(golden_path)) =
        (std::fs::read(dir.join("comet.onnx")), std::fs::read_to_string(dir.join("comet.json")), golden_path)
    else {
        eprintln!("skipping: no trained model with goldens in {}", dir.display());
        return;
    };
    let mut model = Model::load(&onnx, &meta).expect("the exported model loads");
    let golden: Value = serde_json::from_str(&std::fs::read_to_string(golden_path).unwrap()).unwrap();
    let steps = golden["steps"].as_array().expect("steps");
    assert!(steps.len() >= 100, "goldens hold {} steps", steps.len());
    let mut worst = 0.0f32;
    let mut out = vec![0.0f32; comet::features::DELTA_DIM];
    for (i, step) in steps.iter().enumerate() {
        let pose = floats(&step["pose"]);
        let tokens = floats(&step["intention"]);
        let mask = floats(&step["mask"]);
        let z = floats(&step["z"]);
        let expected = floats(&step["delta"]);
        let mut intention = Intention::default();
        for t in 0..TOKEN_COUNT {
            intention.tokens[t].copy_from_slice(&tokens[t * 3..t * 3 + 3]);
            intention.mask[t] = mask[t];
        }
        model.decoder.step(&mut out, &pose, &intention, &z);
        let diff = out.iter().zip(&expected).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(diff < 1e-4, "step {i}: decoder differs from the golden by {diff}");
        worst = worst.max(diff);
    }
    eprintln!("decoder parity over {} steps: max abs diff {worst:.2e}", steps.len());
}
