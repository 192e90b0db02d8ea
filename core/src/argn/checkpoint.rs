//! ARGN checkpoints: a folder with `model.safetensors` (parameters and BatchNorm statistics by
//! name), `config.json` ([`ArgnConfig`]) and `normalization.json` ([`Normalization`]).
//!
//! Loading rebuilds the network of the saved config and checks every tensor it asks for:
//! present, right shape, right dtype (one float dtype throughout), finite; and that no tensor
//! is left over. Errors name the file and the tensor.

use super::data::Normalization;
use super::model::{Builder, Network};
use super::{Argn, ArgnConfig, ArgnError};
use candle::{DType, Device, Tensor};
use std::collections::HashMap;
use std::path::Path;

/// File name of the weights inside a checkpoint folder.
pub const MODEL_FILE: &str = "model.safetensors";
/// File name of the architecture config.
pub const CONFIG_FILE: &str = "config.json";
/// File name of the input/target normalisation.
pub const NORMALIZATION_FILE: &str = "normalization.json";

fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<(), ArgnError> {
    let text = serde_json::to_string_pretty(value).map_err(|source| ArgnError::Json {
        path: path.to_owned(),
        source,
    })?;
    std::fs::write(path, text + "\n").map_err(|source| ArgnError::Io {
        path: path.to_owned(),
        source,
    })
}

impl Argn {
    /// Writes the checkpoint folder `dir` (created if needed).
    ///
    /// ```
    /// use rgmp::argn::{Argn, ArgnConfig, Normalization, Preset};
    /// let dir = tempfile::tempdir().unwrap();
    /// let mut cfg = ArgnConfig::preset(Preset::Tiny);
    /// cfg.input_size = 32;
    /// let argn = Argn::new(&cfg, Normalization::default(), 1).unwrap();
    /// argn.save(dir.path()).unwrap();
    /// let back = Argn::load(dir.path()).unwrap();
    /// assert_eq!(back.config(), argn.config());
    /// ```
    pub fn save(&self, dir: &Path) -> Result<(), ArgnError> {
        write_folder(dir, self.config(), &self.norm, self.net.named_tensors())
    }

    /// Reads and checks the checkpoint folder `dir`.
    pub fn load(dir: &Path) -> Result<Self, ArgnError> {
        let config = ArgnConfig::from_json_file(&dir.join(CONFIG_FILE))?;
        let norm = Normalization::from_json_file(&dir.join(NORMALIZATION_FILE))?;
        let path = dir.join(MODEL_FILE);
        let bytes = std::fs::read(&path).map_err(|source| ArgnError::Io {
            path: path.clone(),
            source,
        })?;
        Argn::from_safetensors(&config, norm, &bytes, &path)
    }

    /// The network of `config` with the weights of a `model.safetensors` file's bytes; every
    /// tensor is checked (see [`Argn::load`]). `path` names the file in errors.
    pub fn from_safetensors(
        config: &ArgnConfig,
        norm: Normalization,
        bytes: &[u8],
        path: &Path,
    ) -> Result<Self, ArgnError> {
        let (tensors, dtype) = read_tensors(bytes, path)?;
        let path = path.to_path_buf();
        let net = Network::build(config, Builder::load(&path, tensors, dtype))?;
        Ok(Argn { net, norm })
    }
}

/// Writes a checkpoint folder `dir` (created if needed): `config.json` from `config`,
/// `normalization.json` and `model.safetensors` from the named tensors. Shared by ARGN and the
/// baselines.
pub(crate) fn write_folder<'a>(
    dir: &Path,
    config: &impl serde::Serialize,
    norm: &Normalization,
    tensors: impl Iterator<Item = (&'a str, &'a Tensor)>,
) -> Result<(), ArgnError> {
    std::fs::create_dir_all(dir).map_err(|source| ArgnError::Io {
        path: dir.to_owned(),
        source,
    })?;
    write_json(&dir.join(CONFIG_FILE), config)?;
    write_json(&dir.join(NORMALIZATION_FILE), norm)?;
    let tensors: HashMap<&str, Tensor> = tensors.map(|(n, t)| (n, t.clone())).collect();
    let path = dir.join(MODEL_FILE);
    candle::safetensors::save(&tensors, &path).map_err(|e| ArgnError::File {
        path,
        problem: e.to_string(),
    })
}

