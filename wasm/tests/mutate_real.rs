//! Property test on the stable toolchain: real clips (BVH and ASF/AMC under `COMET_MOCAP_DIR`), mutated by a
//! seeded generator, go through the whole import (parse, retarget, resample to 30 fps); every outcome must be a
//! typed error with a message, or a finite motion. A bounded number of mutations per run (no clock), so it
//! takes the same work on every machine; `COMET_MUTATIONS` raises it for a longer hunt. A crashing input is
//! written to `target/mutate-real-crash-*` with its seed; reduce it to a synthetic case before committing it
//! to `tests/corpus/` (real clips never enter the repository). The committed corpus runs even without the data.

use std::path::{Path, PathBuf};

use comet::asf;
use comet::bvh::ImportOptions;
use comet::import;
use comet::limits;

/// A tiny deterministic generator, so a failure reproduces from its seed.
struct XorShift(u64);

impl XorShift {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next() % n as u64) as usize
        }
    }
}

/// Tokens that reach the edge cases: budget limits, extremes, structure.
const TOKENS: [&str; 22] = [
    "{",
    "}",
    "JOINT x",
    "End Site",
    "OFFSET",
    "CHANNELS 6",
    "Frames: 4000000",
    "Frame Time: 1e-30",
    "Frame Time: 1e5",
    "9e8",
    "-9e8",
    "1e-30",
    "0",
    "nan",
    "inf",
    "3e38",
    "\n",
    "\r\n",
    "\u{1b}[31m",
    "begin",
    "end",
    "root",
];

/// One to four mutations: byte flips, cuts, duplicated spans (amplification), inserted tokens, digit swaps.
fn mutate(bytes: &mut Vec<u8>, rng: &mut XorShift) {
    for _ in 0..1 + rng.below(4) {
        let at = rng.below(bytes.len() + 1);
        match rng.below(6) {
            0 => {
                if let Some(b) = bytes.get_mut(at) {
                    *b = rng.next() as u8;
                }
            }
            1 => {
                let end = (at + rng.below(400)).min(bytes.len());
                bytes.drain(at..end);
            }
            2 => {
                let end = (at + rng.below(2000)).min(bytes.len());
                let copy = bytes[at..end].to_vec();
                let to = rng.below(bytes.len() + 1);
                bytes.splice(to..to, copy);
            }
            3 => {
                let token = TOKENS[rng.below(TOKENS.len())];
                bytes.splice(at..at, format!(" {token} ").into_bytes());
            }
            4 => bytes.truncate(at),
            _ => {
                if let Some(b) = bytes.get_mut(at) {
                    *b = b"0123456789.-+eE \n"[rng.below(17)];
                }
            }
        }
    }
}

/// What must hold of any import result.
fn check(result: Result<comet::motion::Motion, String>, what: &str) -> bool {
    match result {
        Ok(motion) => {
            assert!(motion.frame_count <= limits::MAX_FRAMES, "{what}: {} frames", motion.frame_count);
            assert!(motion.world_positions().iter().all(|p| p.is_finite()), "{what}: non-finite output");
            true
        }
        Err(message) => {
            assert!(!message.is_empty(), "{what}: empty message");
            assert!(!message.chars().any(|c| c.is_control()), "{what}: control characters in {message:?}");
            false
        }
    }
}

fn canonical(source: Result<import::SourceMotion, import::ImportError>) -> Result<comet::motion::Motion, String> {
    let source = source.map_err(|e| e.to_string())?;
    let canonical = import::to_canonical(source).map_err(|e| e.to_string())?;
    Ok(canonical.motion.resampled(limits::CANONICAL_FPS))
}

fn bvh_pipeline(bytes: &[u8]) -> Result<comet::motion::Motion, String> {
    canonical(import::read_bvh(bytes, &ImportOptions::default()))
}

fn amc_pipeline(asf_bytes: &[u8], amc_bytes: &[u8]) -> Result<comet::motion::Motion, String> {
    let motion = asf::import(asf_bytes, amc_bytes, asf::AMC_DEFAULT_FPS).map_err(|e| e.to_string())?;
    let source = import::SourceMotion { motion, bvh_info: None, format: "asf/amc", dropped_calibration_frame: false };
    let canonical = import::to_canonical(source).map_err(|e| e.to_string())?;
    Ok(canonical.motion.resampled(limits::CANONICAL_FPS))
}

/// Runs `f` on `input`; on a panic writes the input beside the build with its seed and fails.
fn guarded(input: &[u8], name: &str, seed: u64, f: impl FnOnce() -> bool) -> bool {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(parsed) => parsed,
        Err(_) => {
            let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("target/mutate-real-crash-{seed:x}"));
            let _ = std::fs::write(&path, input);
            panic!("{name}, seed {seed:#x}: panicked; input written to {}", path.display());
        }
    }
}

fn files_with(dir: &Path, ext: &str, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    let mut entries: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    for path in entries {
        if path.is_dir() {
            files_with(&path, ext, out);
        } else if path.extension().is_some_and(|x| x.eq_ignore_ascii_case(ext)) {
            out.push(path);
        }
    }
}

/// A few clips of every folder: the first, middle and last file, so every rig is mutated.
fn spread(mut files: Vec<PathBuf>, per_folder: usize) -> Vec<PathBuf> {
    let mut out = Vec::new();
    files.sort();
    let mut by_folder: std::collections::BTreeMap<PathBuf, Vec<PathBuf>> = Default::default();
    for f in files {
        by_folder.entry(f.parent().map(Path::to_path_buf).unwrap_or_default()).or_default().push(f);
    }
    for (_, group) in by_folder {
        let take = per_folder.min(group.len());
        for k in 0..take {
            let index = if take <= 1 { 0 } else { k * (group.len() - 1) / (take - 1) };
            out.push(group[index].clone());
        }
    }
    out.dedup();
    out
}

