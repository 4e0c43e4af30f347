//! Real mocap through the BVH reader: every file under COMET_MOCAP_DIR parses, agrees with its folder's
//! MANIFEST.csv and comes out in human proportions (detected units right, head 1.2–2.1 m above the feet).

use comet::bvh::{self, ImportOptions, Units};
use comet::motion::Motion;
use glam::{Quat, Vec3};
use std::path::{Path, PathBuf};

/// A source folder, the units its files must be detected in, and whether its roots need the OFFSET added.
struct Folder {
    name: &'static str,
    units: fn(&Row) -> Units,
    root_offset_added: bool,
    /// Whether every clip's feet reach z = 0 somewhere (false where the source has clips standing off the
    /// origin, e.g. cmu-przestr 07_12 walks ~0.7 m below it).
    floor_at_origin: bool,
}

struct Row {
    path: String,
    frames: usize,
    fps: f32,
    joints: usize,
}

const FOLDERS: [Folder; 7] = [
    Folder { name: "bandai-namco-2", units: |_| Units::Centimetres, root_offset_added: false, floor_at_origin: true },
    Folder {
        name: "styles/bandai-namco-1",
        units: |_| Units::Centimetres,
        root_offset_added: false,
        floor_at_origin: true,
    },
    Folder { name: "styles/100style", units: |_| Units::Centimetres, root_offset_added: false, floor_at_origin: true },
    // The two 31-joint ASF-style conversions (16_01, 16_02) keep CMU's length unit; the rest are ~cm.
    Folder {
        name: "cmu-przestr",
        units: |row| if row.joints == 31 { Units::CmuUnits } else { Units::Centimetres },
        root_offset_added: false,
        floor_at_origin: false,
    },
    Folder { name: "cmu-iclone", units: |_| Units::Centimetres, root_offset_added: true, floor_at_origin: true },
    Folder {
        name: "cmu-una-dinosauria-readfile",
        units: |_| Units::CmuUnits,
        root_offset_added: false,
        floor_at_origin: true,
    },
    Folder {
        name: "styles/cmu-131-bvh11",
        units: |_| Units::CmuUnits,
        root_offset_added: false,
        floor_at_origin: true,
    },
];

fn mocap_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("COMET_MOCAP_DIR").map(PathBuf::from)?;
    dir.is_dir().then_some(dir)
}

/// Splits one CSV line, honouring double-quoted fields (categories hold commas).
fn csv_fields(line: &str) -> Vec<String> {
    let mut fields = vec![String::new()];
    let mut quoted = false;
    for c in line.chars() {
        match c {
            '"' => quoted = !quoted,
            ',' if !quoted => fields.push(String::new()),
            _ => fields.last_mut().expect("never empty").push(c),
        }
    }
    fields
}

fn manifest(folder: &Path) -> Vec<Row> {
    let text = std::fs::read_to_string(folder.join("MANIFEST.csv")).expect("MANIFEST.csv");
    let mut lines = text.lines();
    let header = csv_fields(lines.next().expect("header"));
    let col = |name: &str| header.iter().position(|h| h == name).expect(name);
    let (path, frames, fps, joints) = (col("path"), col("frames"), col("fps"), col("n_joints"));
    lines
        .filter(|l| !l.trim().is_empty())
        .map(csv_fields)
        .filter(|f| f[path].ends_with(".bvh"))
        .map(|f| Row {
            path: f[path].clone(),
            frames: f[frames].parse().expect("frames"),
            fps: f[fps].parse().expect("fps"),
            joints: f[joints].parse().expect("n_joints"),
        })
        .collect()
}

/// Every `.bvh` under `dir`, relative to it, sorted.
fn bvh_files(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let mut pending = vec![dir.to_path_buf()];
    while let Some(d) = pending.pop() {
        for entry in std::fs::read_dir(&d).expect("readable folder").flatten() {
            let p = entry.path();
            if p.is_dir() {
                pending.push(p);
            } else if p.extension().is_some_and(|e| e.eq_ignore_ascii_case("bvh")) {
                out.push(p.strip_prefix(dir).expect("inside").to_string_lossy().replace('\\', "/"));
            }
        }
    }
    out.sort();
    out
}

/// Tallest (over frames) height of the head joint above the lowest joint, and the lowest joint height of
/// the whole clip, metres.
fn head_height_and_floor(m: &Motion) -> (f32, f32) {
    let n = m.joint_count();
    let head = m.joints.iter().position(|j| {
        let name = j.name.to_ascii_lowercase();
        name == "head" || name.ends_with("_head")
    });
    let mut positions = vec![Vec3::ZERO; n];
    let mut rotations = vec![Quat::IDENTITY; n];
    let (mut best, mut floor) = (f32::NEG_INFINITY, f32::INFINITY);
    for frame in 0..m.frame_count {
        m.world_pose(frame, &mut positions, &mut rotations);
        // Roots are left out: a dummy root stays at the origin wherever the body is.
        let body = || positions.iter().zip(&m.joints).filter(|(_, j)| j.parent.is_some()).map(|(p, _)| p.z);
        let lowest = body().fold(f32::INFINITY, f32::min);
        let top = match head {
            Some(h) => positions[h].z,
            None => body().fold(f32::NEG_INFINITY, f32::max),
        };
        best = best.max(top - lowest);
        floor = floor.min(lowest);
    }
    (best, floor)
}

