//! The COMET decoder step p(δ | p, I, z) (supplementary B.1, Table 1), wired from the kernels in `nn/` with the
//! weights of the exported ONNX file and the metadata in `comet.json` (`models/FORMAT.md`, "Model file").
//!
//! Exact shortcuts (no approximation): inactive intention tokens are never keys, so their rows are never
//! computed; the last layer computes only the z row that the head reads.

use serde::{Deserialize, Serialize};

use crate::features::{DELTA_DIM, POSE_DIM};
use crate::intention::{Intention, TOKEN_COUNT, TOKEN_DIM};
use crate::nn::{
    self, AttentionScratch, Dense, LayerNorm, SeededWeights, SelfAttention, WeightError, WeightSource, Weights,
};
use crate::onnx::{OnnxError, OnnxWeights};

pub const LATENT_DIM: usize = 64;
/// Token slots: z, pose, 6 joints, orientation.
pub const SLOTS: usize = 2 + TOKEN_COUNT;

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("{0}")]
    Onnx(#[from] OnnxError),
    #[error("comet.json: {0}")]
    Metadata(String),
    #[error("{0}")]
    Weight(#[from] WeightError),
    #[error("unsupported architecture: {0}")]
    Architecture(String),
}

#[derive(Clone, Debug, Deserialize)]
pub struct Architecture {
    pub pose_dim: usize,
    pub delta_dim: usize,
    pub latent_dim: usize,
    pub d_model: usize,
    pub heads: usize,
    pub ffn: usize,
    pub transformer_layers: usize,
    pub mlp_layers: usize,
    pub mlp_width: usize,
}

#[derive(Clone, Debug, Deserialize)]
pub struct Stats {
    pub pose_mean: Vec<f32>,
    pub pose_std: Vec<f32>,
    pub delta_mean: Vec<f32>,
    pub delta_std: Vec<f32>,
    /// δ channels that never vary in the training data (the leaf joints' rotations, the tilt's zero yaw
    /// entry): the runtime writes their mean instead of de-standardising the prediction with the placeholder
    /// std of 1, which would let the decoder's small errors integrate into free-spinning hands, feet and head
    /// (models/FORMAT.md, "Constant channels"). Absent in older files: then the channels whose std is exactly
    /// the placeholder 1.
    #[serde(default)]
    pub delta_constant: Option<Vec<usize>>,
}

impl Stats {
    /// The constant δ channels, from the file's list or, without one, from the placeholder std.
    pub fn constant_delta_channels(&self) -> Vec<usize> {
        match &self.delta_constant {
            Some(list) => list.clone(),
            None => (0..self.delta_std.len()).filter(|&i| self.delta_std[i] == 1.0).collect(),
        }
    }
}

/// The parts of `comet.json` the runtime needs.
#[derive(Clone, Debug, Deserialize)]
pub struct Metadata {
    pub feature_layout_version: u32,
    pub fps: f32,
    pub architecture: Architecture,
    pub slot_encoding: Vec<Vec<f32>>,
    pub stats: Stats,
}

/// One residual pair of the pose MLP: `x += fc2(gelu(fc1(norm(x))))`.
struct Block {
    norm: LayerNorm,
    fc1: Dense,
    fc2: Dense,
}

impl Block {
    fn load(mut weights: Weights<'_>, width: usize) -> Result<Block, WeightError> {
        Ok(Block {
            norm: LayerNorm::load(weights.pp("norm"), width)?,
            fc1: Dense::load(weights.pp("fc1"), width, width)?,
            fc2: Dense::load(weights.pp("fc2"), width, width)?,
        })
    }
}

/// One pre-norm Transformer layer: `x += attn(norm1(x))`, then `x += ffn2(gelu(ffn1(norm2(x))))`.
struct Layer {
    norm1: LayerNorm,
    attention: SelfAttention,
    norm2: LayerNorm,
    ffn1: Dense,
    ffn2: Dense,
}

impl Layer {
    fn load(mut weights: Weights<'_>, a: &Architecture) -> Result<Layer, WeightError> {
        let d = a.d_model;
        Ok(Layer {
            norm1: LayerNorm::load(weights.pp("norm1"), d)?,
            attention: SelfAttention::load(weights.pp("attn"), d, a.heads)?,
            norm2: LayerNorm::load(weights.pp("norm2"), d)?,
            ffn1: Dense::load(weights.pp("ffn1"), d, a.ffn)?,
            ffn2: Dense::load(weights.pp("ffn2"), a.ffn, d)?,
        })
    }
}

/// Preallocated activations: one decoder step touches only these.
struct Scratch {
    mlp_x: Vec<f32>,
    mlp_h: Vec<f32>,
    mlp_g: Vec<f32>,
    x: Vec<f32>,
    n: Vec<f32>,
    attention: AttentionScratch,
    ffn: Vec<f32>,
    row: Vec<f32>,
    active_slots: [usize; SLOTS],
}

pub struct Decoder {
    pub arch: Architecture,
    z_embed: Dense,
    mlp_input: Dense,
    blocks: Vec<Block>,
    mlp_norm: LayerNorm,
    mlp_output: Dense,
    intention: Dense,
    layers: Vec<Layer>,
    final_norm: LayerNorm,
    head: Dense,
    slot_encoding: Vec<f32>,
    scratch: Scratch,
}

impl Decoder {
    pub fn from_onnx(onnx_bytes: &[u8], meta: &Metadata) -> Result<Decoder, ModelError> {
        Decoder::load(&mut OnnxWeights::read(onnx_bytes)?, meta)
    }

    /// The decoder of `meta`'s architecture with its weights from `source` (the names of `models/FORMAT.md`).
    pub fn load(source: &mut dyn WeightSource, meta: &Metadata) -> Result<Decoder, ModelError> {
        let a = meta.architecture.clone();
        if a.pose_dim != POSE_DIM || a.delta_dim != DELTA_DIM || a.latent_dim != LATENT_DIM {
            return Err(ModelError::Architecture(format!(
                "feature widths {}/{}/{} differ from this runtime's {POSE_DIM}/{DELTA_DIM}/{LATENT_DIM}",
                a.pose_dim, a.delta_dim, a.latent_dim
            )));
        }
        if a.heads == 0 || a.d_model % a.heads != 0 || a.mlp_layers < 2 || a.mlp_layers % 2 != 0 {
            return Err(ModelError::Architecture(format!(
                "heads {} / d_model {} / mlp_layers {}",
                a.heads, a.d_model, a.mlp_layers
            )));
        }
        let (d, w) = (a.d_model, a.mlp_width);
        let mut weights = Weights::new(source);
        let z_embed = Dense::load(weights.pp("z_embed"), a.latent_dim, d)?;
        let mut pose_mlp = weights.pp("pose_mlp");
        let mlp_input = Dense::load(pose_mlp.pp("input"), a.pose_dim, w)?;
        let blocks = (0..(a.mlp_layers - 2) / 2)
            .map(|i| Block::load(pose_mlp.pp("blocks").pp(i), w))
            .collect::<Result<Vec<_>, WeightError>>()?;
        let mlp_norm = LayerNorm::load(pose_mlp.pp("norm"), w)?;
        let mlp_output = Dense::load(pose_mlp.pp("output"), w, d)?;
        let mut transformer = weights.pp("transformer");
        let intention = Dense::load(transformer.pp("intention"), TOKEN_DIM, d)?;
        let layers = (0..a.transformer_layers)
            .map(|l| Layer::load(transformer.pp("layers").pp(l), &a))
            .collect::<Result<Vec<_>, WeightError>>()?;
        let final_norm = LayerNorm::load(transformer.pp("norm"), d)?;
        let head = Dense::load(weights.pp("head"), d, a.delta_dim)?;
        if meta.slot_encoding.len() != SLOTS || meta.slot_encoding.iter().any(|r| r.len() != d) {
            return Err(ModelError::Metadata(format!("slot_encoding must be {SLOTS} × {d}")));
        }
        let slot_encoding = meta.slot_encoding.iter().flatten().copied().collect();
        let scratch = Scratch {
            mlp_x: vec![0.0; w],
            mlp_h: vec![0.0; w],
            mlp_g: vec![0.0; w],
            x: vec![0.0; SLOTS * d],
            n: vec![0.0; SLOTS * d],
            attention: AttentionScratch::new(d, SLOTS),
            ffn: vec![0.0; a.ffn],
            row: vec![0.0; d],
            active_slots: [0; SLOTS],
        };
        Ok(Decoder {
            arch: a,
            z_embed,
            mlp_input,
            blocks,
            mlp_norm,
            mlp_output,
            intention,
            layers,
            final_norm,
            head,
            slot_encoding,
            scratch,
        })
    }

    /// Multiply-adds of one step with every intention token active (the worst case).
    pub fn flops_per_step(&self) -> usize {
        let a = &self.arch;
        let (d, w) = (a.d_model, a.mlp_width);
        let mlp = a.pose_dim * w + (a.mlp_layers - 2) * w * w + w * d;
        let per_layer_rows = |rows: usize| rows * (3 * d * d) + rows * (d * d + 2 * d * a.ffn);
        let layers =
            (a.transformer_layers - 1) * per_layer_rows(SLOTS) + SLOTS * 2 * d * d + (d * d + 2 * d * a.ffn) + d * d;
        2 * (mlp + layers + a.latent_dim * d + TOKEN_COUNT * TOKEN_DIM * d + d * a.delta_dim)
    }

    /// One decoder step on standardised inputs; writes the standardised δ. Allocates nothing.
    pub fn step(&mut self, delta_std: &mut [f32], pose_std: &[f32], intention: &Intention, z: &[f32]) {
        self.embed_pose(pose_std);
        self.attend(delta_std, intention, z);
    }

    /// The pose MLP (input projection, residual pairs, final norm) into the scratch, for [`Decoder::attend`].
    /// It depends on the pose alone, so guidance's two passes share it.
    fn embed_pose(&mut self, pose_std: &[f32]) {
        let s = &mut self.scratch;
        self.mlp_input.forward(&mut s.mlp_x, pose_std);
        for b in &self.blocks {
            b.norm.forward(&mut s.mlp_h, &s.mlp_x);
            b.fc1.forward(&mut s.mlp_g, &s.mlp_h);
            nn::gelu_in_place(&mut s.mlp_g);
            b.fc2.forward_add(&mut s.mlp_x, &s.mlp_g);
        }
        self.mlp_norm.forward(&mut s.mlp_h, &s.mlp_x);
    }

    /// The Transformer over the z, pose and active intention slots, after [`Decoder::embed_pose`].
    fn attend(&mut self, delta_std: &mut [f32], intention: &Intention, z: &[f32]) {
        let d = self.arch.d_model;
        let s = &mut self.scratch;

        // Active slots only: z, pose, and the intention tokens whose mask is set.
        let mut active = 0;
        for slot in 0..SLOTS {
            if slot < 2 || intention.mask[slot - 2] > 0.5 {
                s.active_slots[active] = slot;
                active += 1;
            }
        }
        for (r, &slot) in s.active_slots[..active].iter().enumerate() {
            let x = &mut s.x[r * d..(r + 1) * d];
            match slot {
                0 => self.z_embed.forward(x, z),
                1 => self.mlp_output.forward(x, &s.mlp_h),
                t => self.intention.forward(x, &intention.tokens[t - 2]),
            }
            for (v, e) in x.iter_mut().zip(&self.slot_encoding[slot * d..(slot + 1) * d]) {
                *v += e;
            }
        }

        let last = self.layers.len().saturating_sub(1);
        for (l, layer) in self.layers.iter().enumerate() {
            let query_rows = if l == last { 1 } else { active };
            for r in 0..active {
                layer.norm1.forward(&mut s.n[r * d..(r + 1) * d], &s.x[r * d..(r + 1) * d]);
            }
            layer.attention.project(&mut s.attention, &s.n[..active * d], active, query_rows);
            for r in 0..query_rows {
                let x = &mut s.x[r * d..(r + 1) * d];
                layer.attention.forward_add(x, &mut s.attention, r, active);
                layer.norm2.forward(&mut s.row, x);
                layer.ffn1.forward(&mut s.ffn, &s.row);
                nn::gelu_in_place(&mut s.ffn);
                layer.ffn2.forward_add(x, &s.ffn);
            }
        }
        self.final_norm.forward(&mut s.row, &s.x[..d]);
        self.head.forward(delta_std, &s.row);
    }
}

/// δ channels of the root's trajectory: the pelvis XY step and the turn (FORMAT.md, "Delta").
pub const TRAJECTORY_CHANNELS: usize = 3;

/// Intention guidance weights of [`Model::predict_guided`]; zero (the default) is the paper's plain decoder step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Guidance {
    /// On the pelvis XY step and the turn: where the character goes.
    pub trajectory: f32,
    /// On the pelvis height and the joint rotations: what the body does to reach.
    pub pose: f32,
}