fn mutations_per_clip() -> usize {
    std::env::var("COMET_MUTATIONS").ok().and_then(|v| v.parse().ok()).unwrap_or(12)
}

/// Smaller clips keep each mutation cheap: only files under 400 kB are mutated.
fn small(path: &Path) -> bool {
    std::fs::metadata(path).is_ok_and(|m| m.len() < 400_000)
}

#[test]
fn mutated_real_bvh_clips_import_or_fail_cleanly() {
    let Some(dir) = std::env::var_os("COMET_MOCAP_DIR").map(PathBuf::from).filter(|d| d.is_dir()) else {
        eprintln!("skipping: COMET_MOCAP_DIR not set (real mocap absent)");
        return;
    };
    let mut files = Vec::new();
    files_with(&dir, "bvh", &mut files);
    files.retain(|p| small(p));
    let files = spread(files, 3);
    assert!(!files.is_empty(), "no BVH files under {}", dir.display());
    let (mut parsed, mut rejected) = (0usize, 0usize);
    for (i, path) in files.iter().enumerate() {
        let original = std::fs::read(path).unwrap();
        assert!(check(bvh_pipeline(&original), &path.display().to_string()), "{}: the clip itself", path.display());
        for m in 0..mutations_per_clip() {
            let seed = 0x9e37_79b9_7f4a_7c15 ^ ((i as u64) << 32 | m as u64);
            let mut rng = XorShift(seed);
            let mut bytes = original.clone();
            mutate(&mut bytes, &mut rng);
            let name = path.display().to_string();
            if guarded(&bytes, &name, seed, || check(bvh_pipeline(&bytes), &name)) {
                parsed += 1;
            } else {
                rejected += 1;
            }
        }
    }
    eprintln!("mutated BVH: {} clips, {parsed} imported, {rejected} refused", files.len());
    assert!(parsed > 0 && rejected > 0, "{parsed} imported, {rejected} refused: the mutations miss the parser");
}

#[test]
fn mutated_real_asf_amc_clips_import_or_fail_cleanly() {
    let Some(dir) = std::env::var_os("COMET_MOCAP_DIR").map(PathBuf::from).filter(|d| d.is_dir()) else {
        eprintln!("skipping: COMET_MOCAP_DIR not set (real mocap absent)");
        return;
    };
    let mut amcs = Vec::new();
    files_with(&dir, "amc", &mut amcs);
    amcs.retain(|p| small(p));
    let amcs = spread(amcs, 4);
    let mut asfs = Vec::new();
    files_with(&dir, "asf", &mut asfs);
    let (mut parsed, mut rejected, mut clips) = (0usize, 0usize, 0usize);
    for (i, amc_path) in amcs.iter().enumerate() {
        // The skeleton whose stem prefixes the motion's name (HDM05: `HDM_bd.asf` for `HDM_bd_walk_001_120.amc`).
        let amc_name = amc_path.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
        let Some(asf_path) = asfs
            .iter()
            .filter(|a| a.file_stem().is_some_and(|s| amc_name.starts_with(&*s.to_string_lossy())))
            .max_by_key(|a| a.as_os_str().len())
        else {
            continue;
        };
        clips += 1;
        let (asf_bytes, amc_bytes) = (std::fs::read(asf_path).unwrap(), std::fs::read(amc_path).unwrap());
        let name = amc_path.display().to_string();
        assert!(check(amc_pipeline(&asf_bytes, &amc_bytes), &name), "{name}: the clip itself");
        for m in 0..mutations_per_clip() {
            let seed = 0x2545_f491_4f6c_dd1d ^ ((i as u64) << 32 | m as u64);
            let mut rng = XorShift(seed);
            let (mut a, mut b) = (asf_bytes.clone(), amc_bytes.clone());
            // Mostly the motion, sometimes the skeleton.
            if rng.below(4) == 0 {
                mutate(&mut a, &mut rng);
            } else {
                mutate(&mut b, &mut rng);
            }
            let mut both = a.clone();
            both.extend_from_slice(b"\n#---- AMC ----\n");
            both.extend_from_slice(&b);
            if guarded(&both, &name, seed, || check(amc_pipeline(&a, &b), &name)) {
                parsed += 1;
            } else {
                rejected += 1;
            }
        }
    }
    assert!(clips > 0, "no ASF/AMC pairs under {}", dir.display());
    eprintln!("mutated ASF/AMC: {clips} clips, {parsed} imported, {rejected} refused");
    assert!(parsed > 0 && rejected > 0, "{parsed} imported, {rejected} refused: the mutations miss the parser");
}

/// The committed crash corpus: inputs that once panicked, trapped or ran away, each reduced to a synthetic
/// file. BVH files go through the BVH import; `*.asf` + `*.amc` pairs with the same stem through ASF/AMC.
#[test]
fn the_crash_corpus_imports_or_fails_cleanly() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/corpus");
    let mut bvhs = Vec::new();
    files_with(&dir, "bvh", &mut bvhs);
    assert!(!bvhs.is_empty(), "no corpus under {}", dir.display());
    for path in &bvhs {
        let bytes = std::fs::read(path).unwrap();
        let name = path.display().to_string();
        guarded(&bytes, &name, 0, || check(bvh_pipeline(&bytes), &name));
    }
    let mut amcs = Vec::new();
    files_with(&dir, "amc", &mut amcs);
    for amc in &amcs {
        let asf_path = amc.with_extension("asf");
        let (a, b) = (std::fs::read(&asf_path).unwrap(), std::fs::read(amc).unwrap());
        let name = amc.display().to_string();
        guarded(&b, &name, 0, || check(amc_pipeline(&a, &b), &name));
    }
}