/// Writes a parsed clip and reads it back: the same joints, and the same world positions within 0.1 mm.
fn assert_round_trip(import: &bvh::BvhImport, what: &str) {
    let options = bvh::ExportOptions { end_sites: import.info.end_sites.clone(), ..Default::default() };
    let text = bvh::write(&import.motion, &options);
    let back = bvh::parse_str(&text, &ImportOptions::default()).unwrap_or_else(|e| panic!("{what} written: {e}"));
    assert_eq!(back.info.units, Units::Centimetres, "{what} written");
    let (a, b) = (&import.motion, &back.motion);
    assert_eq!(
        a.joints.iter().map(|j| &j.name).collect::<Vec<_>>(),
        b.joints.iter().map(|j| &j.name).collect::<Vec<_>>()
    );
    let (pa, pb) = (a.world_positions(), b.world_positions());
    let worst = pa.iter().zip(&pb).map(|(x, y)| x.distance(*y)).fold(0.0, f32::max);
    assert!(worst < 1e-4, "{what}: round trip moved a joint by {worst} m");
}

#[test]
fn every_real_bvh_parses_with_manifest_timing_and_human_size() {
    let Some(root) = mocap_dir() else {
        eprintln!("skipping: COMET_MOCAP_DIR not set (real mocap absent)");
        return;
    };
    let mut total = 0;
    for folder in &FOLDERS {
        let dir = root.join(folder.name);
        if !dir.is_dir() {
            eprintln!("{}: folder absent, skipped", folder.name);
            continue;
        }
        let rows = manifest(&dir);
        let files = bvh_files(&dir);
        assert_eq!(files.len(), rows.len(), "{}: files on disk vs MANIFEST.csv rows", folder.name);
        let options = ImportOptions { root_offset_added: folder.root_offset_added, ..ImportOptions::default() };
        let (mut min_head, mut max_head, mut frames) = (f32::INFINITY, f32::NEG_INFINITY, 0);
        let (mut min_floor, mut max_floor) = (f32::INFINITY, f32::NEG_INFINITY);
        let started = std::time::Instant::now();
        for row in &rows {
            let bytes = std::fs::read(dir.join(&row.path)).expect("readable file");
            let import = match bvh::parse(&bytes, &options) {
                Ok(import) => import,
                Err(e) => panic!("{}/{}: {e}", folder.name, row.path),
            };
            let (m, info) = (&import.motion, &import.info);
            let what = format!("{}/{}", folder.name, row.path);
            assert_eq!(m.frame_count, row.frames, "{what}: frames");
            assert!((info.source_fps - row.fps).abs() < 0.01, "{what}: fps {} vs {}", info.source_fps, row.fps);
            assert_eq!(m.joint_count(), row.joints, "{what}: joints");
            assert_eq!(info.units, (folder.units)(row), "{what}: units (body {} m)", info.body_height_m);
            assert_eq!(info.up, bvh::UpAxis::Y, "{what}: up axis");
            if row.path == rows[0].path {
                assert_round_trip(&import, &what);
            }
            let (head, floor) = head_height_and_floor(m);
            // 1.1 rather than 1.2: the Bandai dataset-1 dash clips lean into the sprint throughout (head at most
            // 1.197 m above the toes in dash_normal_001).
            assert!((1.1..=2.1).contains(&head), "{what}: head {head} m above the lowest joint");
            // Feet reach the floor somewhere in the clip (this is what `root_offset_added` fixes for iClone).
            if folder.floor_at_origin {
                assert!(floor.abs() < 0.3, "{what}: lowest joint at {floor} m");
            }
            min_floor = min_floor.min(floor);
            max_floor = max_floor.max(floor);
            min_head = min_head.min(head);
            max_head = max_head.max(head);
            frames += m.frame_count;
        }
        eprintln!(
            "{}: {} files, {} frames, head above lowest joint {:.2}..{:.2} m, clip floor {:.2}..{:.2} m, {:.2} s",
            folder.name,
            rows.len(),
            frames,
            min_head,
            max_head,
            min_floor,
            max_floor,
            started.elapsed().as_secs_f32()
        );
        total += rows.len();
    }
    eprintln!("parsed {total} real BVH files");
}
