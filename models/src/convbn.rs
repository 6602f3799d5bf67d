//! Convolution + inference BatchNorm read by their tensor names, shared by every model
//! loader: the weight's input channels and kernel size are checked against what the
//! surrounding structure implies (output channels are read from the file), so a file with
//! inconsistent channels fails at load naming the file and the tensor.
use hpps_runtime::{Act, BatchNorm, Conv2d, Error, Result, Weights};

/// `{weight}` [cout, cin, k, k] folded with the BatchNorm whose tensors start with `bn`
/// (`{bn}.weight`, `.bias`, `.running_mean`, `.running_var`).
#[allow(clippy::too_many_arguments)]
pub fn conv_bn(
    w: &Weights,
    weight: &str,
    bn: &str,
    cin: usize,
    k: usize,
    stride: usize,
    pad: usize,
    act: Act,
    eps: f64,
) -> Result<Conv2d> {
    let shape = w.shape(weight)?;
    if shape.len() != 4 || shape[1] != cin || shape[2] != k || shape[3] != k || shape[0] == 0 {
        let cout = shape.first().copied().unwrap_or(0);
        return Err(w.shape_error(weight, &[cout, cin, k, k], &shape));
    }
    let cout = shape[0];
    // The BatchNorm's length is checked against the convolution's output channels here, where
    // both names are known: a widened conv weight is reported as such, not as a bad BatchNorm.
    let gamma_name = format!("{bn}.weight");
    let gamma_shape = w.shape(&gamma_name)?;
    if gamma_shape != [cout] {
        return Err(Error::invalid(format!(
            "{}: convolution `{weight}` has {cout} output channels (shape {shape:?}) but its BatchNorm \
             `{gamma_name}` has shape {gamma_shape:?}; one of the two does not belong to this layer",
            w.path().display()
        )));
    }
    let vec = |field: &str| -> Result<Vec<f32>> { Ok(w.get_shaped(&format!("{bn}.{field}"), &[cout])?.data) };
    let norm = BatchNorm {
        gamma: vec("weight")?,
        beta: vec("bias")?,
        mean: vec("running_mean")?,
        var: vec("running_var")?,
        eps,
    };
    // A negative variance gives sqrt(NaN) in the fold and NaN outputs downstream (the values
    // are finite: `Weights::get` refused NaN and Inf).
    if let Some((i, v)) = norm.var.iter().enumerate().find(|(_, &v)| v as f64 + eps <= 0.0) {
        return Err(Error::invalid(format!(
            "{}: tensor `{bn}.running_var` has {v} at index [{i}]; a BatchNorm variance must be \
             positive (is the file corrupt, or is this a different tensor?)",
            w.path().display()
        )));
    }
    Conv2d::new(w.get(weight)?, None, stride, pad, act)?.fold_bn(&norm)
}
