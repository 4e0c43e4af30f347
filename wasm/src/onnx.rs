//! ONNX file reading: just enough protobuf to take the named float initializers (the weights) out of the
//! exported decoder (`models/FORMAT.md`, "Model file"), so the runtime loads the same file onnxruntime runs;
//! [`OnnxWeights`] hands them to the decoder's blocks as a weight source.

use std::collections::HashMap;

use crate::nn::{Init, WeightError, WeightSource};

/// Largest model file accepted (ours is a few MB).
pub const MAX_MODEL_BYTES: usize = 256 * 1024 * 1024;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OnnxError {
    #[error("model file is {0} bytes, more than the limit")]
    TooLarge(usize),
    #[error("not an ONNX model: {0} (at byte {1})")]
    Malformed(&'static str, usize),
    #[error("initializer `{name}` has data type {data_type}; only float32 is supported")]
    UnsupportedType { name: String, data_type: i32 },
    #[error("initializer `{name}` holds {got} values, its dims say {expected}")]
    SizeMismatch { name: String, expected: usize, got: usize },
    #[error("initializer `{0}` is stored as external data, which this loader does not read")]
    ExternalData(String),
}

/// One float tensor.
#[derive(Clone, Debug, PartialEq)]
pub struct Tensor {
    pub dims: Vec<usize>,
    pub data: Vec<f32>,
}

struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn varint(&mut self) -> Result<u64, OnnxError> {
        let mut value = 0u64;
        for shift in (0..64).step_by(7) {
            let b = *self.bytes.get(self.pos).ok_or(OnnxError::Malformed("truncated varint", self.pos))?;
            self.pos += 1;
            value |= ((b & 0x7f) as u64) << shift;
            if b & 0x80 == 0 {
                return Ok(value);
            }
        }
        Err(OnnxError::Malformed("varint too long", self.pos))
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], OnnxError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.bytes.len());
        let end = end.ok_or(OnnxError::Malformed("field runs past the end", self.pos))?;
        let s = &self.bytes[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    /// Next (field number, wire type, payload) where payload is the bytes for wire type 2, else empty and the
    /// scalar in `value`.
    fn field(&mut self) -> Result<Option<(u64, u8, &'a [u8], u64)>, OnnxError> {
        if self.pos >= self.bytes.len() {
            return Ok(None);
        }
        let tag = self.varint()?;
        let (field, wire) = (tag >> 3, (tag & 7) as u8);
        match wire {
            0 => Ok(Some((field, wire, &[], self.varint()?))),
            1 => {
                let b = self.take(8)?;
                Ok(Some((field, wire, b, 0)))
            }
            2 => {
                let n = self.varint()? as usize;
                Ok(Some((field, wire, self.take(n)?, 0)))
            }
            5 => {
                let b = self.take(4)?;
                Ok(Some((field, wire, b, 0)))
            }
            _ => Err(OnnxError::Malformed("unsupported wire type", self.pos)),
        }
    }
}

fn parse_tensor(bytes: &[u8]) -> Result<(String, Tensor), OnnxError> {
    let mut r = Reader { bytes, pos: 0 };
    let (mut dims, mut name, mut data_type, mut raw, mut floats) = (Vec::new(), String::new(), 0i32, None, Vec::new());
    let mut external = false;
    while let Some((field, wire, payload, value)) = r.field()? {
        match (field, wire) {
            (1, 0) => dims.push(value as usize),
            (1, 2) => {
                let mut p = Reader { bytes: payload, pos: 0 };
                while p.pos < payload.len() {
                    dims.push(p.varint()? as usize);
                }
            }
            (2, 0) => data_type = value as i32,
            (4, 2) => floats.extend(payload.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))),
            (4, 5) => floats.push(f32::from_le_bytes([payload[0], payload[1], payload[2], payload[3]])),
            (8, 2) => name = String::from_utf8_lossy(payload).into_owned(),
            (9, 2) => raw = Some(payload),
            (14, 0) => external = value == 1,
            _ => {}
        }
    }
    if external {
        return Err(OnnxError::ExternalData(name));
    }
    if data_type != 1 {
        return Err(OnnxError::UnsupportedType { name, data_type });
    }
    let data: Vec<f32> = match raw {
        Some(raw) => raw.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect(),
        None => floats,
    };
    let expected: usize = dims.iter().product();
    if expected != data.len() {
        return Err(OnnxError::SizeMismatch { name, expected, got: data.len() });
    }
    Ok((name, Tensor { dims, data }))
}

