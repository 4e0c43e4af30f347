//! The Reference-Guided Feedback reference of an evaluation run (supplementary C.1, Table 2's ablation): off,
//! the shipped walking GMM, or a K-component GMM fitted on walking frames of the dataset's training split.
//!
//! Fitting cost: EM on n frames of d = 133 features costs about K·n·d² multiply-adds per iteration, so the
//! frames are an evenly strided subsample (at most `max_frames`, 10 000 by default: K = 50 then costs
//! ≈ 1.3·10¹⁰ multiply-adds per iteration) and EM is capped at `max_iter` iterations (100 by default); fitted mixtures are cached as JSON so an ablation sweep fits each K once.

use std::path::{Path, PathBuf};

use crate::eval::dataset::Dataset;
use crate::eval::protocol::EvalError;
use crate::eval::report::RgfInfo;
use crate::features::RGF_DIM;
use crate::feedback::Reference;
use crate::gmm::{FitConfig, Gmm};

/// The paper's K (supplementary C.1).
pub const DEFAULT_K: usize = 50;
pub const DEFAULT_FIT_FRAMES: usize = 10_000;
pub const DEFAULT_FIT_ITERATIONS: usize = 100;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RgfChoice {
    Off,
    /// The shipped mixture when present, else K = 50 fitted.
    Default,
    Components(usize),
}

pub struct ReferenceOptions<'a> {
    pub choice: RgfChoice,
    /// The shipped mixture (`models/rgf-walk-gmm.json`), used for K = 50 when it exists.
    pub default_gmm: &'a Path,
    pub cache_dir: Option<&'a Path>,
    pub max_frames: usize,
    pub max_iter: usize,
}

fn load(path: &Path) -> Result<Gmm, EvalError> {
    let text = std::fs::read_to_string(path).map_err(|e| EvalError::Io { path: path.to_path_buf(), source: e })?;
    Ok(Gmm::from_json(&text)?)
}

/// The reference to use and what to report about it; `log` hears about fits (they take minutes).
pub fn build(
    options: &ReferenceOptions,
    data: Option<&mut Dataset>,
    log: &mut dyn FnMut(&str),
) -> Result<(Option<Reference>, RgfInfo), EvalError> {
    let k = match options.choice {
        RgfChoice::Off => return Ok((None, RgfInfo { k: 0, source: "off".into() })),
        RgfChoice::Default => DEFAULT_K,
        RgfChoice::Components(0) => return Ok((None, RgfInfo { k: 0, source: "off".into() })),
        RgfChoice::Components(k) => k,
    };
    if k == DEFAULT_K && options.default_gmm.is_file() {
        let gmm = load(options.default_gmm)?;
        let info = RgfInfo { k: gmm.components(), source: format!("{}", options.default_gmm.display()) };
        return Ok((Some(Reference::Mixture(gmm)), info));
    }
    let cache: Option<PathBuf> =
        options.cache_dir.map(|d| d.join(format!("rgf-walk-k{k}-n{}-i{}.json", options.max_frames, options.max_iter)));
    if let Some(path) = cache.as_ref().filter(|p| p.is_file()) {
        let gmm = load(path)?;
        // The file name only: reports are shared, the cache folder is this machine's.
        let name = path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned());
        let info = RgfInfo { k, source: format!("fitted on walking training frames (cached {name})") };
        return Ok((Some(Reference::Mixture(gmm)), info));
    }
    let Some(data) = data else {
        if options.choice == RgfChoice::Default {
            log("no dataset and no shipped walking GMM: RGF is off");
            return Ok((None, RgfInfo { k: 0, source: "off (no dataset, no shipped GMM)".into() }));
        }
        return Err(EvalError::Settings(format!(
            "fitting the K = {k} GMM needs the dataset (--data or COMET_DATA_DIR)"
        )));
    };
    let rows = data.walking_training_rows(options.max_frames);
    let features = data.rgf_features(&rows)?;
    log(&format!(
        "fitting a K = {k} GMM on {} walking training frames (≤ {} EM iterations)…",
        rows.len(),
        options.max_iter
    ));
    let started = std::time::Instant::now();
    let config = FitConfig { components: k, max_iter: options.max_iter, ..FitConfig::default() };
    let (gmm, fit) = Gmm::fit(&features, RGF_DIM, &config)?;
    log(&format!(
        "fitted K = {} in {:.1} s, {} iterations, converged {}",
        fit.components_used,
        started.elapsed().as_secs_f32(),
        fit.iterations,
        fit.converged
    ));
    if let Some(path) = &cache {
        if let Some(dir) = path.parent() {
            let _ = std::fs::create_dir_all(dir);
        }
        if let Err(e) = std::fs::write(path, gmm.to_json()) {
            log(&format!("could not cache the GMM at {}: {e}", path.display()));
        }
    }
    let info = RgfInfo {
        k,
        source: format!(
            "fitted on {} walking training frames, {} EM iterations (converged: {}), {} components kept",
            rows.len(),
            fit.iterations,
            fit.converged,
            fit.components_used
        ),
    };
    Ok((Some(Reference::Mixture(gmm)), info))
}
