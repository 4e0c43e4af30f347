//! The browser/Node boundary: the only module that knows wasm-bindgen. Opaque handles, typed arrays for bulk
//! data, JSON strings for small reports; typed errors become `JsError` here and nowhere else.
#![deny(clippy::unwrap_used)]

use wasm_bindgen::prelude::*;

use crate::bvh::ImportOptions;
use crate::import;
use crate::motion::Motion;
use crate::prep;
use crate::skeleton::JOINT_NAMES;

/// A motion file mapped onto the canonical rig at 30 fps.
#[wasm_bindgen]
pub struct MotionClip {
    motion: Motion,
    report_json: String,
}

#[wasm_bindgen]
impl MotionClip {
    /// Parses a BVH file (any common rig), retargets it onto the canonical rig and resamples it to 30 fps.
    #[wasm_bindgen(js_name = fromBvh)]
    pub fn from_bvh(bytes: &[u8]) -> Result<MotionClip, JsError> {
        let source = import::read_bvh(bytes, &ImportOptions::default()).map_err(|e| JsError::new(&e.to_string()))?;
        let report = import::report(&source);
        let report_json = serde_json::to_string(&report).map_err(|e| JsError::new(&e.to_string()))?;
        let canonical = import::to_canonical(source).map_err(|e| JsError::new(&e.to_string()))?;
        Ok(MotionClip { motion: canonical.motion.resampled(prep::FPS), report_json })
    }

    /// What the file held and what was detected (rig, units, up axis, source frames and fps), as JSON.
    pub fn info(&self) -> String {
        self.report_json.clone()
    }

    #[wasm_bindgen(getter, js_name = frameCount)]
    pub fn frame_count(&self) -> usize {
        self.motion.frame_count
    }

    #[wasm_bindgen(getter)]
    pub fn fps(&self) -> f32 {
        self.motion.fps()
    }

    /// Canonical joint positions of every frame, metres, Z-up: `frameCount × 22 × 3` floats.
    pub fn positions(&self) -> Vec<f32> {
        self.motion.world_positions().iter().flat_map(|p| p.to_array()).collect()
    }

    /// The clip as BVH on the canonical rig (Y-up, centimetres, as most tools expect).
    #[wasm_bindgen(js_name = toBvh)]
    pub fn to_bvh(&self) -> String {
        crate::bvh::write(&self.motion, &crate::bvh::ExportOptions::default())
    }
}

/// Names of the canonical joints, in the order of every per-joint array.
#[wasm_bindgen(js_name = jointNames)]
pub fn joint_names() -> Vec<String> {
    JOINT_NAMES.iter().map(|s| s.to_string()).collect()
}
