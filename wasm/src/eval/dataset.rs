//! The prepared dataset as the evaluation reads it (`models/FORMAT.md`, "Dataset"): clip records, rows of
//! `poses.npy` / `roots.npy` / `positions.npy` read on demand, the engine's `PoseState` of a row, and the
//! deterministic choices of held-out poses, walking frames and normalisation statistics.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use glam::{Quat, Vec2, Vec3};

use crate::features::{wrap_angle, PoseState, Root, POSE_DIM, RGF_DIM};
use crate::skeleton::{self, JOINT_COUNT};

/// The environment variable naming a `comet prep` output folder.
pub const DATA_DIR_ENV: &str = "COMET_DATA_DIR";

#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: not a float32 C-order .npy file ({problem})")]
    Npy { path: PathBuf, problem: String },
    #[error("{path}: {problem}")]
    Clips { path: PathBuf, problem: String },
    #[error("row {row} is outside {what} ({rows} rows)")]
    Row { what: &'static str, row: usize, rows: usize },
    #[error("the dataset has no {0}")]
    Missing(String),
}

/// A float32 `.npy` file read row by row (the arrays are hundreds of MB; the evaluation needs a few rows).
pub struct NpyRows {
    path: PathBuf,
    file: File,
    data_offset: u64,
    pub rows: usize,
    pub row_len: usize,
}

impl NpyRows {
    pub fn open(path: &Path) -> Result<NpyRows, DatasetError> {
        let io = |e| DatasetError::Io { path: path.to_path_buf(), source: e };
        let bad = |problem: &str| DatasetError::Npy { path: path.to_path_buf(), problem: problem.to_string() };
        let mut file = File::open(path).map_err(io)?;
        let mut magic = [0u8; 8];
        file.read_exact(&mut magic).map_err(io)?;
        if &magic[..6] != b"\x93NUMPY" {
            return Err(bad("bad magic"));
        }
        let header_len = match magic[6] {
            1 => {
                let mut b = [0u8; 2];
                file.read_exact(&mut b).map_err(io)?;
                u16::from_le_bytes(b) as usize
            }
            2 | 3 => {
                let mut b = [0u8; 4];
                file.read_exact(&mut b).map_err(io)?;
                u32::from_le_bytes(b) as usize
            }
            _ => return Err(bad("unknown version")),
        };
        let mut header = vec![0u8; header_len];
        file.read_exact(&mut header).map_err(io)?;
        let header = String::from_utf8_lossy(&header);
        if !header.contains("'<f4'") {
            return Err(bad("dtype is not <f4"));
        }
        if header.contains("'fortran_order': True") {
            return Err(bad("Fortran order"));
        }
        let shape_text = header
            .split("'shape':")
            .nth(1)
            .and_then(|s| s.split('(').nth(1))
            .and_then(|s| s.split(')').next())
            .ok_or_else(|| bad("no shape"))?;
        let shape: Vec<usize> = shape_text
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(|s| s.parse::<usize>().map_err(|_| bad("bad shape")))
            .collect::<Result<_, _>>()?;
        let (&rows, rest) = shape.split_first().ok_or_else(|| bad("zero-dimensional"))?;
        let row_len = rest.iter().product::<usize>().max(1);
        let data_offset = (magic.len() + if magic[6] == 1 { 2 } else { 4 } + header_len) as u64;
        let size = file.metadata().map_err(io)?.len();
        if size < data_offset + (rows * row_len * 4) as u64 {
            return Err(bad("file shorter than its shape"));
        }
        Ok(NpyRows { path: path.to_path_buf(), file, data_offset, rows, row_len })
    }

    /// Rows `start .. start + count` into `out` (resized to fit).
    pub fn read(&mut self, start: usize, count: usize, out: &mut Vec<f32>) -> Result<(), DatasetError> {
        if start + count > self.rows {
            return Err(DatasetError::Row { what: "an .npy file", row: start + count, rows: self.rows });
        }
        let io = |e| DatasetError::Io { path: self.path.clone(), source: e };
        let mut bytes = vec![0u8; count * self.row_len * 4];
        self.file.seek(SeekFrom::Start(self.data_offset + (start * self.row_len * 4) as u64)).map_err(io)?;
        self.file.read_exact(&mut bytes).map_err(io)?;
        out.clear();
        out.extend(bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])));
        Ok(())
    }
}

