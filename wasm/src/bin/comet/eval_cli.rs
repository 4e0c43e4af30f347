//! `comet eval`: the evaluation protocols of supplementary D on the command line (argument parsing, model and
//! dataset loading, progress on stderr, report files). The work itself is `comet::eval`.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};
use comet::engine::EngineConfig;
use comet::eval::dataset::Dataset;
use comet::eval::naturalness;
use comet::eval::protocol::{self, ModelSource, Progress, Protocol, Settings, Setup, Shard};
use comet::eval::reference::{self, ReferenceOptions, RgfChoice};
use comet::eval::report::{self, ModelInfo, Report};
use comet::eval::{self, sha256, Request};
use comet::feedback::FeedbackConfig;
use comet::finishing::FinishingConfig;
use comet::skeleton::CONTROLLABLE_JOINTS;

#[derive(Clone, Copy, ValueEnum)]
pub enum ProtocolArg {
    SingleJoint,
    MultiJoint,
    Sequential,
    Inbetween,
    /// Generated motion beside the held-out data (foot contact, joint angles, reach, idle; page settings).
    Naturalness,
    /// Style capture: every style clip's walk against every other clip (`--data`: the folder holding the
    /// Bandai-Namco dataset-1 BVH files; page settings).
    Style,
}

#[derive(Clone, Copy, ValueEnum, PartialEq)]
pub enum OnOff {
    On,
    Off,
}

