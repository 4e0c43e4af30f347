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

fn write_file(path: &Path, text: &str) -> Result<(), String> {
    std::fs::write(path, text).map_err(|e| format!("{}: {e}", path.display()))
}

fn run(cli: Cli) -> Result<(), String> {
    match cli.command {
        Command::BvhInfo(read) => {
            let source = import::read_file(&read.file, &import_options(&read)).map_err(|e| e.to_string())?;
            let report = import::report(&source);
            println!("{}", serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?);
        }
        Command::Retarget { read, output } => {
            let motion = canonical_30fps(&read)?;
            write_file(&output, &bvh::write(&motion, &bvh::ExportOptions::default()))?;
            eprintln!("wrote {} frames at 30 fps to {}", motion.frame_count, output.display());
        }
        Command::Positions { read, output } => {
            let motion = canonical_30fps(&read)?;
            let positions = motion.world_positions();
            let frames: Vec<Vec<[f32; 3]>> =
                positions.chunks_exact(JOINT_NAMES.len()).map(|f| f.iter().map(|p| p.to_array()).collect()).collect();
            let json = serde_json::json!({ "joints": JOINT_NAMES, "fps": prep::FPS, "frames": frames });
            write_file(&output, &json.to_string())?;
            eprintln!("wrote {} frames of {} joints to {}", frames.len(), JOINT_NAMES.len(), output.display());
        }
        Command::Prep { data, out, with_hdm05, sources, seed, threads } => {
            let mut sources = sources.unwrap_or_else(|| prep::DEFAULT_SOURCES.iter().map(|s| s.to_string()).collect());
            if with_hdm05 {
                sources.push(prep::HDM05_SOURCE.to_string());
            }
            let threads = threads.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
            let started = std::time::Instant::now();
            let options = prep::PrepOptions { data_dir: data, out_dir: out.clone(), sources, seed, threads };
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

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
