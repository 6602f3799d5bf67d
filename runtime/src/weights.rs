//! Safetensors weights, memory-mapped. Tensors are converted to f32 on request
//! (f32, f16, bf16 and f64 are accepted) and every request is recorded, so a loader
//! can reject tensors that the file holds but the model never used ([`Weights::check_unused`]).
//! [`Weights::pp`] gives a loader a view under one name prefix, so a module's loader names
//! its tensors as the PyTorch module does (`conv.weight`, `bn.running_mean`).
use crate::error::{Error, Result};
use safetensors::{Dtype, SafeTensors};
use std::cell::RefCell;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// An opened `.safetensors` file.
pub struct Weights {
    path: PathBuf,
    map: memmap2::Mmap,
    names: Vec<String>,
    metadata: BTreeMap<String, String>,
    used: RefCell<BTreeSet<String>>,
}

/// A tensor converted to f32, row-major.
#[derive(Clone, Debug)]
pub struct HostTensor {
    /// Dimensions, outermost first (NCHW for activations, [cout, cin, kh, kw] for conv weights).
    pub shape: Vec<usize>,
    /// The values; as many as the product of `shape`.
    pub data: Vec<f32>,
}

impl HostTensor {
    /// A tensor of `shape` holding `data` (checked in debug builds).
    pub fn new(shape: Vec<usize>, data: Vec<f32>) -> Self {
        debug_assert_eq!(shape.iter().product::<usize>(), data.len());
        HostTensor { shape, data }
    }
    /// A tensor of `shape` filled with zeros.
    pub fn zeros(shape: Vec<usize>) -> Self {
        let n = shape.iter().product();
        HostTensor { shape, data: vec![0.0; n] }
    }
    /// Number of elements.
    pub fn numel(&self) -> usize {
        self.data.len()
    }

    /// The first element that is NaN or infinite: its flat index and value.
    pub fn first_non_finite(&self) -> Option<(usize, f32)> {
        self.data.iter().position(|v| !v.is_finite()).map(|i| (i, self.data[i]))
    }

    /// `flat` as a multi-dimensional index of this shape, e.g. `[3, 0, 1, 2]`.
    pub fn index_of(&self, flat: usize) -> Vec<usize> {
        let mut rest = flat;
        let mut idx = vec![0; self.shape.len()];
        for (d, &n) in self.shape.iter().enumerate().rev() {
            if n > 0 {
                idx[d] = rest % n;
                rest /= n;
            }
        }
        idx
    }

    /// Fails when an element is NaN or infinite, naming `what`, the element and its value: a
    /// network output or input that is not finite is a broken model or input, never a result.
    /// One pass over host memory, negligible beside the dispatch that produced it.
    pub fn check_finite(&self, what: &str) -> Result<()> {
        match self.first_non_finite() {
            None => Ok(()),
            Some((i, v)) => Err(Error::invalid(format!(
                "{what} has a non-finite value ({v}) at index {:?} of shape {:?}; the weights or the input are broken",
                self.index_of(i),
                self.shape
            ))),
        }
    }
}

impl Weights {
    /// Map and validate the file at `path`: the header is parsed here, tensors are read
    /// on request.
    pub fn open(path: impl AsRef<Path>) -> Result<Weights> {
        let path = path.as_ref().to_path_buf();
        if path.is_dir() {
            return Err(Error::File {
                path,
                reason: "is a directory, not a safetensors file".into(),
            });
        }
        let file = std::fs::File::open(&path)
            .map_err(|e| Error::File { path: path.clone(), reason: format!("cannot open: {e}") })?;
        // SAFETY: the file is only read; a concurrent writer could change bytes under us, which
        // at worst gives wrong numbers, the same as reading a file that is being rewritten.
        let map = unsafe { memmap2::Mmap::map(&file) }
            .map_err(|e| Error::File { path: path.clone(), reason: format!("cannot map: {e}") })?;
        let (names, metadata) = {
            let st = SafeTensors::deserialize(&map).map_err(|e| Error::File {
                path: path.clone(),
                reason: format!("not a valid safetensors file ({e}); is it truncated or corrupt?"),
            })?;
            let mut names: Vec<String> = st.names().into_iter().cloned().collect();
            names.sort();
            let (_, meta) = SafeTensors::read_metadata(&map).map_err(|e| Error::File {
                path: path.clone(),
                reason: format!("bad safetensors header: {e}"),
            })?;
            let metadata: BTreeMap<String, String> =
                meta.metadata().clone().map(|m| m.into_iter().collect()).unwrap_or_default();
            (names, metadata)
        };
        Ok(Weights {
            path,
            map,
            names,
            metadata,
            used: RefCell::new(BTreeSet::new()),
        })
    }

