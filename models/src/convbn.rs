//! Convolution + inference BatchNorm read by their tensor names, shared by every model
//! loader: the weight's input channels and kernel size are checked against what the
//! surrounding structure implies (output channels are read from the file), so a file with
//! inconsistent channels fails at load naming the file and the tensor.
use hpps_runtime::{Act, BatchNorm, Conv2d, Result, Weights};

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
    let vec = |field: &str| -> Result<Vec<f32>> { Ok(w.get_shaped(&format!("{bn}.{field}"), &[cout])?.data) };
    let norm = BatchNorm {
        gamma: vec("weight")?,
        beta: vec("bias")?,
        mean: vec("running_mean")?,
        var: vec("running_var")?,
        eps,
    };
    Conv2d::new(w.get(weight)?, None, stride, pad, act)?.fold_bn(&norm)
}