/// The parts of a `clips.json` record the evaluation uses.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
pub struct ClipInfo {
    pub name: String,
    pub category: String,
    pub split: String,
    pub first_row: usize,
    pub frames: usize,
}

impl ClipInfo {
    /// Walking (straight or turning), the frames the reference GMM is fitted on (NOTES.md: "fitted on walking
    /// data"); running is left out.
    pub fn is_walking(&self) -> bool {
        self.category.starts_with("locomotion:") || self.category.starts_with("locomotion-turn:")
    }

    /// Clips that start from a standing pose (reaching and gestures).
    pub fn is_standing(&self) -> bool {
        crate::prep::starts_standing(&self.category)
    }
}

/// A held-out pose picked for a protocol, with where it came from (for the report).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PoseSource {
    pub clip: String,
    pub category: String,
    /// Frame inside the clip (row − first_row).
    pub frame: usize,
    pub row: usize,
}

pub struct Dataset {
    pub dir: PathBuf,
    pub clips: Vec<ClipInfo>,
    poses: NpyRows,
    roots: NpyRows,
    positions: NpyRows,
    scratch: Vec<f32>,
}

/// One dataset row as read from the three arrays.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    pub pose: [f32; POSE_DIM],
    pub root: Root,
    pub positions_in_world: [Vec3; JOINT_COUNT],
}

impl Dataset {
    /// The folder named by `COMET_DATA_DIR`, when set and present.
    pub fn dir_from_env() -> Option<PathBuf> {
        let dir = PathBuf::from(std::env::var_os(DATA_DIR_ENV)?);
        dir.join("clips.json").is_file().then_some(dir)
    }

    pub fn open(dir: &Path) -> Result<Dataset, DatasetError> {
        let clips_path = dir.join("clips.json");
        let text = std::fs::read_to_string(&clips_path)
            .map_err(|e| DatasetError::Io { path: clips_path.clone(), source: e })?;
        let clips: Vec<ClipInfo> = serde_json::from_str(&text)
            .map_err(|e| DatasetError::Clips { path: clips_path.clone(), problem: e.to_string() })?;
        let poses = NpyRows::open(&dir.join("poses.npy"))?;
        let roots = NpyRows::open(&dir.join("roots.npy"))?;
        let positions = NpyRows::open(&dir.join("positions.npy"))?;
        let shapes_ok = poses.row_len == POSE_DIM
            && roots.row_len == 3
            && positions.row_len == JOINT_COUNT * 3
            && roots.rows == poses.rows
            && positions.rows == poses.rows;
        if !shapes_ok {
            return Err(DatasetError::Npy {
                path: dir.to_path_buf(),
                problem: format!(
                    "row widths {}/{}/{} and counts {}/{}/{} do not match the format",
                    poses.row_len, roots.row_len, positions.row_len, poses.rows, roots.rows, positions.rows
                ),
            });
        }
        if let Some(c) = clips.iter().find(|c| c.first_row + c.frames > poses.rows) {
            return Err(DatasetError::Clips {
                path: clips_path,
                problem: format!("clip {} runs past the arrays", c.name),
            });
        }
        Ok(Dataset { dir: dir.to_path_buf(), clips, poses, roots, positions, scratch: Vec::new() })
    }

    pub fn rows(&self) -> usize {
        self.poses.rows
    }

    pub fn row(&mut self, row: usize) -> Result<Row, DatasetError> {
        let mut out =
            Row { pose: [0.0; POSE_DIM], root: Root::default(), positions_in_world: [Vec3::ZERO; JOINT_COUNT] };
        self.poses.read(row, 1, &mut self.scratch)?;
        out.pose.copy_from_slice(&self.scratch);
        self.roots.read(row, 1, &mut self.scratch)?;
        out.root = Root { pelvis_xy_in_world: Vec2::new(self.scratch[0], self.scratch[1]), yaw: self.scratch[2] };
        self.positions.read(row, 1, &mut self.scratch)?;
        for (j, p) in out.positions_in_world.iter_mut().enumerate() {
            *p = Vec3::from_slice(&self.scratch[j * 3..j * 3 + 3]);
        }
        Ok(out)
    }