    /// The file, as opened; every error names it.
    pub fn path(&self) -> &Path {
        &self.path
    }
    /// Every tensor name in the file, sorted.
    pub fn names(&self) -> &[String] {
        &self.names
    }
    /// The header's `__metadata__` string map (empty if it has none).
    pub fn metadata(&self) -> &BTreeMap<String, String> {
        &self.metadata
    }
    /// Whether the file holds a tensor called `name`.
    pub fn contains(&self, name: &str) -> bool {
        self.names.binary_search_by(|n| n.as_str().cmp(name)).is_ok()
    }

    fn st(&self) -> SafeTensors<'_> {
        // Validated in `open`.
        SafeTensors::deserialize(&self.map).expect("validated at open")
    }

    /// The shape of `name`, or a missing-tensor error.
    pub fn shape(&self, name: &str) -> Result<Vec<usize>> {
        let st = self.st();
        let view = st.tensor(name).map_err(|_| self.missing(name))?;
        Ok(view.shape().to_vec())
    }

    /// The missing-tensor error for `name`, for loaders that need one of several tensors.
    pub fn missing(&self, name: &str) -> Error {
        Error::MissingTensor { path: self.path.clone(), name: name.to_string() }
    }

    /// Read `name` as f32, any supported dtype; NaN or Inf anywhere is an error naming the
    /// tensor and the first bad index.
    pub fn get(&self, name: &str) -> Result<HostTensor> {
        let t = self.get_any(name)?;
        // NaN or Inf in a weight poisons every output (YOLOv5 then finds nothing; a NaN in a
        // branch HRNet fuses can hide as finite, wrong heatmaps): refuse it here, by name.
        if let Some((i, v)) = t.first_non_finite() {
            return Err(Error::File {
                path: self.path.clone(),
                reason: format!(
                    "tensor `{name}` has a non-finite value ({v}) at index {:?} of shape {:?}; the file is corrupt \
                     or was saved from a diverged training run",
                    t.index_of(i),
                    t.shape
                ),
            });
        }
        Ok(t)
    }

    /// As [`Weights::get`] but non-finite values are returned, not refused: for data that is
    /// compared rather than computed with (a parity reference that reports them itself).
    pub fn get_any(&self, name: &str) -> Result<HostTensor> {
        let st = self.st();
        let view = st.tensor(name).map_err(|_| self.missing(name))?;
        let bytes = view.data();
        let data: Vec<f32> = match view.dtype() {
            Dtype::F32 => bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect(),
            Dtype::F16 => bytes.chunks_exact(2).map(|c| half::f16::from_le_bytes([c[0], c[1]]).to_f32()).collect(),
            Dtype::BF16 => bytes.chunks_exact(2).map(|c| half::bf16::from_le_bytes([c[0], c[1]]).to_f32()).collect(),
            Dtype::F64 => bytes
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]) as f32)
                .collect(),
            other => {
                return Err(Error::UnsupportedDtype {
                    path: self.path.clone(),
                    name: name.to_string(),
                    dtype: format!("{other:?}"),
                })
            }
        };
        self.used.borrow_mut().insert(name.to_string());
        Ok(HostTensor { shape: view.shape().to_vec(), data })
    }

    /// Read `name` and check its shape.
    pub fn get_shaped(&self, name: &str, expected: &[usize]) -> Result<HostTensor> {
        let t = self.get(name)?;
        if t.shape != expected {
            return Err(Error::ShapeMismatch {
                path: self.path.clone(),
                name: name.to_string(),
                expected: expected.to_vec(),
                actual: t.shape,
            });
        }
        Ok(t)
    }

    /// A shape error for `name`, for loaders that check relations between tensors.
    pub fn shape_error(&self, name: &str, expected: &[usize], actual: &[usize]) -> Error {
        Error::ShapeMismatch {
            path: self.path.clone(),
            name: name.to_string(),
            expected: expected.to_vec(),
            actual: actual.to_vec(),
        }
    }

    /// Tensors present in the file that nobody read.
    pub fn unused(&self) -> Vec<String> {
        let used = self.used.borrow();
        self.names.iter().filter(|n| !used.contains(*n)).cloned().collect()
    }

    /// Does any tensor name start with `prefix`?
    pub fn has_prefix(&self, prefix: &str) -> bool {
        let i = self.names.partition_point(|n| n.as_str() < prefix);
        self.names.get(i).is_some_and(|n| n.starts_with(prefix))
    }

    /// The view of the tensors under `prefix` (`w.pp("model.2")` reads `model.2.cv1.conv.weight`
    /// as `cv1.conv.weight`).
    pub fn pp(&self, prefix: impl std::fmt::Display) -> Prefix<'_> {
        Prefix { weights: self, prefix: prefix.to_string() }
    }

    /// The rule every model loader applies after reading its structure: a tensor the model
    /// did not read is an error, as PyTorch's strict `load_state_dict`, because it means the
    /// file holds a structure other than the one read from it (a deeper variant, a renamed
    /// layer, a conversion that went wrong) and the outputs would be silently wrong.
    /// BatchNorm's `num_batches_tracked` counters (training state) and the names `ignore`
    /// accepts (parts the caller chose not to run) are exempt.
    pub fn check_unused(&self, model: &str, ignore: impl Fn(&str) -> bool) -> Result<()> {
        let unused: Vec<String> =
            self.unused().into_iter().filter(|n| !n.ends_with("num_batches_tracked") && !ignore(n)).collect();
        if unused.is_empty() {
            return Ok(());
        }
        let shown: Vec<&str> = unused.iter().take(5).map(String::as_str).collect();
        Err(Error::File {
            path: self.path.clone(),
            reason: format!(
                "{} tensor(s) are not part of the {model} structure read from the file: {}{}",
                unused.len(),
                shown.join(", "),
                if unused.len() > shown.len() { ", ..." } else { "" }
            ),
        })
    }
}

