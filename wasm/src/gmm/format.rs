//! The pose prior's files: scikit-learn's JSON and a compact binary (supplementary §C's style mixtures, written
//! by the trainer and by the app's "record as a style").
//!
//! # Serialisation
//! JSON: `{"weights": [K], "means": [[d] × K], "covariances": [[[d] × d] × K]}`, i.e. scikit-learn's
//! `weights_`, `means_`, `covariances_` written with numpy's `.tolist()` (the keys `weights_`, `means_`,
//! `covariances_` are accepted too), and optionally `"selection": [channel, …]` ([`Gmm::with_selection`]).
//! Binary (little-endian): `b"CGMM"`, `u32` version, `u32` K, `u32` d, then `f32` weights `[K]`, means
//! `[K, d]`, covariances `[K, d, d]`, each row-major (numpy's C order:
//! `np.concatenate([w.ravel(), m.ravel(), c.ravel()]).astype('<f4').tobytes()`). Version 1 ends there;
//! version 2 (written for a mixture with a selection) appends `u32` S and the S `u32` selection channels.

use serde::{Deserialize, Serialize};

use super::{check_len, Gmm, GmmError, GmmParams};

const BINARY_MAGIC: &[u8; 4] = b"CGMM";
const BINARY_VERSION: u32 = 1;
const BINARY_VERSION_SELECTION: u32 = 2;

impl Gmm {
    /// The JSON layout of the module docs, values written as `f32`.
    pub fn to_json(&self) -> String {
        let (k, d) = (self.components(), self.dim);
        let document = GmmJson::<f32> {
            weights: self.weights.clone(),
            means: self.means.chunks_exact(d).map(<[f32]>::to_vec).collect(),
            covariances: (0..k)
                .map(|c| self.covariances[c * d * d..(c + 1) * d * d].chunks_exact(d).map(<[f32]>::to_vec).collect())
                .collect(),
            selection: self.selection_channels().map(<[usize]>::to_vec),
        };
        // Serialising plain vectors of finite floats cannot fail.
        serde_json::to_string(&document).unwrap_or_default()
    }

    /// Reads the JSON layout of the module docs (scikit-learn's `weights_`, `means_`, `covariances_`).
    pub fn from_json(text: &str) -> Result<Gmm, GmmError> {
        let document: GmmJson<f64> = serde_json::from_str(text).map_err(|e| GmmError::Json(e.to_string()))?;
        let k = document.weights.len();
        let d = document.means.first().map_or(0, Vec::len);
        let mut params = GmmParams {
            dim: d,
            weights: document.weights,
            means: Vec::with_capacity(k * d),
            covariances: Vec::with_capacity(k * d * d),
        };
        check_len("means rows", k, document.means.len())?;
        check_len("covariances", k, document.covariances.len())?;
        for row in &document.means {
            check_len("means row", d, row.len())?;
            params.means.extend_from_slice(row);
        }
        for matrix in &document.covariances {
            check_len("covariance rows", d, matrix.len())?;
            for row in matrix {
                check_len("covariance row", d, row.len())?;
                params.covariances.extend_from_slice(row);
            }
        }
        let gmm = Gmm::from_params(&params)?;
        match document.selection {
            Some(channels) => gmm.with_selection(&channels),
            None => Ok(gmm),
        }
    }

    /// The binary layout of the module docs.
    pub fn to_bytes(&self) -> Vec<u8> {
        let (k, d) = (self.components(), self.dim);
        let selection = self.selection_channels().unwrap_or_default();
        let mut bytes = Vec::with_capacity(20 + 4 * (k + k * d + k * d * d + selection.len()));
        bytes.extend_from_slice(BINARY_MAGIC);
        let version = if selection.is_empty() { BINARY_VERSION } else { BINARY_VERSION_SELECTION };
        for header in [version, k as u32, d as u32] {
            bytes.extend_from_slice(&header.to_le_bytes());
        }
        for value in self.weights.iter().chain(&self.means).chain(&self.covariances) {
            bytes.extend_from_slice(&value.to_le_bytes());
        }
        if !selection.is_empty() {
            for &word in std::iter::once(&selection.len()).chain(selection) {
                bytes.extend_from_slice(&(word as u32).to_le_bytes());
            }
        }
        bytes
    }

    /// Reads the binary layout of the module docs.
    pub fn from_bytes(bytes: &[u8]) -> Result<Gmm, GmmError> {
        let (header, body) = bytes.split_at_checked(16).ok_or(GmmError::Binary("truncated header"))?;
        if &header[..4] != BINARY_MAGIC {
            return Err(GmmError::Binary("bad magic (expected CGMM)"));
        }
        let word = |i: usize| u32::from_le_bytes([header[i], header[i + 1], header[i + 2], header[i + 3]]);
        let version = word(4);
        if version != BINARY_VERSION && version != BINARY_VERSION_SELECTION {
            return Err(GmmError::Binary("unsupported version"));
        }
        let (k, d) = (word(8) as usize, word(12) as usize);
        let count = k
            .checked_mul(d)
            .and_then(|kd| kd.checked_mul(d))
            .and_then(|kdd| kdd.checked_add(k * d + k))
            .and_then(|n| n.checked_mul(4))
            .ok_or(GmmError::Binary("sizes overflow"))?;
        let (body, tail) =
            body.split_at_checked(count).ok_or(GmmError::Binary("body length does not match K and d"))?;
        let selection = match version {
            BINARY_VERSION if tail.is_empty() => Vec::new(),
            BINARY_VERSION_SELECTION => {
                let words: Vec<usize> =
                    tail.chunks_exact(4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize).collect();
                match words.split_first() {
                    Some((&s, channels)) if tail.len() % 4 == 0 && s > 0 && channels.len() == s => channels.to_vec(),
                    _ => return Err(GmmError::Binary("selection length does not match its count")),
                }
            }
            _ => return Err(GmmError::Binary("body length does not match K and d")),
        };
        let values: Vec<f64> =
            body.chunks_exact(4).map(|b| f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]]))).collect();
        let (weights, rest) = values.split_at(k);
        let (means, covariances) = rest.split_at(k * d);
        Gmm::from_params(&GmmParams {
            dim: d,
            weights: weights.to_vec(),
            means: means.to_vec(),
            covariances: covariances.to_vec(),
        })?
        .with_selection(&selection)
    }
}

#[derive(Serialize, Deserialize)]
struct GmmJson<T> {
    #[serde(alias = "weights_")]
    weights: Vec<T>,
    #[serde(alias = "means_")]
    means: Vec<Vec<T>>,
    #[serde(alias = "covariances_")]
    covariances: Vec<Vec<Vec<T>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    selection: Option<Vec<usize>>,
}