    /// The engine state of a row, as the dataset stored it (world placement included).
    pub fn state(&mut self, row: usize) -> Result<PoseState, DatasetError> {
        Ok(state_from_row(&self.row(row)?))
    }

    /// World joint positions of every frame of `clip`, as stored.
    pub fn clip_positions(&mut self, clip: &ClipInfo) -> Result<Vec<[Vec3; JOINT_COUNT]>, DatasetError> {
        self.positions.read(clip.first_row, clip.frames, &mut self.scratch)?;
        Ok(self
            .scratch
            .chunks_exact(JOINT_COUNT * 3)
            .map(|row| std::array::from_fn(|j| Vec3::from_slice(&row[j * 3..j * 3 + 3])))
            .collect())
    }

    /// The first 133 pose channels (the RGF features) of rows `rows`, concatenated.
    pub fn rgf_features(&mut self, rows: &[usize]) -> Result<Vec<f32>, DatasetError> {
        let mut out = Vec::with_capacity(rows.len() * RGF_DIM);
        for &r in rows {
            self.poses.read(r, 1, &mut self.scratch)?;
            out.extend_from_slice(&self.scratch[..RGF_DIM]);
        }
        Ok(out)
    }

    /// Test-split clips with at least `min_frames` frames, sorted by name.
    pub fn test_clips(&self, min_frames: usize, filter: impl Fn(&ClipInfo) -> bool) -> Vec<ClipInfo> {
        let mut clips: Vec<ClipInfo> =
            self.clips.iter().filter(|c| c.split == "test" && c.frames >= min_frames && filter(c)).cloned().collect();
        clips.sort_by(|a, b| a.name.cmp(&b.name));
        clips
    }

    /// The `count` initial poses: the first stored frame of held-out test clips, half from walking clips and
    /// half from standing ones (reaching, gestures), each group sorted by name and sampled evenly.
    pub fn initial_pose_sources(&self, count: usize) -> Result<Vec<PoseSource>, DatasetError> {
        let walking = self.test_clips(1, ClipInfo::is_walking);
        let standing = self.test_clips(1, ClipInfo::is_standing);
        let n_walk = count.div_ceil(2);
        let mut out: Vec<PoseSource> = evenly(&walking, n_walk).into_iter().map(|c| source(c, 0)).collect();
        out.extend(evenly(&standing, count - n_walk).into_iter().map(|c| source(c, 0)));
        if out.len() < count {
            return Err(DatasetError::Missing(format!("{count} test clips for initial poses")));
        }
        Ok(out)
    }

    /// The `count` target poses of the multi-joint protocol: the middle frame of held-out test clips of every
    /// kind, sorted by name and sampled evenly (offset by half a step from the initial poses' sampling).
    pub fn target_pose_sources(&self, count: usize) -> Result<Vec<PoseSource>, DatasetError> {
        let clips = self.test_clips(2, |c| c.is_walking() || c.is_standing());
        let picked = evenly(&clips, count);
        if picked.len() < count {
            return Err(DatasetError::Missing(format!("{count} test clips for target poses")));
        }
        Ok(picked.into_iter().map(|c| source(c, c.frames / 2)).collect())
    }

    /// Rows of walking frames of the training split, at most `max_frames`, evenly strided (deterministic).
    pub fn walking_training_rows(&self, max_frames: usize) -> Vec<usize> {
        let all: Vec<usize> = self
            .clips
            .iter()
            .filter(|c| c.split == "train" && c.is_walking())
            .flat_map(|c| c.first_row..c.first_row + c.frames)
            .collect();
        if all.len() <= max_frames {
            return all;
        }
        (0..max_frames).map(|i| all[i * all.len() / max_frames]).collect()
    }

