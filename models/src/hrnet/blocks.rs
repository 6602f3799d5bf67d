//! Reading convolutions, BatchNorms and ResNet blocks by their official tensor names, with
//! every shape checked against what the surrounding structure implies, so a file with
//! inconsistent channels fails at load with the file and the tensor named.
use crate::convbn::ConvBn;
use hpps_runtime::weights::Prefix;
use hpps_runtime::{Act, Conv2d, Error, Graph, Residual, Result, TensorId};

/// BN eps of HRNet and MEBOW (the PyTorch default; not stored in the state_dict).
pub const BN_EPS: f64 = 1e-5;

/// The conv at `conv` ([cout, cin, k, k], cout read from the file, cin and k checked, padding
/// k/2) folded with the BatchNorm at `bn`.
pub fn conv_bn(conv: &Prefix, bn: &Prefix, cin: usize, k: usize, stride: usize, act: Act) -> Result<Conv2d> {
    ConvBn { cin, k, stride, pad: k / 2, act, eps: BN_EPS }.load(conv, bn)
}

/// A ResNet block as HRNet and MEBOW use them; the residual joins before the final ReLU.
#[derive(Clone, Debug)]
pub enum Block {
    /// BASIC: two 3x3 convs (the first strided).
    Basic {
        /// `conv1`/`bn1`, ReLU.
        conv1: Conv2d,
        /// `conv2`/`bn2`; ReLU after the residual.
        conv2: Conv2d,
        /// `downsample`, a 1x1 conv + BN on the residual path, when channels or stride change.
        down: Option<Conv2d>,
    },
    /// BOTTLENECK: 1x1, 3x3 (strided), 1x1 convs.
    Bottleneck {
        /// `conv1`/`bn1`, 1x1, ReLU.
        conv1: Conv2d,
        /// `conv2`/`bn2`, 3x3, ReLU.
        conv2: Conv2d,
        /// `conv3`/`bn3`, 1x1; ReLU after the residual.
        conv3: Conv2d,
        /// `downsample`, a 1x1 conv + BN on the residual path, when channels or stride change.
        down: Option<Conv2d>,
    },
}

impl Block {
    /// The block at `w` (`layer1.0`, `stage2.0.branches.1.3`, ...): BOTTLENECK when
    /// `conv3.weight` exists, BASIC otherwise.
    pub fn load(w: &Prefix, cin: usize, stride: usize) -> Result<Block> {
        let bottleneck = w.contains("conv3.weight");
        let cbn = |i: usize, cin: usize, k: usize, stride: usize| {
            conv_bn(&w.pp(format!("conv{i}")), &w.pp(format!("bn{i}")), cin, k, stride, Act::Relu)
        };
        let conv1 = if bottleneck { cbn(1, cin, 1, 1)? } else { cbn(1, cin, 3, stride)? };
        let planes = conv1.cout();
        let (conv2, last) = if bottleneck {
            (cbn(2, planes, 3, stride)?, Some(cbn(3, planes, 1, 1)?))
        } else {
            (cbn(2, planes, 3, 1)?, None)
        };
        let cout = last.as_ref().unwrap_or(&conv2).cout();
        let down = if w.contains("downsample.0.weight") {
            let d = conv_bn(&w.pp("downsample.0"), &w.pp("downsample.1"), cin, 1, stride, Act::Identity)?;
            if d.cout() != cout {
                return Err(w.shape_error("downsample.0.weight", &[cout, cin, 1, 1], &d.weight.shape));
            }
            Some(d)
        } else if cin != cout || stride != 1 {
            return Err(Error::invalid(format!(
                "{}: tensor `{}` is missing: block `{}` maps {cin} to {cout} channels \
                 (stride {stride}) and needs a downsample",
                w.weights().path().display(),
                w.name("downsample.0.weight"),
                w.prefix()
            )));
        } else {
            None
        };
        Ok(match last {
            Some(conv3) => Block::Bottleneck { conv1, conv2, conv3, down },
            None => Block::Basic { conv1, conv2, down },
        })
    }

    /// Output channels of the block.
    pub fn cout(&self) -> usize {
        match self {
            Block::Basic { conv2, .. } => conv2.cout(),
            Block::Bottleneck { conv3, .. } => conv3.cout(),
        }
    }

    /// Record on `x` under `label` (`layer1.0`, ...), writing into `out` when given.
    pub fn record(&self, g: &mut Graph, label: &str, x: TensorId, out: Option<TensorId>) -> Result<TensorId> {
        let (body, last, down) = match self {
            Block::Basic { conv1, conv2, down } => (vec![conv1], conv2, down),
            Block::Bottleneck { conv1, conv2, conv3, down } => (vec![conv1, conv2], conv3, down),
        };
        let res = match down {
            Some(d) => g.conv(&format!("{label}.downsample"), x, d, None, None)?,
            None => x,
        };
        let mut y = x;
        for (i, c) in body.iter().enumerate() {
            y = g.conv(&format!("{label}.conv{}", i + 1), y, c, None, None)?;
        }
        g.conv(&format!("{label}.conv{}", body.len() + 1), y, last, Some((res, Residual::BeforeAct)), out)
    }
}

/// Blocks `0`, `1`, ... under `w` (block 0 gets `stride`); at least one must exist.
pub fn load_layer(w: &Prefix, cin: usize, stride: usize) -> Result<Vec<Block>> {
    let mut blocks = vec![];
    let mut c = cin;
    while w.pp(blocks.len()).contains("conv1.weight") {
        let b = Block::load(&w.pp(blocks.len()), c, if blocks.is_empty() { stride } else { 1 })?;
        c = b.cout();
        blocks.push(b);
    }
    if blocks.is_empty() {
        return Err(w.missing("0.conv1.weight"));
    }
    Ok(blocks)
}

/// Output channels of a layer (0 for an empty one).
pub fn layer_cout(blocks: &[Block]) -> usize {
    blocks.last().map(Block::cout).unwrap_or(0)
}

/// Record the blocks in order on `x`, labelled `{label}.{i}`.
pub fn record_layer(g: &mut Graph, label: &str, blocks: &[Block], mut x: TensorId) -> Result<TensorId> {
    for (i, b) in blocks.iter().enumerate() {
        x = b.record(g, &format!("{label}.{i}"), x, None)?;
    }
    Ok(x)
}
