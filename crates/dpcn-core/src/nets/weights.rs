//! Reading `.safetensors` weight files: named f32 tensors plus the string metadata that
//! `dpcn export-weights` writes (`kind` = "intention" or "pnse", `config` = the
//! network's config as JSON). Every failure names the file and the tensor.

use std::collections::HashMap;

use safetensors::{Dtype, SafeTensors};

use super::Linear;
use crate::error::{Error, Result};

/// All tensors of one file, as f32, by name, with the file's metadata.
#[derive(Debug, Clone)]
pub struct Weights {
    pub file: String,
    pub kind: String,
    pub config: serde_json::Value,
    tensors: HashMap<String, (Vec<usize>, Vec<f32>)>,
}

/// Largest size a network's config may give (2^20: any layer of a network that fits in
/// memory is far narrower).
pub const MAX_CONFIG_SIZE: usize = 1 << 20;

fn bad(file: &str, msg: impl Into<String>) -> Error {
    Error::config("weights", file, msg)
}

impl Weights {
    pub fn read(path: &str) -> Result<Weights> {
        let bytes = std::fs::read(path).map_err(|source| Error::Io {
            file: path.to_string(),
            source,
        })?;
        Weights::from_bytes(&bytes, path)
    }

    pub fn from_bytes(bytes: &[u8], file: &str) -> Result<Weights> {
        let (_, meta) = SafeTensors::read_metadata(bytes)
            .map_err(|e| bad(file, format!("not a safetensors file: {e}")))?;
        let st = SafeTensors::deserialize(bytes)
            .map_err(|e| bad(file, format!("not a safetensors file: {e}")))?;
        let info = meta.metadata().clone().unwrap_or_default();
        let kind = info.get("kind").cloned().ok_or_else(|| {
            bad(
                file,
                "no 'kind' in the metadata: write it with `dpcn export-weights`",
            )
        })?;
        let config = info
            .get("config")
            .ok_or_else(|| bad(file, "no 'config' in the metadata"))?;
        let config: serde_json::Value = serde_json::from_str(config)
            .map_err(|e| bad(file, format!("metadata 'config' is not JSON: {e}")))?;
        let mut tensors = HashMap::new();
        for (name, view) in st.tensors() {
            if view.dtype() != Dtype::F32 {
                return Err(bad(
                    file,
                    format!("tensor {name}: dtype {:?}, expected F32", view.dtype()),
                ));
            }
            let data: Vec<f32> = view
                .data()
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect();
            // A NaN or infinite weight makes every forward NaN, which would surface as
            // "probability NaN" far from its cause: name the file and the tensor here.
            if let Some(k) = data.iter().position(|v| !v.is_finite()) {
                return Err(bad(
                    file,
                    format!(
                        "tensor {name}: value {} at index {k}: weights must be finite",
                        data[k]
                    ),
                ));
            }
            tensors.insert(name, (view.shape().to_vec(), data));
        }
        Ok(Weights {
            file: file.to_string(),
            kind,
            config,
            tensors,
        })
    }

    /// Checks the kind, for a clear message when a PNSE file is given as the intention
    /// network or the other way round.
    pub fn expect_kind(&self, kind: &str) -> Result<()> {
        if self.kind == kind {
            Ok(())
        } else {
            Err(bad(
                &self.file,
                format!("holds a {} network, expected {kind}", self.kind),
            ))
        }
    }

    /// A size of the network's config (a layer width, the field of view), at most
    /// [`MAX_CONFIG_SIZE`]: the shapes built from it (`4 * lstm` rows, ...) then never
    /// overflow, and the range message shows the number as written.
    pub fn config_usize(&self, key: &str) -> Result<usize> {
        let v = self
            .config
            .get(key)
            .and_then(|v| v.as_u64())
            .ok_or_else(|| bad(&self.file, format!("config has no integer '{key}'")))?;
        if v > MAX_CONFIG_SIZE as u64 {
            return Err(bad(
                &self.file,
                format!("config '{key}' = {v}: at most {MAX_CONFIG_SIZE} is supported"),
            ));
        }
        Ok(v as usize)
    }

    pub fn config_str(&self, key: &str) -> Result<String> {
        self.config
            .get(key)
            .and_then(|v| v.as_str())
            .map(str::to_string)
            .ok_or_else(|| bad(&self.file, format!("config has no string '{key}'")))
    }

    /// Tensors given directly (torch's state dict, for weights that change during
    /// training), with the metadata of the file they were first read from.
    pub fn from_tensors(
        file: &str,
        kind: &str,
        config: serde_json::Value,
        tensors: HashMap<String, (Vec<usize>, Vec<f32>)>,
    ) -> Weights {
        Weights {
            file: file.to_string(),
            kind: kind.to_string(),
            config,
            tensors,
        }
    }

    pub fn has(&self, name: &str) -> bool {
        self.tensors.contains_key(name)
    }

    /// The tensor `name` with exactly `shape`.
    pub fn tensor(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>> {
        let (s, d) = self
            .tensors
            .get(name)
            .ok_or_else(|| bad(&self.file, format!("missing tensor {name}")))?;
        if s != shape {
            return Err(bad(
                &self.file,
                format!("tensor {name} has shape {s:?}, expected {shape:?}"),
            ));
        }
        Ok(d.clone())
    }

    /// A torch `nn.Linear` stored as `{prefix}.weight` [out, inp] and `{prefix}.bias`,
    /// laid out for the kernel.
    pub fn linear(&self, prefix: &str, inp: usize, out: usize, bias: bool) -> Result<Linear> {
        let w = self.tensor(&format!("{prefix}.weight"), &[out, inp])?;
        let b = if bias {
            Some(self.tensor(&format!("{prefix}.bias"), &[out])?)
        } else {
            None
        };
        Ok(Linear::from_torch(&w, b.as_deref(), inp, out))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A size past the bound is refused as written (`lstm = 2^62` used to wrap in the
    /// shape message, `4 * lstm` overflowing).
    #[test]
    fn config_sizes_past_the_bound_are_refused_as_written() {
        let w = Weights::from_tensors(
            "w.safetensors",
            "intention",
            serde_json::json!({"lstm": 1u64 << 62, "width": 64}),
            HashMap::new(),
        );
        let e = w.config_usize("lstm").unwrap_err().to_string();
        assert!(
            e.contains("w.safetensors")
                && e.contains("'lstm' = 4611686018427387904: at most 1048576"),
            "{e}"
        );
        assert_eq!(w.config_usize("width").unwrap(), 64);
    }
}
