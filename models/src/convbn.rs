//! Convolution + inference BatchNorm, read from the views of their two modules, shared by
//! every model loader: the weight's input channels and kernel size are checked against what
//! the surrounding structure implies (output channels are read from the file), so a file
//! with inconsistent channels fails at load naming the file and the tensor.
use hpps_runtime::weights::Prefix;
use hpps_runtime::{Act, BatchNorm, Conv2d, Error, Result};

/// The geometry of a Conv2d (bias-free) followed by a BatchNorm, as the structure around
/// it implies; [`ConvBn::load`] reads and folds one.
#[derive(Clone, Copy, Debug)]
pub struct ConvBn {
    /// Input channels the weight must have.
    pub cin: usize,
    /// Kernel size (square), checked against the weight.
    pub k: usize,
    /// Stride, both axes.
    pub stride: usize,
    /// Zero padding, pixels on each side.
    pub pad: usize,
    /// Activation applied after the folded BatchNorm.
    pub act: Act,
    /// BatchNorm eps (not stored in a state_dict).
    pub eps: f64,
}

impl ConvBn {
    /// `conv.weight` [cout, cin, k, k] folded with `bn.weight`, `.bias`, `.running_mean`
    /// and `.running_var` [cout].
    pub fn load(&self, conv: &Prefix, bn: &Prefix) -> Result<Conv2d> {
        let (cin, k) = (self.cin, self.k);
        let shape = conv.shape("weight")?;
        if shape.len() != 4 || shape[1] != cin || shape[2] != k || shape[3] != k || shape[0] == 0 {
            let cout = shape.first().copied().unwrap_or(0);
            return Err(conv.shape_error("weight", &[cout, cin, k, k], &shape));
        }
        let cout = shape[0];
        let path = conv.weights().path().display();
        // The BatchNorm's length is checked against the convolution's output channels here,
        // where both names are known: a widened conv weight is reported as such, not as a bad
        // BatchNorm.
        let gamma_shape = bn.shape("weight")?;
        if gamma_shape != [cout] {
            return Err(Error::invalid(format!(
                "{path}: convolution `{}` has {cout} output channels (shape {shape:?}) but its BatchNorm `{}` has \
                 shape {gamma_shape:?}; one of the two does not belong to this layer",
                conv.name("weight"),
                bn.name("weight"),
            )));
        }
        let vec = |field: &str| -> Result<Vec<f32>> { Ok(bn.get_shaped(field, &[cout])?.data) };
        let norm = BatchNorm {
            gamma: vec("weight")?,
            beta: vec("bias")?,
            mean: vec("running_mean")?,
            var: vec("running_var")?,
            eps: self.eps,
        };
        // A negative variance gives sqrt(NaN) in the fold and NaN outputs downstream (the values
        // are finite: `Weights::get` refused NaN and Inf).
        if let Some((i, v)) = norm.var.iter().enumerate().find(|(_, &v)| v as f64 + self.eps <= 0.0) {
            return Err(Error::invalid(format!(
                "{path}: tensor `{}` has {v} at index [{i}]; a BatchNorm variance must be positive (is the \
                 file corrupt, or is this a different tensor?)",
                bn.name("running_var"),
            )));
        }
        Conv2d::new(conv.get("weight")?, None, self.stride, self.pad, self.act)?.fold_bn(&norm)
    }
}
