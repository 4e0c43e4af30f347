//! `comet`: the core on the command line (inspect, retarget and export motion files; build the dataset).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
use comet::bvh::{self, ImportOptions, Units, UpAxis};
use comet::import;
use comet::prep;
use comet::skeleton::JOINT_NAMES;

#[path = "comet/eval_cli.rs"]
mod eval_cli;

#[derive(Parser)]
#[command(name = "comet", version, about = "COMET motion core: BVH/AMC import, retargeting, dataset building")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum UnitsArg {
    M,
    Cm,
    Mm,
    Inch,
    Cmu,
}

#[derive(Clone, Copy, ValueEnum)]
enum UpArg {
    Y,
    Z,
}

#[derive(clap::Args)]
struct ReadArgs {
    /// A .bvh file, or an .amc file with its .asf beside it.
    file: PathBuf,
    /// Length unit of the file (detected from the body's size when omitted).
    #[arg(long, value_enum)]
    units: Option<UnitsArg>,
    /// Up axis of the file (detected when omitted).
    #[arg(long, value_enum)]
    up: Option<UpArg>,
}

#[derive(Subcommand)]
enum Command {
    /// Print what a motion file holds, as JSON: rig detected, joints, frames, fps, units, up axis.
    BvhInfo(ReadArgs),
    /// Retarget a motion file onto the canonical 22-joint rig, at 30 fps, and write it as BVH.
    Retarget {
        #[command(flatten)]
        read: ReadArgs,
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Write the canonical joint positions per frame (metres, Z-up, 30 fps) as JSON.
    Positions {
        #[command(flatten)]
        read: ReadArgs,
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Time the full per-frame step (model + intention + RGF + kinematics) natively; prints JSON.
    BenchStep {
        /// Folder with comet.onnx, comet.json, optionally rgf-walk-gmm.json and goldens/decoder.json.
        #[arg(long, default_value = "models")]
        model: PathBuf,
        #[arg(long, default_value_t = 2000)]
        frames: usize,
    },
    /// Generate motion with the model: goals, waypoints or random goals, from a keyframe or a clip's frame.
    Generate(GenerateArgs),
    /// Pick named keyframes (initial poses, in-betweening targets) from a built dataset's test split.
    Keyframes {
        /// A folder written by `comet prep`.
        #[arg(long)]
        data: PathBuf,
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Build the training dataset from an unpacked mocap folder (supplementary A.3).
    Prep {
        /// Folder with one sub-folder per source, each with a MANIFEST.csv.
        #[arg(long)]
        data: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// Also use HDM05 (CC BY-SA 3.0: never in the shipped default model).
        #[arg(long)]
        with_hdm05: bool,
        /// Comma-separated source folders instead of the default set.
        #[arg(long, value_delimiter = ',')]
        sources: Option<Vec<String>>,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Also add each training walk set off from standing and brought to a stop (a time warp of the recorded
        /// walk: the data's walks start and end in motion).
        #[arg(long)]
        onset_stop: bool,
    },
    /// Run an evaluation protocol of supplementary D and write its report (JSON, optionally Markdown).
    Eval(Box<eval_cli::EvalArgs>),
}

fn import_options(read: &ReadArgs) -> ImportOptions {
    ImportOptions {
        units: read.units.map(|u| match u {
            UnitsArg::M => Units::Metres,
            UnitsArg::Cm => Units::Centimetres,
            UnitsArg::Mm => Units::Millimetres,
            UnitsArg::Inch => Units::Inches,
            UnitsArg::Cmu => Units::CmuUnits,
        }),
        up: read.up.map(|u| match u {
            UpArg::Y => UpAxis::Y,
            UpArg::Z => UpAxis::Z,
        }),
        ..ImportOptions::default()
    }
}

fn canonical_30fps(read: &ReadArgs) -> Result<comet::motion::Motion, String> {
    let source = import::read_file(&read.file, &import_options(read)).map_err(|e| e.to_string())?;
    let canonical = import::to_canonical(source).map_err(|e| e.to_string())?;
    Ok(canonical.motion.resampled(prep::FPS))
}

/// `{"joints": [...], "fps": 30, "frames": [[[x, y, z] × 22], ...]}`, metres, Z-up.
fn write_positions(path: &Path, motion: &comet::motion::Motion) -> Result<(), String> {
    let positions = motion.world_positions();
    let frames: Vec<Vec<[f32; 3]>> =
        positions.chunks_exact(JOINT_NAMES.len()).map(|f| f.iter().map(|p| p.to_array()).collect()).collect();
    let json = serde_json::json!({ "joints": JOINT_NAMES, "fps": prep::FPS, "frames": frames });
    write_file(path, &json.to_string())?;
    eprintln!("wrote {} frames of {} joints to {}", frames.len(), JOINT_NAMES.len(), path.display());
    Ok(())
}

/// Intention guidance flags, shared by `generate` and `eval`.
#[derive(clap::Args, Clone, Copy)]
pub(crate) struct GuidanceArgs {
    /// Intention guidance weight on the trajectory (pelvis step and turn); 0 = the paper's plain decoder step.
    #[arg(long, default_value_t = comet::engine::DEFAULT_GUIDANCE.trajectory)]
    guidance: f32,
    /// Intention guidance weight on the pose (pelvis height and joint rotations).
    #[arg(long, default_value_t = comet::engine::DEFAULT_GUIDANCE.pose)]
    pose_guidance: f32,
    /// Trajectory guidance added for the first moments after new goals (onset guidance; 0 = none).
    #[arg(long, default_value_t = comet::engine::DEFAULT_ONSET.guidance.trajectory)]
    onset_guidance: f32,
    /// Pose guidance added for the first moments after new goals.
    #[arg(long, default_value_t = comet::engine::DEFAULT_ONSET.guidance.pose)]
    onset_pose_guidance: f32,
    /// Seconds of the onset guidance in full after new goals.
    #[arg(long, default_value_t = comet::engine::DEFAULT_ONSET.full_secs)]
    onset_full_secs: f32,
    /// Seconds the onset guidance then takes to fade out.
    #[arg(long, default_value_t = comet::engine::DEFAULT_ONSET.fade_secs)]
    onset_fade_secs: f32,
    /// Scale of each joint's offset to its goal in the intention (1 = the paper's; larger closes the last
    /// centimetres to a goal).
    #[arg(long, default_value_t = comet::engine::DEFAULT_INTENTION_GAIN)]
    intention_gain: f32,
}

impl GuidanceArgs {
    /// The weights as the engine uses them (clamped, non-finite as 0), so reports show what ran.
    pub(crate) fn weights(self) -> comet::model::Guidance {
        comet::model::Guidance { trajectory: self.guidance, pose: self.pose_guidance }.sanitised()
    }

    /// The onset guidance as the engine uses it.
    pub(crate) fn onset(self) -> comet::onset::OnsetConfig {
        let guidance = comet::model::Guidance { trajectory: self.onset_guidance, pose: self.onset_pose_guidance };
        comet::onset::OnsetConfig { guidance, full_secs: self.onset_full_secs, fade_secs: self.onset_fade_secs }
            .sanitised()
    }

    /// The intention gain as the engine uses it.
    pub(crate) fn intention_gain(self) -> f32 {
        comet::intention::sanitised_gain(self.intention_gain, comet::engine::DEFAULT_INTENTION_GAIN)
    }
}

#[derive(clap::Args)]
struct GenerateArgs {
    /// Folder with comet.onnx, comet.json, rgf-walk-gmm.json (default reference) and keyframes.json.
    #[arg(long, default_value = "models")]
    model: PathBuf,
    /// `keyframe:NAME` (from keyframes.json) or `FILE.bvh[@FRAME]`.
    #[arg(long, default_value = "keyframe:standing")]
    init: String,
    /// `JOINT=x,y,z[@SECONDS]` (joints: pelvis, left_ankle, right_ankle, head, left_wrist, right_wrist); repeatable.
    #[arg(long)]
    goal: Vec<String>,
    /// Pelvis waypoints `x,y;x,y;...`.
    #[arg(long)]
    waypoints: Option<String>,
    /// A new random pelvis goal (1–4 m away) every this many seconds.
    #[arg(long)]
    random_goals_every: Option<f32>,
    #[arg(long, default_value_t = 10.0)]
    duration: f32,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Feedback scale α.
    #[arg(long, default_value_t = comet::feedback::DEFAULT_ALPHA)]
    alpha: f32,
    /// Feedback scale toward a `--style` clip (its legs toward the walk's), in place of α.
    #[arg(long, default_value_t = comet::feedback::STYLE_ALPHA)]
    style_alpha: f32,
    /// Feedback stop distance d_goal, metres.
    #[arg(long, default_value_t = comet::feedback::DEFAULT_STOP_DISTANCE_M)]
    d_goal: f32,
    /// Turn Reference-Guided Feedback off.
    #[arg(long)]
    no_rgf: bool,
    #[command(flatten)]
    guidance: GuidanceArgs,
    /// A style clip (any supported rig): its GMM replaces the default reference.
    #[arg(long)]
    style: Option<PathBuf>,
    /// Components of the style GMM when it is fitted from scratch (the adaptation keeps the walk mixture's).
    #[arg(long, default_value_t = 50)]
    k: usize,
    /// How the style mixture is made: adapt (the walk mixture, MAP), diagonal or short-clip (EM from scratch).
    #[arg(long, default_value = "adapt")]
    style_fit: String,
    /// Keep the style's feedback on near goals and while standing (Algorithm 1 stops it within d_goal).
    #[arg(long)]
    style_everywhere: bool,
    /// The feedback shifts the pelvis so its pull leaves the planted foot where the step put it.
    #[arg(long)]
    keep_planted_foot: bool,
    /// The model's own motion, without the finishing pass (foot locking, reach, standing still without a goal).
    #[arg(long)]
    no_finish: bool,
    /// Output BVH (canonical rig).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Output joint positions JSON.
    #[arg(long)]
    positions: Option<PathBuf>,
}

/// World coordinates, comma-separated, each finite and within the input budget's [`comet::limits::MAX_WORLD_M`].
fn parse_floats(text: &str, what: &str) -> Result<Vec<f32>, String> {
    let max = comet::limits::MAX_WORLD_M;
    text.split(',')
        .map(|v| v.trim().parse::<f32>().ok().filter(|x| x.is_finite() && x.abs() <= max))
        .collect::<Option<Vec<f32>>>()
        .ok_or_else(|| format!("{what}: `{text}` is not a list of numbers of magnitude at most {max} m"))
}

/// A flag's value checked to be finite and inside `lo..=hi`; the message names the flag.
fn in_range(flag: &str, value: f32, lo: f32, hi: f32) -> Result<f32, String> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(value)
    } else {
        Err(format!("{flag}: expected a finite number in {lo}..={hi}, got {value}"))
    }
}

/// Every numeric flag of `generate`, checked before anything is loaded: a NaN α used to switch the feedback off
/// silently, and a duration of 1e9 s or `inf` to allocate terabytes or never end.
fn validate_generate_flags(a: &GenerateArgs) -> Result<(), String> {
    let max_secs = comet::limits::MAX_GENERATE_SECS;
    if !(a.duration.is_finite() && a.duration > 0.0 && a.duration <= max_secs) {
        return Err(format!("--duration: expected a finite number of seconds in (0, {max_secs}], got {}", a.duration));
    }
    in_range("--alpha", a.alpha, 0.0, 1.0)?;
    in_range("--style-alpha", a.style_alpha, 0.0, 1.0)?;
    in_range("--d-goal", a.d_goal, 0.0, comet::limits::MAX_WORLD_M)?;
    in_range("--guidance", a.guidance.guidance, 0.0, comet::model::Guidance::MAX)?;
    in_range("--pose-guidance", a.guidance.pose_guidance, 0.0, comet::model::Guidance::MAX)?;
    if let Some(every) = a.random_goals_every {
        in_range("--random-goals-every", every, 0.01, max_secs)?;
    }
    if !(1..=100).contains(&a.k) {
        return Err(format!("--k: expected 1..=100 mixture components, got {}", a.k));
    }
    Ok(())
}

fn parse_goal(text: &str, fps: f32) -> Result<(usize, comet::intention::Goal), String> {
    let (joint, rest) = text.split_once('=').ok_or_else(|| format!("goal `{text}`: expected JOINT=x,y,z[@SECONDS]"))?;
    let slot = comet::skeleton::CONTROLLABLE_JOINTS.iter().position(|j| j.name() == joint.trim()).ok_or_else(|| {
        format!("goal `{text}`: `{joint}` is not one of pelvis, left_ankle, right_ankle, head, left_wrist, right_wrist")
    })?;
    let (point, deadline) = match rest.split_once('@') {
        Some((p, d)) => {
            let secs = d.trim().parse::<f32>().map_err(|_| format!("goal `{text}`: bad deadline"))?;
            let max = comet::limits::MAX_GENERATE_SECS;
            (p, Some(in_range(&format!("goal `{text}`: deadline"), secs, 0.0, max)?))
        }
        None => (rest, None),
    };
    let xyz = parse_floats(point, "goal")?;
    if xyz.len() != 3 {
        return Err(format!("goal `{text}`: expected three coordinates"));
    }
    let deadline_frame = deadline.map(|s| (s.max(0.0) * fps).round() as u64);
    Ok((slot, comet::intention::Goal { position_in_world: glam::Vec3::new(xyz[0], xyz[1], xyz[2]), deadline_frame }))
}

fn initial_state(model_dir: &Path, init: &str) -> Result<comet::features::PoseState, String> {
    if let Some(name) = init.strip_prefix("keyframe:") {
        let text =
            std::fs::read_to_string(model_dir.join("keyframes.json")).map_err(|e| format!("keyframes.json: {e}"))?;
        let keyframes = prep::keyframes_from_json(&text).map_err(|e| format!("keyframes.json: {e}"))?;
        let names: Vec<&str> = keyframes.iter().map(|k| k.name.as_str()).collect();
        let k =
            keyframes.iter().find(|k| k.name == name).ok_or_else(|| format!("no keyframe `{name}`; have {names:?}"))?;
        return k.state().ok_or_else(|| "keyframe pose has the wrong width".to_string());
    }
    let (path, frame) = match init.rsplit_once('@') {
        Some((p, f)) => (p, f.parse::<usize>().map_err(|_| format!("--init: bad frame `{f}`"))?),
        None => (init, 1),
    };
    let source = import::read_file(Path::new(path), &ImportOptions::default()).map_err(|e| e.to_string())?;
    let canonical = import::to_canonical(source).map_err(|e| e.to_string())?;
    let motion = import::reground(comet::retarget::with_canonical_proportions(&canonical.motion).resampled(prep::FPS));
    let states = comet::features::states_from_motion(&motion);
    if states.len() < 2 {
        return Err(format!("{path}: too short to start from"));
    }
    Ok(states[frame.clamp(1, states.len() - 1)].clone())
}

fn generate(a: &GenerateArgs) -> Result<(comet::motion::Motion, comet::generate::Summary), String> {
    validate_generate_flags(a)?;
    let model_dir = a.model.as_path();
    use comet::engine::{Engine, EngineConfig};
    use comet::feedback::{FeedbackConfig, Reference};
    use comet::generate::Plan;
    let read = |name: &str| {
        std::fs::read(model_dir.join(name)).map_err(|e| format!("{}: {e}", model_dir.join(name).display()))
    };
    let onnx = read("comet.onnx")?;
    let meta = String::from_utf8(read("comet.json")?).map_err(|e| e.to_string())?;
    let model = comet::model::Model::load(&onnx, &meta).map_err(|e| e.to_string())?;
    let fps = model.meta.fps;
    let frames = (a.duration * fps).round().max(1.0);
    if !(frames <= comet::limits::MAX_FRAMES as f32) {
        return Err(format!(
            "--duration: {} s at the model's {fps} fps is more than {} frames",
            a.duration,
            comet::limits::MAX_FRAMES
        ));
    }
    let frames = frames as usize;
    let walk = match std::fs::read_to_string(model_dir.join("rgf-walk-gmm.json")) {
        Ok(text) => Some(comet::gmm::Gmm::from_json(&text).map_err(|e| e.to_string())?),
        Err(_) => {
            eprintln!("no rgf-walk-gmm.json beside the model");
            None
        }
    };
    // A style's offsets on the shown pose and its cadence, as the page adds them (`restyle.rs`, `cadence.rs`).
    let mut restyle = None;
    let mut cadence = None;
    let reference = if a.no_rgf {
        None
    } else if let Some(style) = &a.style {
        let source = import::read_file(style, &ImportOptions::default()).map_err(|e| e.to_string())?;
        let canonical = import::to_canonical(source).map_err(|e| e.to_string())?;
        let motion = canonical.motion.resampled(prep::FPS);
        let method = match a.style_fit.as_str() {
            "adapt" => comet::style::Method::Adapt,
            "diagonal" => comet::style::Method::Diagonal,
            "short-clip" => comet::style::Method::ShortClip,
            other => return Err(format!("--style-fit: `{other}` is not adapt, diagonal or short-clip")),
        };
        let options = comet::style::StyleOptions { method, components: a.k, seed: a.seed, ..Default::default() };
        let (gmm, report) =
            comet::style::fit(&motion, 0, motion.frame_count, walk.as_ref(), &options).map_err(|e| e.to_string())?;
        let distance = report.distance_sq_per_dim_to_walk.map_or(String::new(), |d| format!(" (clip distance {d:.1})"));
        eprintln!("style GMM: {}{distance}", report.explainer());
        if let Some(w) = walk.as_ref() {
            restyle = Some(comet::restyle::Restyle::new(&gmm, w).map_err(|e| e.to_string())?);
        }
        cadence = report.steps_per_s.and_then(|r| comet::cadence::Cadence::new(r as f32));
        Some(Reference::Style { style: gmm, walk })
    } else {
        walk.map(Reference::Mixture)
    };
    let config = EngineConfig {
        seed: a.seed,
        feedback: FeedbackConfig {
            enabled: !a.no_rgf,
            alpha: a.alpha,
            style_alpha: a.style_alpha,
            stop_distance_m: a.d_goal,
            hold_near_goals: a.style_everywhere,
            keep_planted_foot: a.keep_planted_foot,
        },
        latent_scale: 1.0,
        guidance: a.guidance.weights(),
        onset: a.guidance.onset(),
        intention_gain: a.guidance.intention_gain(),
    };
    let mut engine =
        Engine::new(model, initial_state(model_dir, &a.init)?, config, reference).map_err(|e| e.to_string())?;
    engine.set_restyle(restyle);
    engine.set_cadence(cadence);
    let plan = if let Some(every) = a.random_goals_every {
        Plan::RandomPelvisGoals { every_secs: every, min_m: 1.0, max_m: 4.0, seed: a.seed }
    } else if let Some(w) = &a.waypoints {
        let points = w
            .split(';')
            .map(|p| {
                parse_floats(p, "waypoint").and_then(|v| {
                    if v.len() == 2 {
                        Ok(glam::Vec2::new(v[0], v[1]))
                    } else {
                        Err(format!("waypoint `{p}`: expected x,y"))
                    }
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        Plan::Waypoints(points)
    } else {
        let mut goals = comet::intention::GoalSet::default();
        for g in &a.goal {
            let (slot, goal) = parse_goal(g, fps)?;
            goals.goals[slot] = Some(goal);
        }
        Plan::Goals(goals)
    };
    let finishing = (!a.no_finish).then(comet::finishing::FinishingConfig::default);
    Ok(comet::generate::run(&mut engine, &plan, frames, finishing))
}

/// Prints a result to stdout; a closed pipe (`comet … | head`) is not an error worth a panic.
fn emit(text: &str) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{text}");
}

fn write_file(path: &Path, text: &str) -> Result<(), String> {
    std::fs::write(path, text).map_err(|e| format!("{}: {e}", path.display()))
}

fn run(cli: Cli) -> Result<(), String> {
    match cli.command {
        Command::BvhInfo(read) => {
            let source = import::read_file(&read.file, &import_options(&read)).map_err(|e| e.to_string())?;
            let report = import::report(&source);
            emit(&serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?);
        }
        Command::Retarget { read, output } => {
            let motion = canonical_30fps(&read)?;
            write_file(&output, &bvh::write(&motion, &bvh::ExportOptions::default()))?;
            eprintln!("wrote {} frames at 30 fps to {}", motion.frame_count, output.display());
        }
        Command::Positions { read, output } => {
            let motion = canonical_30fps(&read)?;
            write_positions(&output, &motion)?;
        }
        Command::BenchStep { model, frames } => bench_step(&model, frames)?,
        Command::Generate(args) => {
            let (motion, summary) = generate(&args)?;
            if let Some(path) = &args.output {
                write_file(path, &bvh::write(&motion, &bvh::ExportOptions::default()))?;
            }
            if let Some(path) = &args.positions {
                write_positions(path, &motion)?;
            }
            emit(&serde_json::to_string_pretty(&summary).map_err(|e| e.to_string())?);
        }
        Command::Keyframes { data, output } => {
            let keyframes = prep::keyframes(&data).map_err(|e| e.to_string())?;
            let text = serde_json::to_string(&serde_json::json!({
                "about": "Poses from the held-out test split of the default dataset (CC BY-NC 4.0 / CMU derived): p (models/FORMAT.md) and root [x, y, yaw].",
                "keyframes": keyframes,
            }))
            .map_err(|e| e.to_string())?;
            write_file(&output, &text)?;
            eprintln!("wrote {} keyframes to {}", keyframes.len(), output.display());
        }
        Command::Prep { data, out, with_hdm05, sources, seed, threads, onset_stop } => {
            let mut sources = sources.unwrap_or_else(|| prep::DEFAULT_SOURCES.iter().map(|s| s.to_string()).collect());
            if with_hdm05 {
                sources.push(prep::HDM05_SOURCE.to_string());
            }
            let threads = threads.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
            let started = std::time::Instant::now();
            let options =
                prep::PrepOptions { data_dir: data, out_dir: out.clone(), sources, seed, threads, onset_stop };
            let manifest = prep::run(&options, &mut |line| eprintln!("{line}")).map_err(|e| e.to_string())?;
            eprintln!(
                "dataset: {} rows, windows {:?}, minutes per split {:?}, {} clips dropped, in {:.1} s -> {}",
                manifest.rows,
                manifest.windows,
                manifest.minutes_per_split,
                manifest.dropped.len(),
                started.elapsed().as_secs_f32(),
                out.display()
            );
        }
        Command::Eval(args) => eval_cli::run(*args)?,
    }
    Ok(())
}

/// The initial pose and root of the decoder goldens (a held-out dataset frame), else a standing rest pose.
fn bench_initial_state(model_dir: &Path) -> comet::features::PoseState {
    use comet::features::{PoseState, Root, POSE_DIM};
    let golden = std::fs::read_to_string(model_dir.join("goldens/decoder.json")).ok();
    let parsed = golden.and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
    if let Some(v) = parsed {
        let pose: Vec<f32> = v["initial"]["pose"]
            .as_array()
            .map(|a| a.iter().filter_map(|x| x.as_f64()).map(|x| x as f32).collect())
            .unwrap_or_default();
        let root: Vec<f32> = v["initial"]["root"]
            .as_array()
            .map(|a| a.iter().filter_map(|x| x.as_f64()).map(|x| x as f32).collect())
            .unwrap_or_default();
        if let (Ok(pose), 3) = (<[f32; POSE_DIM]>::try_from(pose.as_slice()), root.len()) {
            return PoseState::from_pose_and_root(
                &pose,
                Root { pelvis_xy_in_world: glam::Vec2::new(root[0], root[1]), yaw: root[2] },
            );
        }
    }
    let local = [glam::Quat::IDENTITY; comet::skeleton::JOINT_COUNT];
    PoseState::from_local(&local, glam::Vec3::new(0.0, 0.0, 0.93), None, prep::FPS)
}

fn bench_step(model_dir: &Path, frames: usize) -> Result<(), String> {
    use comet::engine::{Engine, EngineConfig};
    use comet::intention::{Goal, GoalSet};
    let read = |name: &str| {
        std::fs::read(model_dir.join(name)).map_err(|e| format!("{}: {e}", model_dir.join(name).display()))
    };
    let onnx = read("comet.onnx")?;
    let meta = String::from_utf8(read("comet.json")?).map_err(|e| e.to_string())?;
    let model = comet::model::Model::load(&onnx, &meta).map_err(|e| e.to_string())?;
    let reference = match std::fs::read_to_string(model_dir.join("rgf-walk-gmm.json")) {
        Ok(text) => {
            Some(comet::feedback::Reference::Mixture(comet::gmm::Gmm::from_json(&text).map_err(|e| e.to_string())?))
        }
        Err(_) => None,
    };
    let with_rgf = reference.is_some();
    // Copies for the per-part timings below (the engine owns its own).
    let mut decoder_only = comet::model::Model::load(&onnx, &meta).map_err(|e| e.to_string())?;
    let gmm_only = match &reference {
        Some(comet::feedback::Reference::Mixture(g)) => Some(g.clone()),
        _ => None,
    };
    // The paper's step first (one decoder pass, the work onnxruntime does per run), guidance after.
    let config = EngineConfig { guidance: comet::model::Guidance::OFF, ..EngineConfig::default() };
    let mut engine =
        Engine::new(model, bench_initial_state(model_dir), config, reference).map_err(|e| e.to_string())?;
    let far = glam::Vec3::new(1000.0, 0.0, 0.9);
    engine.set_goals(
        GoalSet::default()
            .with_goal(comet::skeleton::CanonicalJoint::Pelvis, Goal { position_in_world: far, deadline_frame: None }),
    );
    for _ in 0..200 {
        engine.step();
    }
    let frames = frames.max(1);
    let mut times_ms = Vec::with_capacity(frames);
    // The inputs each part saw, recorded outside the timed region, replayed below part by part.
    let mut poses = Vec::with_capacity(frames);
    let mut intentions = Vec::with_capacity(frames);
    let mut distances = Vec::with_capacity(frames);
    for _ in 0..frames {
        poses.push(engine.state().pose);
        intentions.push(engine.diagnostics().intention);
        let t = std::time::Instant::now();
        engine.step();
        times_ms.push(t.elapsed().as_secs_f64() * 1e3);
        distances.push(f64::from(engine.diagnostics().feedback.mahalanobis));
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(|a, b| a.total_cmp(b));
        v[v.len() / 2]
    };
    let engine_ms = median(times_ms);
    // Median of `frames` engine steps as it is set up now.
    let time_steps = |engine: &mut Engine| {
        median(
            (0..frames)
                .map(|_| {
                    let t = std::time::Instant::now();
                    engine.step();
                    t.elapsed().as_secs_f64() * 1e3
                })
                .collect(),
        )
    };
    // Guided (two decoder passes sharing the pose MLP), whatever the engine's default.
    engine.set_guidance(comet::model::Guidance { trajectory: 7.0, pose: 0.5 });
    let guided_ms = time_steps(&mut engine);
    // A style as the page installs one, the walk mixture standing in for it (an adapted style keeps at most the
    // walk's 50 components): its pull beside the walk's on the legs, and its offsets on the shown pose. Per model
    // frame; a cadence runs 0.6–1.6 of them a shown frame.
    let styled_ms = match &gmm_only {
        Some(walk) => {
            engine
                .set_reference(Some(comet::feedback::Reference::Style {
                    style: walk.clone(),
                    walk: Some(walk.clone()),
                }))
                .map_err(|e| e.to_string())?;
            engine.set_restyle(Some(comet::restyle::Restyle::new(walk, walk).map_err(|e| e.to_string())?));
            Some(time_steps(&mut engine))
        }
        None => None,
    };
    let z = [0.0f32; comet::model::LATENT_DIM];
    let mut delta = [0.0f32; comet::features::DELTA_DIM];
    let decoder_ms = median(
        poses
            .iter()
            .zip(&intentions)
            .map(|(pose, intention)| {
                let t = std::time::Instant::now();
                decoder_only.predict(&mut delta, pose, intention, &z);
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect(),
    );
    // Median time of `f` on every recorded pose.
    let time_each = |f: &mut dyn FnMut(&[f32; comet::features::POSE_DIM])| {
        median(
            poses
                .iter()
                .map(|pose| {
                    let t = std::time::Instant::now();
                    f(pose);
                    t.elapsed().as_secs_f64() * 1e3
                })
                .collect(),
        )
    };
    let rgf = comet::features::RGF_DIM;
    // The sequence in the engine's order, so the previous winner is tried first as there.
    let nearest_ms = gmm_only.as_ref().map(|gmm| {
        let mut scratch = gmm.scratch();
        time_each(&mut |pose| {
            let _ = std::hint::black_box(gmm.nearest(&pose[..rgf], &mut scratch));
        })
    });
    // Every component in full (the log-likelihood scan), for scale.
    let gmm_scan_ms = gmm_only.as_ref().map(|gmm| {
        let mut scratch = gmm.scratch();
        time_each(&mut |pose| {
            let _ = std::hint::black_box(gmm.log_likelihood(&pose[..rgf], &mut scratch));
        })
    });
    emit(
        &serde_json::json!({
            "engine_native_ms": engine_ms,
            "engine_native_guided_ms": guided_ms,
            "engine_native_guided_style_ms": styled_ms,
            "decoder_native_ms": decoder_ms,
            "gmm_nearest_native_ms": nearest_ms,
            "gmm_full_scan_native_ms": gmm_scan_ms,
            "rgf_mahalanobis_median": with_rgf.then(|| median(distances)),
            "frames": frames,
            "rgf": with_rgf,
            "flops_per_step": engine.model().decoder.flops_per_step(),
        })
        .to_string(),
    );
    Ok(())
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
