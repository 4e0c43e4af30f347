//! Weight sources for the decoder's blocks (supplementary B.1, Table 1): each block's `load` asks a [`Weights`]
//! path for its named tensors, so a weight's name is written once whichever source answers: the exported ONNX
//! file (`onnx::OnnxWeights`) or seeded random values ([`SeededWeights`], the untrained model).

use std::fmt::Display;

use crate::rng::Rng;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WeightError {
    #[error("the model file lacks the weight `{0}`")]
    Missing(String),
    #[error("weight `{name}` has shape {got:?}, expected {expected:?}")]
    Shape { name: String, expected: Vec<usize>, got: Vec<usize> },
}

/// How a source without stored values makes a tensor (the seeded untrained model); stored sources ignore it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Init {
    /// Independent draws from N(mean, std²).
    Normal { mean: f32, std: f32 },
}

impl Init {
    /// A dense layer's weights: half of LeCun's normal, std `0.5 / √inputs`, so an untrained rollout stays tame.
    pub fn dense_weight(inputs: usize) -> Init {
        Init::Normal { mean: 0.0, std: 0.5 / (inputs as f32).sqrt() }
    }

    /// Biases and LayerNorm shifts: near zero.
    pub const SHIFT: Init = Init::Normal { mean: 0.0, std: 0.01 };
    /// LayerNorm gains: near one.
    pub const GAIN: Init = Init::Normal { mean: 1.0, std: 0.05 };
}

/// Where named tensors come from.
pub trait WeightSource {
    /// The row-major tensor `name` of shape `dims`.
    fn tensor(&mut self, name: &str, dims: &[usize], init: Init) -> Result<Vec<f32>, WeightError>;
}

/// A path into a [`WeightSource`] (candle's `VarBuilder`): [`Weights::pp`] descends one name component, so a
/// block loads `fc1.weight` under whatever prefix its parent gave it.
pub struct Weights<'a> {
    source: &'a mut dyn WeightSource,
    prefix: String,
}

impl<'a> Weights<'a> {
    pub fn new(source: &'a mut dyn WeightSource) -> Weights<'a> {
        Weights { source, prefix: String::new() }
    }

    /// The path `prefix.name`.
    pub fn pp(&mut self, name: impl Display) -> Weights<'_> {
        let prefix = if self.prefix.is_empty() { name.to_string() } else { format!("{}.{name}", self.prefix) };
        Weights { source: &mut *self.source, prefix }
    }

    /// The tensor `prefix.name` of shape `dims`.
    pub fn get(&mut self, name: &str, dims: &[usize], init: Init) -> Result<Vec<f32>, WeightError> {
        let full = if self.prefix.is_empty() { name.to_string() } else { format!("{}.{name}", self.prefix) };
        self.source.tensor(&full, dims, init)
    }
}

/// Seeded random tensors, drawn in the order the blocks ask for them: the same seed gives the same model.
pub struct SeededWeights {
    rng: Rng,
}

impl SeededWeights {
    pub fn new(seed: u64) -> SeededWeights {
        SeededWeights { rng: Rng::new(seed) }
    }
}

impl WeightSource for SeededWeights {
    fn tensor(&mut self, _name: &str, dims: &[usize], init: Init) -> Result<Vec<f32>, WeightError> {
        let Init::Normal { mean, std } = init;
        let mut data = vec![0.0; dims.iter().product()];
        self.rng.fill_normal(&mut data);
        data.iter_mut().for_each(|v| *v = *v * std + mean);
        Ok(data)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Records the names asked for.
    struct Names(Vec<String>);

    impl WeightSource for Names {
        fn tensor(&mut self, name: &str, dims: &[usize], _init: Init) -> Result<Vec<f32>, WeightError> {
            self.0.push(name.to_string());
            Ok(vec![0.0; dims.iter().product()])
        }
    }

    #[test]
    fn paths_join_their_components_with_dots() {
        let mut names = Names(Vec::new());
        let mut root = Weights::new(&mut names);
        root.get("head", &[1], Init::SHIFT).unwrap();
        root.pp("transformer").pp("layers").pp(3).pp("attn").get("q", &[2, 2], Init::SHIFT).unwrap();
        assert_eq!(names.0, ["head", "transformer.layers.3.attn.q"]);
    }

    #[test]
    fn the_same_seed_gives_the_same_tensors() {
        let draw = |seed| SeededWeights::new(seed).tensor("w", &[3, 4], Init::GAIN).unwrap();
        assert_eq!(draw(1), draw(1));
        assert_ne!(draw(1), draw(2));
        assert_eq!(draw(1).len(), 12);
    }
}