/// The tensors of a `model.safetensors` file's bytes by name, and the float dtype most of them
/// have (the network adopts it; a tensor of another dtype is then reported by name when it is
/// requested). `path` names the file in errors.
pub(crate) fn read_tensors(
    bytes: &[u8],
    path: &Path,
) -> Result<(HashMap<String, Tensor>, DType), ArgnError> {
    let path = path.to_path_buf();
    let st = safetensors::SafeTensors::deserialize(bytes).map_err(|e| ArgnError::File {
        path: path.clone(),
        problem: format!("not a valid safetensors file: {e}"),
    })?;
    let mut tensors = HashMap::new();
    let (mut f32s, mut f64s) = (0, 0);
    for (name, view) in st.tensors() {
        let t = candle::safetensors::Load::load(&view, &Device::Cpu).map_err(|e| {
            ArgnError::Checkpoint {
                path: path.clone(),
                tensor: name.clone(),
                problem: e.to_string(),
            }
        })?;
        match t.dtype() {
            DType::F32 => f32s += 1,
            DType::F64 => f64s += 1,
            other => {
                return Err(ArgnError::Checkpoint {
                    path,
                    tensor: name,
                    problem: format!("dtype {other:?}; checkpoints hold F32 or F64"),
                })
            }
        }
        tensors.insert(name, t);
    }
    let dtype = if f64s > f32s { DType::F64 } else { DType::F32 };
    Ok((tensors, dtype))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::argn::Preset;

    fn tiny() -> Argn {
        let mut cfg = ArgnConfig::preset(Preset::Tiny);
        cfg.input_size = 32;
        Argn::new(&cfg, Normalization::default(), 5).unwrap()
    }

    fn image() -> image::RgbImage {
        image::RgbImage::from_fn(40, 40, |x, y| {
            image::Rgb([(x * 6) as u8, (y * 6) as u8, 90])
        })
    }

    /// Rewrites `model.safetensors` in `dir` with `edit` applied to its tensors.
    fn edit_weights(dir: &Path, edit: impl FnOnce(&mut HashMap<String, Tensor>)) {
        let path = dir.join(MODEL_FILE);
        let mut t = candle::safetensors::load(&path, &Device::Cpu).unwrap();
        edit(&mut t);
        candle::safetensors::save(&t, &path).unwrap();
    }

    #[test]
    fn checkpoint_round_trip_gives_identical_predictions() {
        let dir = tempfile::tempdir().unwrap();
        let argn = tiny();
        argn.save(dir.path()).unwrap();
        for f in [MODEL_FILE, CONFIG_FILE, NORMALIZATION_FILE] {
            assert!(dir.path().join(f).is_file(), "{f} not written");
        }
        let back = Argn::load(dir.path()).unwrap();
        assert_eq!(back.parameter_count(), argn.parameter_count());
        assert_eq!(back.normalization(), argn.normalization());
        let (a, b) = (
            argn.predict(&image()).unwrap(),
            back.predict(&image()).unwrap(),
        );
        assert_eq!(a.joints, b.joints);
        assert_eq!(a.decay_maps, b.decay_maps);
    }

    #[test]
    fn nan_weight_is_reported_by_name() {
        let dir = tempfile::tempdir().unwrap();
        tiny().save(dir.path()).unwrap();
        let name = "stage2.block1.spatial.key_value.weight";
        edit_weights(dir.path(), |t| {
            let w = &t[name];
            let mut v = w.flatten_all().unwrap().to_vec1::<f32>().unwrap();
            v[3] = f32::NAN;
            let w = Tensor::from_vec(v, w.shape(), &Device::Cpu).unwrap();
            t.insert(name.into(), w);
        });
        let err = Argn::load(dir.path()).err().unwrap().to_string();
        assert!(err.contains(name) && err.contains("NaN"), "{err}");
        assert!(err.contains(MODEL_FILE), "{err}");
    }

    #[test]
    fn wrong_shape_missing_extra_and_dtype_are_reported() {
        type Edit = fn(&mut HashMap<String, Tensor>);
        let cases: [(&str, Edit, &str); 4] = [
            (
                "head.linear.bias",
                |t| {
                    t.insert(
                        "head.linear.bias".into(),
                        Tensor::zeros(7, DType::F32, &Device::Cpu).unwrap(),
                    );
                },
                "shape [7], expected [6]",
            ),
            (
                "fuse.alpha",
                |t| {
                    t.remove("fuse.alpha");
                },
                "missing",
            ),
            (
                "extra.tensor",
                |t| {
                    t.insert(
                        "extra.tensor".into(),
                        Tensor::zeros(1, DType::F32, &Device::Cpu).unwrap(),
                    );
                },
                "not part of a network",
            ),
            (
                "stem.norm.weight",
                |t| {
                    let w = t["stem.norm.weight"].to_dtype(DType::F64).unwrap();
                    t.insert("stem.norm.weight".into(), w);
                },
                "dtype F64, expected F32",
            ),
        ];
        for (name, edit, problem) in cases {
            let dir = tempfile::tempdir().unwrap();
            tiny().save(dir.path()).unwrap();
            edit_weights(dir.path(), edit);
            let err = Argn::load(dir.path()).err().unwrap().to_string();
            assert!(err.contains(name) && err.contains(problem), "{name}: {err}");
        }
    }

    #[test]
    fn broken_files_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        tiny().save(dir.path()).unwrap();
        std::fs::write(dir.path().join(MODEL_FILE), b"not safetensors").unwrap();
        let err = Argn::load(dir.path()).err().unwrap().to_string();
        assert!(
            err.contains(MODEL_FILE) && err.contains("safetensors"),
            "{err}"
        );
        std::fs::write(dir.path().join(CONFIG_FILE), b"{\"input_size\": 64}").unwrap();
        let err = Argn::load(dir.path()).err().unwrap().to_string();
        assert!(err.contains(CONFIG_FILE), "{err}");
        std::fs::remove_file(dir.path().join(NORMALIZATION_FILE)).unwrap();
        std::fs::write(dir.path().join(CONFIG_FILE), "").unwrap();
        let err = Argn::load(tempfile::tempdir().unwrap().path())
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains(CONFIG_FILE), "{err}");
    }
}