impl Guidance {
    pub const OFF: Guidance = Guidance { trajectory: 0.0, pose: 0.0 };
    /// Weights beyond this extrapolate so far from the data that the motion breaks down.
    pub const MAX: f32 = 8.0;

    /// Clamped to 0…[`Guidance::MAX`]; a non-finite weight counts as 0.
    pub fn sanitised(self) -> Guidance {
        let clean = |w: f32| if w.is_finite() { w.clamp(0.0, Guidance::MAX) } else { 0.0 };
        Guidance { trajectory: clean(self.trajectory), pose: clean(self.pose) }
    }

    pub fn is_off(&self) -> bool {
        self.trajectory == 0.0 && self.pose == 0.0
    }
}

/// The decoder with its standardisation: raw features in, raw δ out.
pub struct Model {
    pub decoder: Decoder,
    pub meta: Metadata,
    pose_std: Vec<f32>,
    delta_std: Vec<f32>,
    /// δ(∅) of [`Model::predict_guided`].
    delta_std_unconditioned: Vec<f32>,
    /// [`Stats::constant_delta_channels`], resolved once.
    delta_constant: Vec<usize>,
}

impl Model {
    pub fn load(onnx_bytes: &[u8], metadata_json: &str) -> Result<Model, ModelError> {
        let meta: Metadata = serde_json::from_str(metadata_json).map_err(|e| ModelError::Metadata(e.to_string()))?;
        Model::from_parts(&mut OnnxWeights::read(onnx_bytes)?, meta)
    }

