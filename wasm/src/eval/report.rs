//! The evaluation report: per-protocol tables of mean ± 95 % CI aggregated from the per-case results, the run's
//! provenance (commit, model sha256, machine, wall time), and a Markdown rendering beside the supplementary's
//! own numbers (Table 2, the K ablation; Figure 1, multi-joint control per joint).

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use crate::eval::dataset::PoseSource;
use crate::eval::metrics::{estimate, nan_from_null, Estimate, NpssTerms};
use crate::eval::protocol::{CaseResult, CaseSpec, Protocol, Settings};
use crate::feedback::FeedbackConfig;
use crate::skeleton::{CanonicalJoint, CONTROLLABLE_JOINTS};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TableRow {
    pub label: String,
    pub cells: Vec<Estimate>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Table {
    pub id: String,
    pub title: String,
    pub columns: Vec<String>,
    pub rows: Vec<TableRow>,
}

impl Table {
    pub fn cell(&self, row: &str, column: &str) -> Option<Estimate> {
        let c = self.columns.iter().position(|x| x == column)?;
        self.rows.iter().find(|r| r.label == row)?.cells.get(c).copied()
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelInfo {
    pub untrained: bool,
    pub path: Option<String>,
    pub sha256: Option<String>,
    pub metadata_sha256: Option<String>,
}

/// The feedback reference used: K components (0 = RGF off) and where the mixture came from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RgfInfo {
    pub k: usize,
    pub source: String,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Machine {
    pub cores: usize,
    pub os: String,
    pub arch: String,
}

impl Machine {
    pub fn this() -> Machine {
        Machine {
            cores: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
            os: std::env::consts::OS.to_string(),
            arch: std::env::consts::ARCH.to_string(),
        }
    }
}

/// The intention gain of reports written before it was recorded.
pub(crate) fn paper_intention_gain() -> f32 {
    crate::intention::PAPER_GAIN
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    pub protocol: Protocol,
    /// Set when the numbers come from random weights: never results.
    pub warning: Option<String>,
    pub model: ModelInfo,
    pub rgf: RgfInfo,
    pub feedback: FeedbackConfig,
    pub latent_scale: f32,
    /// Intention guidance; reports written before it existed ran without.
    #[serde(default)]
    pub guidance: crate::model::Guidance,
    /// Onset guidance; reports written before it existed ran without.
    #[serde(default)]
    pub onset: crate::onset::OnsetConfig,
    /// The intention gain ([`crate::intention::compute`]); reports written before it existed ran at the paper's.
    #[serde(default = "paper_intention_gain")]
    pub intention_gain: f32,
    /// The finishing pass after the model; None (and in reports written before it existed): the model alone.
    #[serde(default)]
    pub finishing: Option<crate::finishing::FinishingConfig>,
    pub settings: Settings,
    pub commit: String,
    pub machine: Machine,
    pub threads: usize,
    #[serde(deserialize_with = "nan_from_null")]
    pub wall_secs: f64,
    pub shard: String,
    pub cases_total: usize,
    pub cases_run: usize,
    /// Where the poses came from (empty with synthetic poses).
    pub initial_poses: Vec<PoseSource>,
    pub target_poses: Vec<PoseSource>,
    pub windows: Vec<PoseSource>,
    pub synthetic_poses: bool,
    pub choices: Vec<String>,
    pub tables: Vec<Table>,
    pub cases: Vec<CaseResult>,
}

impl Report {
    pub fn table(&self, id: &str) -> Option<&Table> {
        self.tables.iter().find(|t| t.id == id)
    }
}

pub const UNTRAINED_WARNING: &str =
    "UNTRAINED MODEL (random weights): these numbers test the evaluation machinery only and are not results";

fn percent(values: impl Iterator<Item = f64>) -> Estimate {
    let v: Vec<f64> = values.map(|x| x * 100.0).collect();
    estimate(&v)
}

fn success_percent<'a>(r: impl Iterator<Item = &'a crate::eval::protocol::ReachResult>) -> Estimate {
    percent(r.map(|r| if r.success { 1.0 } else { 0.0 }))
}

fn dtg_cm<'a>(r: impl Iterator<Item = &'a crate::eval::protocol::ReachResult>) -> Estimate {
    let v: Vec<f64> = r.map(|r| r.min_distance_m * 100.0).filter(|x| x.is_finite()).collect();
    estimate(&v)
}

const SR: &str = "SR (%)";
const DTG: &str = "DTG (cm)";
const FS: &str = "FS (%)";
const SKATE: &str = "Skating ratio (%)";

fn joint_label(name: &str) -> String {
    match CanonicalJoint::from_name(name) {
        Some(CanonicalJoint::Pelvis) => "Pelvis",
        Some(CanonicalJoint::LeftAnkle) => "L. Ankle",
        Some(CanonicalJoint::RightAnkle) => "R. Ankle",
        Some(CanonicalJoint::Head) => "Head",
        Some(CanonicalJoint::LeftWrist) => "L. Wrist",
        Some(CanonicalJoint::RightWrist) => "R. Wrist",
        _ => name,
    }
    .to_string()
}

/// The tables of a protocol from its case results (any subset: a shard, or merged shards).
pub fn tables(protocol: Protocol, results: &[CaseResult]) -> Vec<Table> {
    match protocol {
        Protocol::SingleJoint => single_joint_tables(results),
        Protocol::MultiJoint => multi_joint_tables(results),
        Protocol::Sequential => sequential_tables(results),
        Protocol::Inbetween => inbetween_tables(results),
    }
}

fn reach_row(label: String, results: &[&CaseResult]) -> TableRow {
    let reaches = || results.iter().flat_map(|r| r.reaches.iter());
    TableRow {
        label,
        cells: vec![
            success_percent(reaches()),
            dtg_cm(reaches()),
            percent(results.iter().map(|r| r.foot_skate)),
            percent(results.iter().map(|r| r.skating_ratio)),
        ],
    }
}

fn single_joint_tables(results: &[CaseResult]) -> Vec<Table> {
    let columns: Vec<String> = [SR, DTG, FS, SKATE].map(String::from).to_vec();
    let mut by_joint: BTreeMap<usize, (String, Vec<&CaseResult>)> = BTreeMap::new();
    let mut by_distance: BTreeMap<i64, Vec<&CaseResult>> = BTreeMap::new();
    let mut by_height: BTreeMap<i64, Vec<&CaseResult>> = BTreeMap::new();
    for r in results {
        if let CaseSpec::SingleJoint { joint, distance_m, height_m, .. } = &r.spec {
            let order = CanonicalJoint::from_name(joint).and_then(crate::intention::token_of).unwrap_or(99);
            by_joint.entry(order).or_insert_with(|| (joint.clone(), Vec::new())).1.push(r);
            by_distance.entry((distance_m * 1000.0).round() as i64).or_default().push(r);
            by_height.entry((height_m * 1000.0).round() as i64).or_default().push(r);
        }
    }
    let all: Vec<&CaseResult> = results.iter().collect();
    let mut joint_rows: Vec<TableRow> = by_joint.into_values().map(|(j, rs)| reach_row(joint_label(&j), &rs)).collect();
    if joint_rows.len() > 1 {
        joint_rows.push(reach_row("All".into(), &all));
    }
    vec![
        Table {
            id: "per-joint".into(),
            title: "Single-joint control (D.1), per controlled joint".into(),
            columns: columns.clone(),
            rows: joint_rows,
        },
        Table {
            id: "by-distance".into(),
            title: "Single-joint control by goal distance".into(),
            columns: columns.clone(),
            rows: by_distance
                .into_iter()
                .map(|(d, rs)| reach_row(format!("{:.3} m", d as f64 / 1000.0), &rs))
                .collect(),
        },
        Table {
            id: "by-height".into(),
            title: "Single-joint control by goal height".into(),
            columns,
            rows: by_height.into_iter().map(|(h, rs)| reach_row(format!("{:.3} m", h as f64 / 1000.0), &rs)).collect(),
        },
    ]
}

fn multi_joint_tables(results: &[CaseResult]) -> Vec<Table> {
    let mut columns: Vec<String> = CONTROLLABLE_JOINTS.iter().map(|j| joint_label(j.name())).collect();
    columns.push("Mean".into());
    let mut by_k: BTreeMap<usize, Vec<&CaseResult>> = BTreeMap::new();
    for r in results {
        if let CaseSpec::MultiJoint { joints, .. } = &r.spec {
            by_k.entry(joints.len()).or_default().push(r);
        }
    }
    // Per (k, joint): the reaches of that joint and the FS of the clips controlling it.
    let metric = |f: &dyn Fn(&[(&CaseResult, &crate::eval::protocol::ReachResult)]) -> Estimate| -> Vec<TableRow> {
        by_k.iter()
            .map(|(k, rs)| {
                let pairs: Vec<_> = rs.iter().flat_map(|r| r.reaches.iter().map(move |x| (*r, x))).collect();
                let mut cells: Vec<Estimate> = CONTROLLABLE_JOINTS
                    .iter()
                    .map(|j| {
                        let mine: Vec<_> = pairs.iter().filter(|(_, x)| x.joint == j.name()).copied().collect();
                        f(&mine)
                    })
                    .collect();
                cells.push(f(&pairs));
                TableRow { label: k.to_string(), cells }
            })
            .collect()
    };
    let sr = metric(&|p| success_percent(p.iter().map(|(_, x)| *x)));
    let fs = metric(&|p| percent(p.iter().map(|(r, _)| r.foot_skate)));
    let dtg = metric(&|p| dtg_cm(p.iter().map(|(_, x)| *x)));
    let skate = metric(&|p| percent(p.iter().map(|(r, _)| r.skating_ratio)));
    let table =
        |id: &str, title: &str, rows| Table { id: id.into(), title: title.into(), columns: columns.clone(), rows };
    vec![
        table("sr", "Multi-joint control (D.2): success rate (SR, %) by number of joints", sr),
        table("fs", "Multi-joint control: foot skate (FS, %)", fs),
        table("dtg", "Multi-joint control: distance to goal (DTG, cm)", dtg),
        table("skating", "Multi-joint control: skating ratio (%)", skate),
    ]
}

fn sequential_tables(results: &[CaseResult]) -> Vec<Table> {
    let segments = results.iter().flat_map(|r| r.reaches.iter().map(|x| x.segment)).max().map_or(0, |m| m + 1);
    let reach_cells = |reaches: Vec<&crate::eval::protocol::ReachResult>| {
        let times: Vec<f64> =
            reaches.iter().filter_map(|x| x.first_success_frame).map(|f| f as f64 / crate::prep::FPS as f64).collect();
        vec![success_percent(reaches.iter().copied()), dtg_cm(reaches.iter().copied()), estimate(&times)]
    };
    let mut rows: Vec<TableRow> = (0..segments)
        .map(|s| TableRow {
            label: format!("Segment {}", s + 1),
            cells: reach_cells(results.iter().flat_map(|r| r.reaches.iter().filter(move |x| x.segment == s)).collect()),
        })
        .collect();
    rows.push(TableRow {
        label: "Mean".into(),
        cells: reach_cells(results.iter().flat_map(|r| r.reaches.iter()).collect()),
    });
    let whole = TableRow {
        label: "Whole motion".into(),
        cells: vec![
            percent(results.iter().map(|r| if r.reaches.iter().all(|x| x.success) { 1.0 } else { 0.0 })),
            percent(results.iter().map(|r| r.foot_skate)),
            percent(results.iter().map(|r| r.skating_ratio)),
            estimate(&results.iter().map(|r| r.frames as f64 / crate::prep::FPS as f64).collect::<Vec<_>>()),
        ],
    };
    vec![
        Table {
            id: "segments".into(),
            title: "Sequential targets (D.3), per segment".into(),
            columns: [SR, DTG, "Time to reach (s)"].map(String::from).to_vec(),
            rows,
        },
        Table {
            id: "whole".into(),
            title: "Sequential targets, whole motion".into(),
            columns: ["All three reached (%)", FS, SKATE, "Duration (s)"].map(String::from).to_vec(),
            rows: vec![whole],
        },
    ]
}

fn inbetween_tables(results: &[CaseResult]) -> Vec<Table> {
    let mut by_interval: BTreeMap<usize, Vec<&CaseResult>> = BTreeMap::new();
    for r in results {
        if let CaseSpec::Inbetween { interval_frames, .. } = &r.spec {
            by_interval.entry(*interval_frames).or_default().push(r);
        }
    }
    let row = |label: String, rs: &[&CaseResult]| {
        let ib: Vec<&crate::eval::protocol::InbetweenResult> = rs.iter().filter_map(|r| r.inbetween.as_ref()).collect();
        let values = |f: &dyn Fn(&crate::eval::protocol::InbetweenResult) -> f64| {
            estimate(&ib.iter().map(|x| f(x)).filter(|v| v.is_finite()).collect::<Vec<_>>())
        };
        let pooled = ib.iter().fold(NpssTerms::default(), |a, x| NpssTerms {
            weighted_emd: a.weighted_emd + x.npss.weighted_emd,
            weight: a.weight + x.npss.weight,
        });
        TableRow {
            label,
            cells: vec![
                values(&|x| x.keyframe_error_m * 100.0),
                values(&|x| x.l2p),
                values(&|x| x.l2q),
                Estimate { mean: pooled.value(), ci95: f64::NAN, n: ib.len() },
                values(&|x| x.npss.value()),
                percent(rs.iter().map(|r| r.foot_skate)),
                percent(rs.iter().map(|r| r.skating_ratio)),
            ],
        }
    };
    let mut rows: Vec<TableRow> =
        by_interval.iter().map(|(n, rs)| row(format!("{:.1} s", *n as f64 / crate::prep::FPS as f64), rs)).collect();
    let all: Vec<&CaseResult> = results.iter().collect();
    rows.push(row("All".into(), &all));
    vec![Table {
        id: "intervals".into(),
        title: "Motion in-betweening (D.4) by interval".into(),
        columns: ["Keyframe error (cm)", "L2P", "L2Q", "NPSS (pooled)", "NPSS (per window)", FS, SKATE]
            .map(String::from)
            .to_vec(),
        rows,
    }]
}

/// Several shards of one run as one report: cases concatenated in index order, tables recomputed.
pub fn merge(reports: &[Report]) -> Option<Report> {
    let mut out = reports.first()?.clone();
    if reports.iter().any(|r| r.protocol != out.protocol || r.settings != out.settings) {
        return None;
    }
    out.cases = reports.iter().flat_map(|r| r.cases.iter().cloned()).collect();
    out.cases.sort_by_key(|c| c.index);
    out.cases.dedup_by_key(|c| c.index);
    out.cases_run = out.cases.len();
    out.wall_secs = reports.iter().map(|r| r.wall_secs).sum();
    out.shard = reports.iter().map(|r| r.shard.as_str()).collect::<Vec<_>>().join("+");
    out.tables = tables(out.protocol, &out.cases);
    Some(out)
}

// ---------------------------------------------------------------------------------------------------------
// The supplementary's numbers.

/// Table 2: K → (SR %, FS %, DTG cm).
pub const PAPER_TABLE2: [(usize, f64, f64, f64); 7] = [
    (0, 31.47, 18.97, 59.25),
    (3, 49.20, 13.62, 21.00),
    (5, 51.36, 13.63, 21.23),
    (10, 51.25, 13.93, 21.44),
    (30, 49.44, 13.59, 23.16),
    (50, 52.67, 13.95, 20.30),
    (100, 51.73, 14.03, 21.68),
];

/// Figure 1 (a) SR %, rows k = 1..6, columns pelvis, L ankle, R ankle, head, L wrist, R wrist, mean.
pub const PAPER_FIG1_SR: [[f64; 7]; 6] = [
    [94.80, 66.93, 64.13, 86.53, 66.13, 51.20, 71.62],
    [94.06, 65.39, 54.42, 74.70, 72.39, 61.53, 70.41],
    [96.38, 68.98, 52.64, 69.78, 72.45, 66.73, 71.16],
    [94.80, 66.49, 51.29, 64.03, 72.82, 67.07, 69.42],
    [95.11, 62.80, 49.36, 66.86, 73.42, 64.94, 68.75],
    [95.33, 59.87, 49.47, 69.60, 73.07, 65.87, 68.87],
];
/// Figure 1 (b) FS %.
pub const PAPER_FIG1_FS: [[f64; 7]; 6] = [
    [15.94, 13.74, 14.32, 13.80, 12.07, 12.33, 13.70],
    [15.27, 15.05, 15.24, 14.82, 14.73, 14.52, 14.94],
    [15.26, 15.29, 15.23, 14.89, 14.75, 14.84, 15.04],
    [15.29, 15.49, 15.36, 15.41, 15.27, 15.32, 15.36],
    [15.46, 15.54, 15.47, 15.50, 15.44, 15.49, 15.48],
    [15.32, 15.32, 15.32, 15.32, 15.32, 15.32, 15.32],
];
/// Figure 1 (c) DTG cm.
pub const PAPER_FIG1_DTG: [[f64; 7]; 6] = [
    [3.30, 12.56, 12.84, 8.81, 26.41, 34.02, 16.32],
    [4.16, 11.94, 16.89, 9.60, 11.30, 16.15, 11.67],
    [3.02, 10.08, 15.42, 9.40, 9.11, 11.83, 9.81],
    [3.45, 9.98, 14.14, 10.34, 9.19, 11.61, 9.79],
    [3.16, 10.17, 13.60, 9.47, 8.63, 11.37, 9.40],
    [2.67, 10.57, 13.36, 8.17, 8.33, 11.37, 9.08],
];

/// `v` with `digits` decimals, or "–" when it is not finite (a statistic with nothing to measure).
pub(crate) fn cell(v: f64, digits: usize) -> String {
    if v.is_finite() {
        format!("{v:.digits$}")
    } else {
        "–".into()
    }
}

fn fmt(e: &Estimate) -> String {
    if !e.mean.is_finite() {
        return "–".into();
    }
    if e.ci95.is_finite() {
        format!("{:.2} ± {:.2}", e.mean, e.ci95)
    } else {
        format!("{:.2}", e.mean)
    }
}

fn markdown_table(out: &mut String, t: &Table) {
    let _ = writeln!(out, "**{}**\n", t.title);
    let _ = writeln!(out, "| | {} | n |", t.columns.join(" | "));
    let _ = writeln!(out, "|---|{}---|", "---|".repeat(t.columns.len()));
    for r in &t.rows {
        let n = r.cells.iter().map(|c| c.n).max().unwrap_or(0);
        let _ = writeln!(out, "| {} | {} | {n} |", r.label, r.cells.iter().map(fmt).collect::<Vec<_>>().join(" | "));
    }
    out.push('\n');
}

fn provenance(out: &mut String, r: &Report) {
    if let Some(w) = &r.warning {
        let _ = writeln!(out, "> **{w}**\n");
    }
    let model = match (&r.model.path, &r.model.sha256) {
        (Some(p), Some(h)) => format!("`{p}` (sha256 `{h}`)"),
        _ => "untrained (random weights)".into(),
    };
    let _ = writeln!(
        out,
        "Model {model}; RGF K = {} ({}), α = {}, d_goal = {} m, latent scale {}, guidance w = {} (trajectory) / {} (pose), onset guidance {}, intention gain {}; {}; commit `{}`; {} cases of {} (shard {}); \
         seed {}; {} threads on {} cores ({} {}); wall time {:.1} s.{}\n",
        r.rgf.k,
        r.rgf.source,
        r.feedback.alpha,
        r.feedback.stop_distance_m,
        r.latent_scale,
        r.guidance.trajectory,
        r.guidance.pose,
        r.onset.label(),
        r.intention_gain,
        if r.finishing.is_some_and(|f| f.enabled) {
            "**with the finishing pass** (foot locking, body placement and reach IK, standing at an arrived goal)"
        } else {
            "the model alone (no finishing pass)"
        },
        r.commit,
        r.cases_run,
        r.cases_total,
        r.shard,
        r.settings.seed,
        r.threads,
        r.machine.cores,
        r.machine.os,
        r.machine.arch,
        r.wall_secs,
        if r.synthetic_poses { " Synthetic standing poses (no dataset)." } else { "" }
    );
}

fn paper_vs_ours(ours: Option<Estimate>, paper: f64) -> String {
    format!("{} ({paper:.2})", ours.map(|e| fmt(&e)).unwrap_or_else(|| "–".into()))
}

/// One report as Markdown: provenance, the paper comparison where the supplementary has numbers, every table,
/// and the protocol choices.
pub fn markdown(r: &Report) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "## {} ({})\n", title(r.protocol), r.protocol.name());
    provenance(&mut out, r);
    match r.protocol {
        Protocol::SingleJoint => {
            if let Some(t) = r.table("per-joint") {
                let row = t.rows.iter().find(|x| x.label == "R. Wrist").or(t.rows.first());
                if let (Some(row), Some(paper)) = (row, PAPER_TABLE2.iter().find(|p| p.0 == 50)) {
                    let cell = |c: &str| t.columns.iter().position(|x| x == c).and_then(|i| row.cells.get(i).copied());
                    let _ = writeln!(
                        out,
                        "Ours (paper, Table 2 K = 50, whose protocol the supplementary does not name; the main text's \
                         single-joint table is not available):\n\n| | SR (%) | FS (%) | DTG (cm) |\n|---|---|---|---|\n| {} | {} | {} | {} |\n",
                        row.label,
                        paper_vs_ours(cell(SR), paper.1),
                        paper_vs_ours(cell(FS), paper.2),
                        paper_vs_ours(cell(DTG), paper.3)
                    );
                }
            }
        }
        Protocol::MultiJoint => {
            for (id, name, paper) in [
                ("sr", "SR (%)", &PAPER_FIG1_SR),
                ("fs", "FS (%)", &PAPER_FIG1_FS),
                ("dtg", "DTG (cm)", &PAPER_FIG1_DTG),
            ] {
                let Some(t) = r.table(id) else { continue };
                let _ = writeln!(out, "**{name}: ours (paper, Figure 1)**\n");
                let _ = writeln!(out, "| # joints | {} |", t.columns.join(" | "));
                let _ = writeln!(out, "|---|{}", "---|".repeat(t.columns.len()));
                for k in 1..=CONTROLLABLE_JOINTS.len() {
                    let row = t.rows.iter().find(|x| x.label == k.to_string());
                    let cells: Vec<String> = (0..t.columns.len())
                        .map(|c| paper_vs_ours(row.and_then(|x| x.cells.get(c).copied()), paper[k - 1][c]))
                        .collect();
                    let _ = writeln!(out, "| {k} | {} |", cells.join(" | "));
                }
                out.push('\n');
            }
        }
        Protocol::Sequential | Protocol::Inbetween => {
            let _ = writeln!(
                out,
                "The supplementary gives no numbers for this protocol (the main text is not available).\n"
            );
        }
    }
    for t in &r.tables {
        markdown_table(&mut out, t);
    }
    let _ = writeln!(out, "Protocol choices:\n");
    for c in &r.choices {
        let _ = writeln!(out, "- {c}");
    }
    out.push('\n');
    out
}