    /// Per-channel standard deviation (joint-major xyz, metres) of global joint positions in training windows,
    /// each window expressed relative to its first frame (pelvis XY at the origin, facing +X), as LAFAN1 does for
    /// L2P. Windows of at most 240 frames from the start of each training clip; at most `max_windows` clips,
    /// evenly sampled.
    pub fn position_std_m(&mut self, max_windows: usize) -> Result<[f32; JOINT_COUNT * 3], DatasetError> {
        let mut clips: Vec<ClipInfo> =
            self.clips.iter().filter(|c| c.split == "train" && c.frames > 0).cloned().collect();
        clips.sort_by(|a, b| a.name.cmp(&b.name));
        let picked = evenly(&clips, max_windows.min(clips.len()));
        let (mut sum, mut sum_sq, mut n) = ([0.0f64; JOINT_COUNT * 3], [0.0f64; JOINT_COUNT * 3], 0usize);
        let mut roots = Vec::new();
        let mut positions = Vec::new();
        for c in picked {
            let frames = c.frames.min(crate::prep::WINDOW_FRAMES);
            self.roots.read(c.first_row, frames, &mut roots)?;
            self.positions.read(c.first_row, frames, &mut positions)?;
            let origin = Vec2::new(roots[0], roots[1]);
            let to_origin = Quat::from_rotation_z(-roots[2]);
            for f in positions.chunks_exact(JOINT_COUNT * 3) {
                for j in 0..JOINT_COUNT {
                    let p = to_origin * (Vec3::from_slice(&f[j * 3..j * 3 + 3]) - origin.extend(0.0));
                    for (c, v) in p.to_array().into_iter().enumerate() {
                        sum[j * 3 + c] += v as f64;
                        sum_sq[j * 3 + c] += (v as f64) * (v as f64);
                    }
                }
                n += 1;
            }
        }
        if n == 0 {
            return Err(DatasetError::Missing("training clips".into()));
        }
        let mut std = [1.0f32; JOINT_COUNT * 3];
        for i in 0..JOINT_COUNT * 3 {
            let m = sum[i] / n as f64;
            std[i] = ((sum_sq[i] / n as f64 - m * m).max(0.0).sqrt() as f32).max(1e-3);
        }
        Ok(std)
    }
}

fn source(c: &ClipInfo, frame: usize) -> PoseSource {
    PoseSource { clip: c.name.clone(), category: c.category.clone(), frame, row: c.first_row + frame }
}

/// `count` items spread evenly over `items` (the middle of each of `count` equal parts).
pub fn evenly<T>(items: &[T], count: usize) -> Vec<&T> {
    if items.is_empty() {
        return Vec::new();
    }
    let count = count.min(items.len());
    (0..count).filter_map(|i| items.get((2 * i + 1) * items.len() / (2 * count))).collect()
}

/// The engine state of a dataset row: its pose features and root as stored, world rotations by forward
/// kinematics of the stored 6D rotations, and the stored world positions (equal to the FK positions up to float
/// rounding, since the dataset is on the canonical proportions).
pub fn state_from_row(row: &Row) -> PoseState {
    let mut state = PoseState {
        pose: row.pose,
        root: row.root,
        positions_in_world: row.positions_in_world,
        rotations_in_world: [Quat::IDENTITY; JOINT_COUNT],
    };
    let mut local = [Quat::IDENTITY; JOINT_COUNT];
    state.local_rotations(&mut local);
    let mut fk_positions = [Vec3::ZERO; JOINT_COUNT];
    let pelvis = state.pelvis_in_world();
    skeleton::forward_kinematics(
        &mut fk_positions,
        &mut state.rotations_in_world,
        pelvis,
        &local,
        &skeleton::rest_offsets_m(),
    );
    state
}

/// `state` moved rigidly in the world: rotated by `yaw` about the world Z axis through the origin, then
/// translated by `offset_xy`. Pose features live in the heading frame and do not change.
pub fn transformed(state: &PoseState, yaw: f32, offset_xy: Vec2) -> PoseState {
    let rotation = Quat::from_rotation_z(yaw);
    let offset = offset_xy.extend(0.0);
    let mut out = state.clone();
    out.root.yaw = wrap_angle(state.root.yaw + yaw);
    out.root.pelvis_xy_in_world = (rotation * state.root.pelvis_xy_in_world.extend(0.0)).truncate() + offset_xy;
    for p in out.positions_in_world.iter_mut() {
        *p = rotation * *p + offset;
    }
    for q in out.rotations_in_world.iter_mut() {
        *q = (rotation * *q).normalize();
    }
    out
}