#[derive(Args)]
pub struct EvalArgs {
    /// The protocol (supplementary D.1–D.4). Not needed with --merge or --render.
    #[arg(long, value_enum)]
    protocol: Option<ProtocolArg>,
    /// Trials per case (5 in the paper).
    #[arg(long, default_value_t = 5)]
    trials: usize,
    /// Held-out initial poses (6 in the paper).
    #[arg(long, default_value_t = 6)]
    initial_poses: usize,
    /// Multi-joint: held-out target poses (6 in the paper).
    #[arg(long, default_value_t = 6)]
    target_poses: usize,
    /// Frames per clip, the initial one included (240 = 8 s); per segment for the sequential protocol.
    #[arg(long, default_value_t = 240)]
    frames: usize,
    /// Single-joint: the controlled joint(s), e.g. right_wrist (default) or `all` for the six.
    #[arg(long, value_delimiter = ',')]
    joint: Vec<String>,
    /// Multi-joint: numbers of simultaneously controlled joints (default 1..6).
    #[arg(long, value_delimiter = ',')]
    joint_counts: Vec<usize>,
    /// In-betweening: intervals between the keyframes, seconds (default 0.5,1,2,4,8).
    #[arg(long, value_delimiter = ',')]
    intervals_secs: Vec<f32>,
    /// In-betweening: held-out windows per interval.
    #[arg(long, default_value_t = 6)]
    windows: usize,
    /// Run the part i of n (1-based): cases with index ≡ i−1 (mod n).
    #[arg(long, default_value = "1/1")]
    shard: String,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// The report (JSON).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Also write the report as Markdown, beside the supplementary's numbers.
    #[arg(long)]
    markdown: Option<PathBuf>,
    /// Write one JSON per clip (case, goals, joint positions per frame) into this folder.
    #[arg(long)]
    dump: Option<PathBuf>,
    /// The model (`comet.json` beside it).
    #[arg(long, default_value = "models/comet.onnx")]
    model: PathBuf,
    /// Development only: random weights instead of a model file; reports say so. Never for results.
    #[arg(long, hide = true)]
    untrained: bool,
    /// The prepared dataset (default: $COMET_DATA_DIR).
    #[arg(long)]
    data: Option<PathBuf>,
    /// Reference-Guided Feedback on or off (off = Table 2's K = 0).
    #[arg(long, value_enum, default_value = "on")]
    rgf: OnOff,
    /// GMM components of the walking reference (Table 2: 3, 5, 10, 30, 50, 100).
    #[arg(long)]
    k: Option<usize>,
    /// Feedback scale α (C.2).
    #[arg(long)]
    alpha: Option<f32>,
    /// Feedback scale toward a captured style (the style protocol), in place of α (default
    /// `feedback::STYLE_ALPHA`).
    #[arg(long)]
    style_alpha: Option<f32>,
    /// Feedback stopping distance d_goal, metres (C.3).
    #[arg(long)]
    d_goal: Option<f32>,
    /// The feedback shifts the pelvis so its pull leaves the planted foot where the step put it.
    #[arg(long)]
    keep_planted_foot: bool,
    /// Scale of the latent sample.
    #[arg(long, default_value_t = 1.0)]
    latent_scale: f32,
    #[command(flatten)]
    guidance: crate::GuidanceArgs,
    /// The shipped walking GMM, used for K = 50 when present.
    #[arg(long, default_value = "models/rgf-walk-gmm.json")]
    gmm: PathBuf,
    /// Where fitted GMMs are cached (default: a folder in the system's temporary directory).
    #[arg(long)]
    gmm_cache: Option<PathBuf>,
    /// Walking frames the GMM is fitted on (evenly strided subsample).
    #[arg(long, default_value_t = reference::DEFAULT_FIT_FRAMES)]
    gmm_frames: usize,
    /// EM iteration cap of the GMM fit.
    #[arg(long, default_value_t = reference::DEFAULT_FIT_ITERATIONS)]
    gmm_iter: usize,
    /// Naturalness and style: measure the model alone, without the finishing pass beside it.
    #[arg(long)]
    no_finish: bool,
    /// Naturalness: the finished pose becomes the model's next input (the page shows it but feeds the model its
    /// own state); measures that choice.
    #[arg(long)]
    feed_finished_back: bool,
    /// Protocols of supplementary D: measure the motion as the page shows it, with the finishing pass after the
    /// model (foot locking, body placement and reach IK), instead of the model alone.
    #[arg(long)]
    finish: bool,
    /// Finishing pass: a locked foot lets go once the model's foot is this far from its lock, metres.
    #[arg(long, default_value_t = FinishingConfig::default().unlock_radius_m)]
    unlock_radius: f32,
    /// Finishing pass: frames over which a lock, a release or a reach blends in or out.
    #[arg(long, default_value_t = FinishingConfig::default().blend_frames)]
    blend_frames: f32,
    /// Finishing pass without foot locking (reach and standing still only).
    #[arg(long)]
    no_foot_locking: bool,
    /// Finishing pass without the hands' and feet's reach toward their goals.
    #[arg(long)]
    no_reach: bool,
    /// Style: how the style mixture is made (adapt = MAP adaptation of the walk mixture; diagonal, short-clip =
    /// EM from scratch).
    #[arg(long, default_value = "adapt")]
    style_fit: String,
    /// Style: the adaptation's relevance factor r, frames.
    #[arg(long)]
    relevance_factor: Option<f64>,
    /// Style: keep the style's feedback on near goals (the page's default) or stop it within d_goal.
    #[arg(long, value_enum, default_value = "on")]
    style_everywhere: OnOff,
    /// Style: add the style's offsets at the current gait phase to the shown pose (the page's default), or
    /// leave the style to the feedback's pull alone.
    #[arg(long, value_enum, default_value = "on")]
    style_offsets: OnOff,
    /// Style: play the model's walk at the clip's steps per second (the page's default), or at its own.
    #[arg(long, value_enum, default_value = "on")]
    style_cadence: OnOff,
    /// Style: the walk mixture pulls the legs and the style the rest (the page's default), or the style pulls
    /// every channel.
    #[arg(long, value_enum, default_value = "on")]
    style_walk_legs: OnOff,
    /// Style: the adaptation falls back to the diagonal fit above this median squared Mahalanobis distance per
    /// dimension of the clip to the walk mixture.
    #[arg(long)]
    style_max_distance: Option<f64>,
    /// Style: adapt the covariances too (MAP, eq. 13 of Reynolds et al.), not only weights and means.
    #[arg(long)]
    adapt_covariances: bool,
    /// Style: MAP-EM rounds of the adaptation.
    #[arg(long)]
    adapt_iterations: Option<usize>,
    /// Style: the adaptation's E-step reads at most about this many frames (evenly strided).
    #[arg(long)]
    adapt_max_rows: Option<usize>,
    /// Style: temper the adaptation's E-step by the clip's distance to the walk mixture.
    #[arg(long)]
    temper: bool,
    /// Style: which channels assign the clip's frames to the walk's components (legs = the gait phase, the
    /// page's default; all = every feature).
    #[arg(long, default_value = "legs")]
    adapt_assign: String,
    /// Style: components with fewer of the clip's frames than this (soft count) are dropped.
    #[arg(long)]
    adapt_min_frames: Option<f64>,
    /// Style: the clips' file names, `{}` standing for the style.
    #[arg(long, default_value = "dataset-1_walk_{}_001.bvh")]
    style_clip: String,
    /// Merge shard reports of one run into one report (-o) instead of running.
    #[arg(long, num_args = 1..)]
    merge: Vec<PathBuf>,
    /// Render existing reports as Markdown (--markdown) instead of running; several single-joint reports
    /// with different K become the Table 2 ablation.
    #[arg(long, num_args = 1..)]
    render: Vec<PathBuf>,
}

