//! Evaluation (supplementary D): the paper's metrics on generated motions, the protocols that generate them
//! through the engine, and the report with its Markdown rendering.

pub mod dataset;
pub mod metrics;
pub mod naturalness;
pub mod protocol;
pub mod reference;
pub mod report;
pub mod sha256;
pub mod style;

use crate::engine::EngineConfig;
use protocol::{EvalError, ModelSource, Progress, RunOptions, Settings, Setup, Shard};
use report::{ModelInfo, Report, RgfInfo};

/// Everything one evaluation run needs besides the poses.
pub struct Request<'a> {
    pub settings: Settings,
    pub model: &'a ModelSource,
    /// Path and fingerprints of the model files (None for the untrained model).
    pub model_info: ModelInfo,
    pub reference: Option<&'a crate::feedback::Reference>,
    pub rgf: RgfInfo,
    pub engine: EngineConfig,
    pub threads: usize,
    pub shard: Shard,
    pub dump_dir: Option<std::path::PathBuf>,
    /// The finishing pass after the model (`finishing.rs`), as the page runs it; None: the model alone.
    pub finishing: Option<crate::finishing::FinishingConfig>,
    pub commit: String,
}

/// Runs a protocol on `setup` and assembles its report.
pub fn evaluate(request: &Request, setup: &Setup, progress: &mut dyn FnMut(Progress)) -> Result<Report, EvalError> {
    let started = std::time::Instant::now();
    let cases = protocol::cases(&request.settings, setup)?;
    let options = RunOptions {
        threads: request.threads,
        shard: request.shard,
        engine: request.engine,
        dump_dir: request.dump_dir.clone(),
        finishing: request.finishing,
    };
    let results =
        protocol::run(&request.settings, setup, &cases, request.model, request.reference, &options, progress)?;
    let sources = |v: &[(Option<dataset::PoseSource>, crate::features::PoseState)]| -> Vec<dataset::PoseSource> {
        v.iter().filter_map(|(s, _)| s.clone()).collect()
    };
    let protocol = request.settings.protocol;
    Ok(Report {
        protocol,
        warning: request.model.is_untrained().then(|| report::UNTRAINED_WARNING.to_string()),
        model: request.model_info.clone(),
        rgf: request.rgf.clone(),
        feedback: request.engine.feedback,
        latent_scale: request.engine.latent_scale,
        guidance: request.engine.guidance,
        onset: request.engine.onset,
        intention_gain: request.engine.intention_gain,
        finishing: request.finishing,
        settings: request.settings.clone(),
        commit: request.commit.clone(),
        machine: report::Machine::this(),
        threads: request.threads,
        wall_secs: started.elapsed().as_secs_f64(),
        shard: request.shard.label(),
        cases_total: cases.len(),
        cases_run: results.len(),
        initial_poses: sources(&setup.initial[..setup.initial.len().min(request.settings.initial_poses)]),
        target_poses: if protocol == protocol::Protocol::MultiJoint { sources(&setup.targets) } else { Vec::new() },
        windows: setup.windows.iter().filter_map(|w| w.source.clone()).collect(),
        synthetic_poses: setup.synthetic,
        choices: protocol::choices(protocol),
        tables: report::tables(protocol, &results),
        cases: results,
    })
}