/// The rigid move that puts `state`'s pelvis XY at the origin facing +X: (yaw, offset) for [`transformed`].
pub fn to_origin(state: &PoseState) -> (f32, Vec2) {
    let yaw = -state.root.yaw;
    let offset = -(Quat::from_rotation_z(yaw) * state.root.pelvis_xy_in_world.extend(0.0)).truncate();
    (yaw, offset)
}

/// `state` with its pelvis XY at the origin, facing +X.
pub fn at_origin(state: &PoseState) -> PoseState {
    let (yaw, offset) = to_origin(state);
    transformed(state, yaw, offset)
}

/// The synthetic initial pose used without a dataset: the canonical T-pose standing at the origin, facing +X.
pub fn standing_pose() -> PoseState {
    PoseState::from_local(&[Quat::IDENTITY; JOINT_COUNT], Vec3::new(0.0, 0.0, standing_pelvis_height_m()), None, 30.0)
}

/// Pelvis height of the canonical rest pose with its lowest foot joint on the floor.
pub fn standing_pelvis_height_m() -> f32 {
    let probe = PoseState::from_local(&[Quat::IDENTITY; JOINT_COUNT], Vec3::ZERO, None, 30.0);
    let lowest =
        skeleton::FOOT_JOINTS.iter().map(|j| probe.positions_in_world[j.index()].z).fold(f32::INFINITY, f32::min);
    -lowest
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_rows_read_back_what_npy_wrote() {
        let dir = std::env::temp_dir().join(format!("comet-eval-npy-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.npy");
        let data: Vec<f32> = (0..12).map(|i| i as f32 * 0.5).collect();
        std::fs::write(&path, crate::npy::to_bytes(&data, &[4, 3])).unwrap();
        let mut rows = NpyRows::open(&path).unwrap();
        assert_eq!((rows.rows, rows.row_len), (4, 3));
        let mut out = Vec::new();
        rows.read(1, 2, &mut out).unwrap();
        assert_eq!(out, data[3..9].to_vec());
        assert!(rows.read(3, 2, &mut out).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_state_rebuilt_from_its_row_matches_and_moves_rigidly() {
        let mut local = [Quat::IDENTITY; JOINT_COUNT];
        local[0] = Quat::from_rotation_z(0.7) * Quat::from_rotation_y(0.1);
        local[16] = Quat::from_rotation_x(0.5);
        let original = PoseState::from_local(&local, Vec3::new(2.0, -1.0, 0.9), None, 30.0);
        let row = Row { pose: original.pose, root: original.root, positions_in_world: original.positions_in_world };
        let rebuilt = state_from_row(&row);
        for j in 0..JOINT_COUNT {
            assert!(rebuilt.rotations_in_world[j].dot(original.rotations_in_world[j]).abs() > 1.0 - 1e-5);
        }
        let moved = at_origin(&rebuilt);
        assert!(moved.root.pelvis_xy_in_world.length() < 1e-5 && moved.root.yaw.abs() < 1e-5);
        // The moved state is the same body: its positions are what FK gives from its own features and root.
        let mut back = [Quat::IDENTITY; JOINT_COUNT];
        moved.local_rotations(&mut back);
        let fk = PoseState::from_local(&back, moved.pelvis_in_world(), None, 30.0);
        for j in 0..JOINT_COUNT {
            assert!((fk.positions_in_world[j] - moved.positions_in_world[j]).length() < 1e-4, "joint {j}");
        }
    }

    #[test]
    fn the_standing_pose_touches_the_floor() {
        let s = standing_pose();
        let lowest =
            skeleton::FOOT_JOINTS.iter().map(|j| s.positions_in_world[j.index()].z).fold(f32::INFINITY, f32::min);
        assert!(lowest.abs() < 1e-5);
    }

    #[test]
    fn evenly_spreads_and_caps() {
        let v: Vec<usize> = (0..10).collect();
        assert_eq!(evenly(&v, 2), vec![&2, &7]);
        assert_eq!(evenly(&v, 20).len(), 10);
        assert!(evenly::<usize>(&[], 3).is_empty());
    }
}
