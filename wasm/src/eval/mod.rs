//! Evaluation (supplementary D): the paper's metrics on generated motions. Protocols build on the engine.

pub mod metrics;