    /// An untrained model with Table 1's architecture and seeded random weights (small, so rollouts stay
    /// tame): for benchmarks and tests of the machinery, never for motion.
    pub fn untrained(seed: u64) -> Model {
        let arch = Architecture {
            pose_dim: POSE_DIM,
            delta_dim: DELTA_DIM,
            latent_dim: LATENT_DIM,
            d_model: 64,
            heads: 8,
            ffn: 64,
            transformer_layers: 4,
            mlp_layers: 16,
            mlp_width: 256,
        };
        let d = arch.d_model;
        let slot_encoding = (0..SLOTS)
            .map(|s| {
                (0..d)
                    .map(|c| {
                        let rate = (-(10000f64.ln()) * (c - c % 2) as f64 / d as f64).exp();
                        let a = s as f64 * rate;
                        (if c % 2 == 0 { a.sin() } else { a.cos() }) as f32
                    })
                    .collect()
            })
            .collect();
        // Tiny δ spread keeps an untrained rollout near its start pose.
        let stats = Stats {
            pose_mean: vec![0.0; POSE_DIM],
            pose_std: vec![1.0; POSE_DIM],
            delta_mean: vec![0.0; DELTA_DIM],
            delta_std: vec![1e-3; DELTA_DIM],
            delta_constant: Some(Vec::new()),
        };
        let meta = Metadata { feature_layout_version: 1, fps: 30.0, architecture: arch, slot_encoding, stats };
        match Model::from_parts(&mut SeededWeights::new(seed), meta) {
            Ok(m) => m,
            Err(e) => unreachable!("the untrained model is built to match its own architecture: {e}"),
        }
    }