fn title(p: Protocol) -> &'static str {
    match p {
        Protocol::SingleJoint => "Single-joint control",
        Protocol::MultiJoint => "Multi-joint control",
        Protocol::Sequential => "Sequential targets",
        Protocol::Inbetween => "Motion in-betweening",
    }
}

/// Table 2 beside ours from single-joint reports run with different K (the right wrist row, or the first).
pub fn k_ablation_markdown(reports: &[Report]) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "## RGF components K (Table 2)\n");
    if let Some(w) = reports.iter().find_map(|r| r.warning.as_ref()) {
        let _ = writeln!(out, "> **{w}**\n");
    }
    let _ = writeln!(out, "Ours (paper). Single-joint protocol; K = 0 is RGF off.\n");
    let _ = writeln!(out, "| K | SR (%) | FS (%) | DTG (cm) | Skating ratio (%) | GMM |\n|---|---|---|---|---|---|");
    let mut sorted: Vec<&Report> = reports.iter().filter(|r| r.protocol == Protocol::SingleJoint).collect();
    sorted.sort_by_key(|r| r.rgf.k);
    for r in sorted {
        let Some(t) = r.table("per-joint") else { continue };
        let label = if t.rows.iter().any(|x| x.label == "R. Wrist") {
            "R. Wrist"
        } else {
            t.rows.first().map_or("", |x| x.label.as_str())
        };
        let paper = PAPER_TABLE2.iter().find(|p| p.0 == r.rgf.k);
        let cell = |c: &str, p: Option<f64>| match p {
            Some(p) => paper_vs_ours(t.cell(label, c), p),
            None => t.cell(label, c).map(|e| fmt(&e)).unwrap_or_else(|| "–".into()),
        };
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} |",
            r.rgf.k,
            cell(SR, paper.map(|p| p.1)),
            cell(FS, paper.map(|p| p.2)),
            cell(DTG, paper.map(|p| p.3)),
            cell(SKATE, None),
            r.rgf.source
        );
    }
    out.push('\n');
    out
}