/// The float initializers of an ONNX model, by name. Non-float initializers (shape constants) are skipped.
pub fn initializers(bytes: &[u8]) -> Result<HashMap<String, Tensor>, OnnxError> {
    if bytes.len() > MAX_MODEL_BYTES {
        return Err(OnnxError::TooLarge(bytes.len()));
    }
    let mut out = HashMap::new();
    let mut model = Reader { bytes, pos: 0 };
    let mut saw_graph = false;
    while let Some((field, wire, payload, _)) = model.field()? {
        // ModelProto.graph = 7
        if field != 7 || wire != 2 {
            continue;
        }
        saw_graph = true;
        let mut graph = Reader { bytes: payload, pos: 0 };
        while let Some((gfield, gwire, tensor, _)) = graph.field()? {
            // GraphProto.initializer = 5
            if gfield == 5 && gwire == 2 {
                match parse_tensor(tensor) {
                    Ok((name, t)) => {
                        out.insert(name, t);
                    }
                    Err(OnnxError::UnsupportedType { .. }) => {}
                    Err(e) => return Err(e),
                }
            }
        }
    }
    if !saw_graph {
        return Err(OnnxError::Malformed("no graph", 0));
    }
    Ok(out)
}

/// The float initializers of an ONNX file as a [`WeightSource`]: each tensor is handed out once, checked against
/// the shape the asking block expects.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct OnnxWeights(HashMap<String, Tensor>);

impl OnnxWeights {
    pub fn read(bytes: &[u8]) -> Result<OnnxWeights, OnnxError> {
        Ok(OnnxWeights(initializers(bytes)?))
    }
}

impl From<HashMap<String, Tensor>> for OnnxWeights {
    fn from(initializers: HashMap<String, Tensor>) -> OnnxWeights {
        OnnxWeights(initializers)
    }
}

impl WeightSource for OnnxWeights {
    fn tensor(&mut self, name: &str, dims: &[usize], _init: Init) -> Result<Vec<f32>, WeightError> {
        let t = self.0.remove(name).ok_or_else(|| WeightError::Missing(name.to_string()))?;
        if t.dims != dims {
            return Err(WeightError::Shape { name: name.into(), expected: dims.to_vec(), got: t.dims });
        }
        Ok(t.data)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn varint(mut v: u64, out: &mut Vec<u8>) {
        loop {
            let b = (v & 0x7f) as u8;
            v >>= 7;
            if v == 0 {
                out.push(b);
                break;
            }
            out.push(b | 0x80);
        }
    }

    fn field(n: u64, wire: u64, payload: &[u8], out: &mut Vec<u8>) {
        varint(n << 3 | wire, out);
        varint(payload.len() as u64, out);
        out.extend_from_slice(payload);
    }

    #[test]
    fn reads_a_raw_float_initializer() {
        let mut tensor = Vec::new();
        varint(1 << 3, &mut tensor);
        varint(2, &mut tensor);
        varint(1 << 3, &mut tensor);
        varint(3, &mut tensor);
        varint(2 << 3, &mut tensor);
        varint(1, &mut tensor);
        field(8, 2, b"w", &mut tensor);
        let raw: Vec<u8> = (0..6).flat_map(|i| (i as f32).to_le_bytes()).collect();
        field(9, 2, &raw, &mut tensor);
        let mut graph = Vec::new();
        field(5, 2, &tensor, &mut graph);
        let mut model = Vec::new();
        varint(1 << 3, &mut model);
        varint(9, &mut model);
        field(7, 2, &graph, &mut model);
        let inits = initializers(&model).unwrap();
        assert_eq!(inits["w"].dims, vec![2, 3]);
        assert_eq!(inits["w"].data, vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
    }

    #[test]
    fn the_weight_source_checks_names_and_shapes_and_hands_each_tensor_out_once() {
        let tensor = Tensor { dims: vec![2, 3], data: (0..6).map(|i| i as f32).collect() };
        let mut source = OnnxWeights::from(HashMap::from([("w".to_string(), tensor.clone()), ("v".into(), tensor)]));
        assert_eq!(source.tensor("b", &[2], Init::SHIFT), Err(WeightError::Missing("b".into())));
        assert_eq!(source.tensor("w", &[2, 3], Init::SHIFT).unwrap()[5], 5.0);
        assert_eq!(source.tensor("w", &[2, 3], Init::SHIFT), Err(WeightError::Missing("w".into())));
        assert_eq!(
            source.tensor("v", &[3, 2], Init::SHIFT),
            Err(WeightError::Shape { name: "v".into(), expected: vec![3, 2], got: vec![2, 3] })
        );
    }

    #[test]
    fn garbage_is_an_error_not_a_panic() {
        for bytes in [&b""[..], b"\xff\xff\xff", b"{\"json\": true}", &[0x3a, 0xff, 0x01]] {
            assert!(initializers(bytes).is_err());
        }
    }
}