/// The tensors of a [`Weights`] under one name prefix, as candle's `VarBuilder::pp`: a
/// module's loader takes the view of its own prefix and names tensors relative to it, and
/// every error still names the full tensor and the file.
#[derive(Clone)]
pub struct Prefix<'a> {
    weights: &'a Weights,
    prefix: String,
}

impl<'a> Prefix<'a> {
    /// The view one level down: `w.pp("model").pp(2)` is `model.2`.
    pub fn pp(&self, sub: impl std::fmt::Display) -> Prefix<'a> {
        Prefix { weights: self.weights, prefix: self.name(&sub.to_string()) }
    }

    /// The prefix itself (`model.2.cv1`), for labels and messages.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// The whole file.
    pub fn weights(&self) -> &'a Weights {
        self.weights
    }

    /// The full tensor name of `leaf`.
    pub fn name(&self, leaf: &str) -> String {
        if self.prefix.is_empty() {
            leaf.to_string()
        } else {
            format!("{}.{leaf}", self.prefix)
        }
    }

    /// [`Weights::contains`] of `leaf` under this prefix.
    pub fn contains(&self, leaf: &str) -> bool {
        self.weights.contains(&self.name(leaf))
    }

    /// Does the file hold any tensor under this prefix?
    pub fn exists(&self) -> bool {
        self.weights.has_prefix(&format!("{}.", self.prefix))
    }

    /// [`Weights::shape`] of `leaf` under this prefix.
    pub fn shape(&self, leaf: &str) -> Result<Vec<usize>> {
        self.weights.shape(&self.name(leaf))
    }

    /// [`Weights::get`] of `leaf` under this prefix.
    pub fn get(&self, leaf: &str) -> Result<HostTensor> {
        self.weights.get(&self.name(leaf))
    }

    /// [`Weights::get_shaped`] of `leaf` under this prefix.
    pub fn get_shaped(&self, leaf: &str, expected: &[usize]) -> Result<HostTensor> {
        self.weights.get_shaped(&self.name(leaf), expected)
    }

    /// [`Weights::missing`] for `leaf` under this prefix.
    pub fn missing(&self, leaf: &str) -> Error {
        self.weights.missing(&self.name(leaf))
    }

    /// [`Weights::shape_error`] for `leaf` under this prefix.
    pub fn shape_error(&self, leaf: &str, expected: &[usize], actual: &[usize]) -> Error {
        self.weights.shape_error(&self.name(leaf), expected, actual)
    }
}

/// Write named f32 tensors to a safetensors file (atomically: a failed write leaves the
/// previous file), refusing to overwrite unless `overwrite`.
pub fn save(
    path: &Path,
    tensors: &[(String, HostTensor)],
    metadata: Option<std::collections::HashMap<String, String>>,
    overwrite: bool,
) -> Result<()> {
    let file_err = |e: hpps::Error| match e {
        hpps::Error::Exists { .. } => Error::File {
            path: path.to_path_buf(),
            reason: "already exists; pass --force to overwrite".into(),
        },
        e => Error::File { path: path.to_path_buf(), reason: output_reason(e) },
    };
    hpps::output::check_new(path, overwrite).map_err(file_err)?;
    let bytes: Vec<Vec<u8>> = tensors.iter().map(|(_, t)| bytemuck::cast_slice(&t.data).to_vec()).collect();
    let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = tensors
        .iter()
        .zip(&bytes)
        .map(|((n, t), b)| {
            let v = safetensors::tensor::TensorView::new(Dtype::F32, t.shape.clone(), b)
                .map_err(|e| Error::invalid(format!("tensor `{n}`: {e}")))?;
            Ok((n.clone(), v))
        })
        .collect::<Result<_>>()?;
    let data = safetensors::serialize(views, &metadata).map_err(|e| Error::File {
        path: path.to_path_buf(),
        reason: format!("cannot serialise: {e}"),
    })?;
    hpps::output::write_bytes(path, &data, overwrite).map_err(file_err)
}

/// The reason of an output error without the path (which `Error::File` prints itself).
fn output_reason(e: hpps::Error) -> String {
    match e {
        hpps::Error::Io { source, .. } => source.to_string(),
        other => other.to_string(),
    }
}