fn read_report(path: &Path) -> Result<Report, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
}

fn write(path: &Path, text: &str) -> Result<(), String> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    std::fs::write(path, text).map_err(|e| format!("{}: {e}", path.display()))
}

/// A report's JSON to `-o` (else stdout) and its Markdown to `--markdown` (else stderr).
fn write_reports(args: &EvalArgs, report: &impl serde::Serialize, markdown: &str) -> Result<(), String> {
    let json = serde_json::to_string_pretty(report).map_err(|e| e.to_string())?;
    match &args.output {
        Some(o) => write(o, &json)?,
        None => println!("{json}"),
    }
    match &args.markdown {
        Some(p) => write(p, markdown),
        None => {
            eprintln!("{markdown}");
            Ok(())
        }
    }
}

fn commit_hash() -> String {
    std::process::Command::new("git")
        .args(["rev-parse", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".into())
}

fn print_progress(p: Progress) {
    let rate = if p.elapsed_secs > 0.0 { p.done as f64 / p.elapsed_secs } else { 0.0 };
    let eta = if rate > 0.0 { format!("{:.0} s", (p.total - p.done) as f64 / rate) } else { "?".into() };
    eprint!("\r  {}/{} cases, {:.2} cases/s, {:.0} s elapsed, ETA {eta}   ", p.done, p.total, rate, p.elapsed_secs);
    let _ = std::io::stderr().flush();
}

fn load_model(args: &EvalArgs) -> Result<(ModelSource, ModelInfo), String> {
    Ok(if args.untrained {
        eprintln!("WARNING: untrained model (random weights): the numbers are not results");
        (ModelSource::Untrained(7), ModelInfo { untrained: true, path: None, sha256: None, metadata_sha256: None })
    } else {
        let bytes = std::fs::read(&args.model).map_err(|e| format!("{}: {e}", args.model.display()))?;
        let meta_path = args.model.with_file_name("comet.json");
        let metadata_json = std::fs::read_to_string(&meta_path).map_err(|e| format!("{}: {e}", meta_path.display()))?;
        let info = ModelInfo {
            untrained: false,
            path: Some(args.model.display().to_string()),
            sha256: Some(sha256::hex_digest(&bytes)),
            metadata_sha256: Some(sha256::hex_digest(metadata_json.as_bytes())),
        };
        let source = ModelSource::Onnx { bytes, metadata_json };
        source.build().map_err(|e| format!("{}: {e}", args.model.display()))?;
        (source, info)
    })
}

/// The walking reference `--rgf`, `--k` and the GMM flags ask for (None with RGF off), and how the report names it.
fn walking_reference(
    args: &EvalArgs,
    data: Option<&mut Dataset>,
) -> Result<(Option<comet::feedback::Reference>, report::RgfInfo), String> {
    let choice = match (args.rgf, args.k) {
        (OnOff::Off, _) => RgfChoice::Off,
        (OnOff::On, Some(k)) => RgfChoice::Components(k),
        (OnOff::On, None) => RgfChoice::Default,
    };
    let cache_dir = args.gmm_cache.clone().unwrap_or_else(|| std::env::temp_dir().join("comet-eval-gmm"));
    let reference_options = ReferenceOptions {
        choice,
        default_gmm: &args.gmm,
        cache_dir: Some(&cache_dir),
        max_frames: args.gmm_frames,
        max_iter: args.gmm_iter,
    };
    reference::build(&reference_options, data, &mut |m| eprintln!("{m}")).map_err(|e| e.to_string())
}

/// The feedback settings of the flags, with `default_alpha` where `--alpha` is not given. `--rgf off` disables
/// the feedback altogether (the in-betweening keyframe pull too).
fn feedback_config(args: &EvalArgs, default_alpha: f32) -> FeedbackConfig {
    let mut feedback = FeedbackConfig { alpha: args.alpha.unwrap_or(default_alpha), ..FeedbackConfig::default() };
    if let Some(alpha) = args.style_alpha {
        feedback.style_alpha = alpha;
    }
    if let Some(d) = args.d_goal {
        feedback.stop_distance_m = d;
    }
    feedback.enabled = args.rgf == OnOff::On;
    feedback.keep_planted_foot = args.keep_planted_foot;
    feedback
}

/// The finishing pass's settings from the flags (the defaults are the page's).
fn finishing_config(args: &EvalArgs) -> FinishingConfig {
    FinishingConfig {
        unlock_radius_m: args.unlock_radius,
        blend_frames: args.blend_frames,
        foot_locking: !args.no_foot_locking,
        reach: !args.no_reach,
        ..FinishingConfig::default()
    }
}

/// The finishing flags' bounds, checked before anything loads.
fn check_finishing_flags(args: &EvalArgs) -> Result<(), String> {
    if !(args.unlock_radius.is_finite() && args.unlock_radius > 0.0 && args.unlock_radius <= 5.0) {
        return Err(format!("--unlock-radius: {} is not a distance in (0, 5] metres", args.unlock_radius));
    }
    if !(args.blend_frames.is_finite() && (1.0..=300.0).contains(&args.blend_frames)) {
        return Err(format!("--blend-frames: {} is not a frame count in [1, 300]", args.blend_frames));
    }
    Ok(())
}

pub fn run(args: EvalArgs) -> Result<(), String> {
    check_finishing_flags(&args)?;
    if !args.merge.is_empty() {
        let reports = args.merge.iter().map(|p| read_report(p)).collect::<Result<Vec<_>, _>>()?;
        let merged =
            report::merge(&reports).ok_or("the reports are not shards of one run (protocol or settings differ)")?;
        let output = args.output.as_ref().ok_or("--merge needs -o")?;
        write(output, &serde_json::to_string_pretty(&merged).map_err(|e| e.to_string())?)?;
        if let Some(md) = &args.markdown {
            write(md, &report::markdown(&merged))?;
        }
        eprintln!("merged {} reports ({} cases) into {}", reports.len(), merged.cases_run, output.display());
        return Ok(());
    }
    if !args.render.is_empty() {
        let reports = args.render.iter().map(|p| read_report(p)).collect::<Result<Vec<_>, _>>()?;
        let md = args.markdown.as_ref().ok_or("--render needs --markdown")?;
        let ks: std::collections::BTreeSet<usize> = reports.iter().map(|r| r.rgf.k).collect();
        let text = if reports.len() > 1 && ks.len() > 1 && reports.iter().all(|r| r.protocol == Protocol::SingleJoint) {
            report::k_ablation_markdown(&reports)
        } else {
            reports.iter().map(report::markdown).collect::<Vec<_>>().join("\n")
        };
        write(md, &text)?;
        eprintln!("wrote {}", md.display());
        return Ok(());
    }
    let protocol = match args.protocol.ok_or("--protocol is required")? {
        ProtocolArg::SingleJoint => Protocol::SingleJoint,
        ProtocolArg::MultiJoint => Protocol::MultiJoint,
        ProtocolArg::Sequential => Protocol::Sequential,
        ProtocolArg::Inbetween => Protocol::Inbetween,
        ProtocolArg::Naturalness => return run_naturalness(&args),
        ProtocolArg::Style => return run_style(&args),
    };
    let shard =
        Shard::parse(&args.shard).ok_or_else(|| format!("--shard {}: expected i/n with 1 ≤ i ≤ n", args.shard))?;
    let mut settings = Settings::paper(protocol);
    settings.trials = args.trials;
    settings.initial_poses = args.initial_poses;
    settings.target_poses = args.target_poses;
    settings.clip_frames = args.frames;
    settings.seed = args.seed;
    settings.windows_per_interval = args.windows;
    if args.joint.iter().any(|j| j == "all") {
        settings.joints = CONTROLLABLE_JOINTS.iter().map(|j| j.name().to_string()).collect();
    } else if !args.joint.is_empty() {
        settings.joints = args.joint.clone();
    }
    if !args.joint_counts.is_empty() {
        settings.joint_counts = args.joint_counts.clone();
    }
    if !args.intervals_secs.is_empty() {
        settings.intervals_frames =
            args.intervals_secs.iter().map(|s| (s * comet::prep::FPS).round() as usize).collect();
    }
    let data_dir = args.data.clone().or_else(Dataset::dir_from_env);
    let mut data = match &data_dir {
        Some(d) => Some(Dataset::open(d).map_err(|e| e.to_string())?),
        None => None,
    };
    if data.is_none() && !args.untrained {
        return Err("the protocols need the held-out poses of the dataset: pass --data or set COMET_DATA_DIR".into());
    }
    let (model, model_info) = load_model(&args)?;
    // In-betweening pulls toward its target keyframe (C.2), never toward the walking GMM: none is built.
    let (reference, rgf) = if protocol == Protocol::Inbetween {
        let source = if args.rgf == OnOff::On { "keyframe reference (α = 0.05)" } else { "off" };
        (None, report::RgfInfo { k: 0, source: source.into() })
    } else {
        walking_reference(&args, data.as_mut())?
    };
    let feedback = feedback_config(&args, FeedbackConfig::default().alpha);
    let setup = match data.as_mut() {
        Some(d) => Setup::from_dataset(d, &settings).map_err(|e| e.to_string())?,
        None => {
            eprintln!("no dataset: synthetic standing poses (machinery test only)");
            Setup::synthetic(&settings)
        }
    };
    let threads = args.threads.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
    let request = Request {
        settings,
        model: &model,
        model_info,
        reference: reference.as_ref(),
        rgf,
        engine: EngineConfig {
            seed: args.seed,
            feedback,
            latent_scale: args.latent_scale,
            guidance: args.guidance.weights(),
            onset: args.guidance.onset(),
            intention_gain: args.guidance.intention_gain(),
        },
        threads,
        shard,
        dump_dir: args.dump.clone(),
        finishing: args.finish.then(|| finishing_config(&args)),
        commit: commit_hash(),
    };
    eprintln!(
        "{}: {} cases in all, shard {}, {} threads, RGF K = {} ({})",
        protocol.name(),
        protocol::cases(&request.settings, &setup).map_err(|e| e.to_string())?.len(),
        shard.label(),
        threads,
        request.rgf.k,
        request.rgf.source
    );
    let report = eval::evaluate(&request, &setup, &mut print_progress).map_err(|e| e.to_string())?;
    eprintln!();
    let recovered: u64 = report.cases.iter().map(|c| c.recovered_steps).sum();
    if recovered > 0 {
        eprintln!("warning: {recovered} non-finite steps were replaced by the previous pose");
    }
    let json = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
    match &args.output {
        Some(o) => write(o, &json)?,
        None => println!("{json}"),
    }
    if let Some(md) = &args.markdown {
        write(md, &report::markdown(&report))?;
    }
    for t in &report.tables {
        if let Some(row) = t.rows.last() {
            let cells: Vec<String> =
                t.columns.iter().zip(&row.cells).map(|(c, e)| format!("{c} {:.2} ± {:.2}", e.mean, e.ci95)).collect();
            eprintln!("{} [{}]: {}", t.id, row.label, cells.join(", "));
        }
    }
    eprintln!("{} cases in {:.1} s", report.cases_run, report.wall_secs);
    Ok(())
}

/// The held-out clips of the test split, as the naturalness report's data baseline.
fn data_clips(data: &mut Dataset) -> Result<naturalness::DataClips, String> {
    let clips = data.test_clips(3, |_| true);
    let mut out = naturalness::DataClips { clips: Vec::new(), standing: Vec::new(), fps: comet::prep::FPS };
    for c in &clips {
        out.clips.push(data.clip_positions(c).map_err(|e| e.to_string())?);
        out.standing.push(c.is_standing());
    }
    Ok(out)
}

/// The keyframes of `keyframes.json` beside the model.
fn read_keyframes(path: &Path) -> Result<Vec<comet::prep::Keyframe>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    comet::prep::keyframes_from_json(&text).map_err(|e| format!("{}: {e}", path.display()))
}

/// `comet eval --protocol naturalness`: the generated side at the page's settings (α defaults to the page's
/// 0.1), the data side from the held-out split when a dataset is given.
fn run_naturalness(args: &EvalArgs) -> Result<(), String> {
    let (model, model_info) = load_model(args)?;
    let data_dir = args.data.clone().or_else(Dataset::dir_from_env);
    let mut data = match &data_dir {
        Some(d) => Some(Dataset::open(d).map_err(|e| e.to_string())?),
        None => {
            eprintln!("no dataset (--data or COMET_DATA_DIR): the generated side only, without the data beside it");
            None
        }
    };
    let (reference, rgf) = walking_reference(args, data.as_mut())?;
    let feedback = feedback_config(args, naturalness::PAGE_ALPHA);
    let keyframes_path = args.model.with_file_name("keyframes.json");
    let start = naturalness::Start::from_keyframes(&read_keyframes(&keyframes_path)?)
        .map_err(|e| format!("{}: {e}", keyframes_path.display()))?;
    let engine_config = EngineConfig {
        seed: args.seed,
        feedback,
        latent_scale: args.latent_scale,
        guidance: args.guidance.weights(),
        onset: args.guidance.onset(),
        intention_gain: args.guidance.intention_gain(),
    };
    let mut engine = comet::engine::Engine::new(
        model.build().map_err(|e| e.to_string())?,
        start.standing.clone(),
        engine_config,
        reference,
    )
    .map_err(|e| e.to_string())?;
    let data_clips = match data.as_mut() {
        Some(d) => Some(data_clips(d)?),
        None => None,
    };
    let mut settings = naturalness::Settings::standard();
    settings.trials = args.trials;
    settings.seed = args.seed;
    settings.feed_finished_back = args.feed_finished_back;
    eprintln!(
        "naturalness: {} trials per scenario, RGF K = {} ({}), α = {}",
        settings.trials, rgf.k, rgf.source, feedback.alpha
    );
    let labels = naturalness::Labels {
        warning: model.is_untrained().then(|| report::UNTRAINED_WARNING.to_string()),
        model: model_info,
        rgf,
        commit: commit_hash(),
    };
    let report = naturalness::evaluate(
        &mut engine,
        &start,
        data_clips.as_ref(),
        &settings,
        labels,
        (!args.no_finish).then(|| finishing_config(args)),
    );
    write_reports(args, &report, &naturalness::markdown(&report))?;
    if report.recovered_steps > 0 {
        eprintln!("warning: {} non-finite steps were replaced by the previous pose", report.recovered_steps);
    }
    eprintln!("naturalness in {:.1} s", report.wall_secs);
    Ok(())
}

/// The 15 styles of Bandai-Namco Research Motion dataset 1.
const BANDAI_NAMCO_1_STYLES: [&str; 15] = [
    "active",
    "angry",
    "childish",
    "chimpira",
    "feminine",
    "giant",
    "happy",
    "masculinity",
    "musical",
    "normal",
    "not-confident",
    "old",
    "proud",
    "sad",
    "tired",
];

/// The first file named `name` under `dir` (depth-first, sorted).
fn find_file(dir: &Path, name: &str) -> Option<PathBuf> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir).ok()?.filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    if let Some(hit) = entries.iter().find(|p| p.is_file() && p.file_name().is_some_and(|n| n == name)) {
        return Some(hit.clone());
    }
    entries.iter().filter(|p| p.is_dir()).find_map(|p| find_file(p, name))
}

