//! COMET core: motion import, the canonical rig, features, the model and Reference-Guided Feedback.
//!
//! Everything here runs headless (native `cargo test`, the `comet` CLI, Node); only `web.rs` knows the browser.

pub mod asf;
pub mod bvh;
pub mod motion;
pub mod retarget;
pub mod skeleton;