    fn from_parts(source: &mut dyn WeightSource, meta: Metadata) -> Result<Model, ModelError> {
        let st = &meta.stats;
        if st.pose_mean.len() != POSE_DIM
            || st.pose_std.len() != POSE_DIM
            || st.delta_mean.len() != DELTA_DIM
            || st.delta_std.len() != DELTA_DIM
        {
            return Err(ModelError::Metadata("stats have the wrong widths".into()));
        }
        if st.pose_std.iter().chain(&st.delta_std).any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(ModelError::Metadata("stats hold a non-positive or non-finite std".into()));
        }
        let delta_constant = st.constant_delta_channels();
        if let Some(&bad) = delta_constant.iter().find(|&&i| i >= DELTA_DIM) {
            return Err(ModelError::Metadata(format!("constant δ channel {bad} is out of range")));
        }
        let decoder = Decoder::load(source, &meta)?;
        Ok(Model {
            decoder,
            meta,
            pose_std: vec![0.0; POSE_DIM],
            delta_std: vec![0.0; DELTA_DIM],
            delta_std_unconditioned: vec![0.0; DELTA_DIM],
            delta_constant,
        })
    }

    /// δ for the raw pose `pose`, the intention and the latent `z`, written into `delta` (raw units).
    pub fn predict(&mut self, delta: &mut [f32; DELTA_DIM], pose: &[f32; POSE_DIM], intention: &Intention, z: &[f32]) {
        self.predict_guided(delta, pose, intention, z, Guidance::OFF);
    }

    /// [`Model::predict`] with intention guidance (classifier-free guidance, Ho & Salimans 2022):
    /// `δ = δ(I) + w·(δ(I) − δ(∅))`, where δ(∅) is the same pose and z with every intention token masked out.
    /// Training masks all tokens of about one sample in nine, so δ(∅) is the model's own goal-free motion and
    /// `w > 0` amplifies what the intention changes: [`Guidance::trajectory`] on the root's step and turn,
    /// [`Guidance::pose`] on the rest. Without guidance, or without an active token, this is one plain decoder
    /// pass; otherwise the pose MLP is shared and only the Transformer runs twice.
    pub fn predict_guided(
        &mut self,
        delta: &mut [f32; DELTA_DIM],
        pose: &[f32; POSE_DIM],
        intention: &Intention,
        z: &[f32],
        guidance: Guidance,
    ) {
        let st = &self.meta.stats;
        for i in 0..POSE_DIM {
            self.pose_std[i] = (pose[i] - st.pose_mean[i]) / st.pose_std[i];
        }
        self.decoder.embed_pose(&self.pose_std);
        self.decoder.attend(&mut self.delta_std, intention, z);
        let guidance = guidance.sanitised();
        if !guidance.is_off() && intention.mask.iter().any(|&m| m > 0.5) {
            self.decoder.attend(&mut self.delta_std_unconditioned, &Intention::default(), z);
            for (i, (c, u)) in self.delta_std.iter_mut().zip(&self.delta_std_unconditioned).enumerate() {
                let w = if i < TRAJECTORY_CHANNELS { guidance.trajectory } else { guidance.pose };
                *c += w * (*c - u);
            }
        }
        for i in 0..DELTA_DIM {
            delta[i] = self.delta_std[i] * st.delta_std[i] + st.delta_mean[i];
        }
        for &i in &self.delta_constant {
            delta[i] = st.delta_mean[i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inputs(seed: u64) -> ([f32; POSE_DIM], Intention, Vec<f32>) {
        let mut rng = crate::rng::Rng::new(seed);
        let mut pose = [0.0; POSE_DIM];
        rng.fill_normal(&mut pose);
        let mut z = vec![0.0; LATENT_DIM];
        rng.fill_normal(&mut z);
        let mut intention = Intention::default();
        intention.tokens[0] = [0.6, -0.2, 0.0];
        intention.tokens[TOKEN_COUNT - 1] = [-0.3, 0.5, 0.0];
        intention.mask[0] = 1.0;
        intention.mask[TOKEN_COUNT - 1] = 1.0;
        (pose, intention, z)
    }

    #[test]
    fn guidance_extrapolates_from_the_goal_free_prediction() {
        let mut model = Model::untrained(3);
        let (pose, intention, z) = inputs(4);
        let (mut with, mut without, mut guided) = ([0.0; DELTA_DIM], [0.0; DELTA_DIM], [0.0; DELTA_DIM]);
        model.predict(&mut with, &pose, &intention, &z);
        model.predict(&mut without, &pose, &Intention::default(), &z);
        let guidance = Guidance { trajectory: 3.0, pose: 0.5 };
        model.predict_guided(&mut guided, &pose, &intention, &z, guidance);
        let constant = model.meta.stats.constant_delta_channels();
        let mut moved = 0;
        for i in (0..DELTA_DIM).filter(|i| !constant.contains(i)) {
            let w = if i < TRAJECTORY_CHANNELS { guidance.trajectory } else { guidance.pose };
            let expected = with[i] + w * (with[i] - without[i]);
            let tolerance = 1e-5 * (1.0 + expected.abs()) + 1e-6 * model.meta.stats.delta_std[i];
            assert!((guided[i] - expected).abs() <= tolerance, "channel {i}: {} vs {expected}", guided[i]);
            moved += usize::from((with[i] - without[i]).abs() > 1e-9);
        }
        assert!(moved > DELTA_DIM / 2, "the intention should change most channels ({moved})");
    }

    #[test]
    fn no_guidance_or_no_goal_is_the_plain_step() {
        let mut model = Model::untrained(5);
        let (pose, intention, z) = inputs(6);
        let (mut plain, mut off) = ([0.0; DELTA_DIM], [0.0; DELTA_DIM]);
        model.predict(&mut plain, &pose, &intention, &z);
        model.predict_guided(&mut off, &pose, &intention, &z, Guidance::OFF);
        assert_eq!(plain, off);
        let free = Intention::default();
        model.predict(&mut plain, &pose, &free, &z);
        model.predict_guided(&mut off, &pose, &free, &z, Guidance { trajectory: 4.0, pose: 4.0 });
        assert_eq!(plain, off);
        // Non-finite weights count as none rather than poisoning δ.
        model.predict_guided(&mut off, &pose, &intention, &z, Guidance { trajectory: f32::NAN, pose: f32::INFINITY });
        assert!(off.iter().all(|v| v.is_finite()));
    }
}