/// `comet eval --protocol style`: the style benchmark at the page's settings (`comet::eval::style`).
fn run_style(args: &EvalArgs) -> Result<(), String> {
    use comet::eval::style;
    let data = args.data.clone().ok_or("--protocol style needs --data: the folder with the style clips (BVH)")?;
    let mut clips = Vec::new();
    for name in BANDAI_NAMCO_1_STYLES {
        let file = args.style_clip.replace("{}", name);
        let path = find_file(&data, &file).ok_or_else(|| format!("{}: no {file} under it", data.display()))?;
        let canonical = comet::import::load_canonical_file(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        clips.push(style::StyleClip { name: name.to_string(), motion: canonical.motion.resampled(comet::prep::FPS) });
    }
    let (model, model_info) = load_model(args)?;
    let walk_text = std::fs::read_to_string(&args.gmm).map_err(|e| format!("{}: {e}", args.gmm.display()))?;
    let walk = comet::gmm::Gmm::from_json(&walk_text).map_err(|e| format!("{}: {e}", args.gmm.display()))?;
    let keyframes_path = args.model.with_file_name("keyframes.json");
    let start = naturalness::Start::from_keyframes(&read_keyframes(&keyframes_path)?)
        .map_err(|e| format!("{}: {e}", keyframes_path.display()))?;
    let mut settings = style::Settings::page();
    settings.seeds = args.trials;
    settings.seed = args.seed;
    settings.fit.seed = args.seed;
    settings.fit.method = match args.style_fit.as_str() {
        "adapt" => comet::style::Method::Adapt,
        "diagonal" => comet::style::Method::Diagonal,
        "short-clip" => comet::style::Method::ShortClip,
        other => return Err(format!("--style-fit: `{other}` is not adapt, diagonal or short-clip")),
    };
    if let Some(k) = args.k {
        settings.fit.components = k;
    }
    if let Some(r) = args.relevance_factor {
        settings.fit.adapt.relevance_factor = r;
    }
    settings.fit.adapt.adapt_covariances = args.adapt_covariances;
    settings.fit.adapt.temper = args.temper;
    settings.fit.adapt.assign_channels = match args.adapt_assign.as_str() {
        "legs" => Some(&comet::style::GAIT_CHANNELS[..]),
        "all" => None,
        other => return Err(format!("--adapt-assign: `{other}` is not legs or all")),
    };
    if let Some(n) = args.adapt_max_rows {
        settings.fit.adapt.max_rows = n;
    }
    if let Some(n) = args.adapt_min_frames {
        settings.fit.adapt.min_frames_kept = n;
    }
    if let Some(n) = args.adapt_iterations {
        settings.fit.adapt.iterations = n;
    }
    if let Some(d) = args.style_max_distance {
        settings.fit.max_distance_sq_per_dim = d;
    }
    if let Some(alpha) = args.alpha {
        settings.style_feedback.alpha = alpha;
        settings.walk_feedback.alpha = alpha;
    }
    if let Some(alpha) = args.style_alpha {
        settings.style_feedback.style_alpha = alpha;
    }
    if let Some(d) = args.d_goal {
        settings.style_feedback.stop_distance_m = d;
        settings.walk_feedback.stop_distance_m = d;
    }
    settings.style_feedback.hold_near_goals = args.style_everywhere == OnOff::On;
    settings.restyle = args.style_offsets == OnOff::On;
    settings.cadence = args.style_cadence == OnOff::On;
    settings.walk_legs = args.style_walk_legs == OnOff::On;
    settings.finishing = (!args.no_finish).then(|| finishing_config(args));
    let engine_config = EngineConfig {
        seed: args.seed,
        feedback: settings.walk_feedback,
        latent_scale: args.latent_scale,
        guidance: args.guidance.weights(),
        onset: args.guidance.onset(),
        intention_gain: args.guidance.intention_gain(),
    };
    let mut engine = comet::engine::Engine::new(
        model.build().map_err(|e| e.to_string())?,
        start.standing.clone(),
        engine_config,
        None,
    )
    .map_err(|e| e.to_string())?;
    let labels = style::Labels {
        warning: model.is_untrained().then(|| report::UNTRAINED_WARNING.to_string()),
        model: model_info,
        commit: commit_hash(),
    };
    let report =
        style::evaluate(&mut engine, &walk, &start.standing, &clips, &settings, labels, &mut |m| eprintln!("  {m}"))
            .map_err(|e| e.to_string())?;
    write_reports(args, &report, &style::markdown(&report))?;
    eprintln!("style benchmark in {:.1} s", report.wall_secs);
    Ok(())
}
