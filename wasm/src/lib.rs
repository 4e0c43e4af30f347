//! COMET core: motion import, the canonical rig, features, the model and Reference-Guided Feedback.
//!
//! Everything here runs headless (native `cargo test`, the `comet` CLI, Node); only `web.rs` knows the browser.

pub mod asf;
pub mod bvh;
pub mod cadence;
pub mod contact;
pub mod engine;
pub mod eval;
pub mod features;
pub mod feedback;
pub mod finishing;
pub mod generate;
pub mod gltf_motion;
pub mod gmm;
pub mod ground;
pub mod ik;
pub mod import;
pub mod intention;
pub mod limits;
pub mod model;
pub mod motion;
pub mod nn;
pub mod npy;
pub mod onnx;
pub mod onset;
pub mod prep;
pub mod render;
pub mod restyle;
pub mod retarget;
pub mod rng;
pub mod skeleton;
pub mod steering;
pub mod style;
#[cfg(target_arch = "wasm32")]
pub mod web;
