//! Reading convolutions, BatchNorms and ResNet blocks by their official tensor names, with
//! every shape checked against what the surrounding structure implies, so a file with
//! inconsistent channels fails at load with the file and the tensor named.
use hpps_runtime::{Act, Conv2d, Error, Graph, Residual, Result, TensorId, Weights};

/// BN eps of HRNet and MEBOW (the PyTorch default; not stored in the state_dict).
pub const BN_EPS: f64 = 1e-5;

/// `{conv}.weight` [cout, cin, k, k] (cout read from the file, cin and k checked), folded
/// with the BatchNorm at `bn`.
pub fn conv_bn(w: &Weights, conv: &str, bn: &str, cin: usize, k: usize, stride: usize, act: Act) -> Result<Conv2d> {
    crate::convbn::conv_bn(w, &format!("{conv}.weight"), bn, cin, k, stride, k / 2, act, BN_EPS)
}

/// A ResNet block as HRNet and MEBOW use them; the residual joins before the final ReLU.
#[derive(Clone, Debug)]
pub enum Block {
    Basic { conv1: Conv2d, conv2: Conv2d, down: Option<Conv2d> },
    Bottleneck { conv1: Conv2d, conv2: Conv2d, conv3: Conv2d, down: Option<Conv2d> },
}

impl Block {
    /// The block at `p` (`layer1.0`, `stage2.0.branches.1.3`, ...): BOTTLENECK when
    /// `{p}.conv3.weight` exists, BASIC otherwise.
    pub fn load(w: &Weights, p: &str, cin: usize, stride: usize) -> Result<Block> {
        let bottleneck = w.contains(&format!("{p}.conv3.weight"));
        let conv1 = if bottleneck {
            conv_bn(w, &format!("{p}.conv1"), &format!("{p}.bn1"), cin, 1, 1, Act::Relu)?
        } else {
            conv_bn(w, &format!("{p}.conv1"), &format!("{p}.bn1"), cin, 3, stride, Act::Relu)?
        };
        let planes = conv1.cout();
        let (conv2, last) = if bottleneck {
            let conv2 = conv_bn(w, &format!("{p}.conv2"), &format!("{p}.bn2"), planes, 3, stride, Act::Relu)?;
            let conv3 = conv_bn(w, &format!("{p}.conv3"), &format!("{p}.bn3"), planes, 1, 1, Act::Relu)?;
            (conv2, Some(conv3))
        } else {
            (conv_bn(w, &format!("{p}.conv2"), &format!("{p}.bn2"), planes, 3, 1, Act::Relu)?, None)
        };
        let cout = last.as_ref().unwrap_or(&conv2).cout();
        let down = if w.contains(&format!("{p}.downsample.0.weight")) {
            let d =
                conv_bn(w, &format!("{p}.downsample.0"), &format!("{p}.downsample.1"), cin, 1, stride, Act::Identity)?;
            if d.cout() != cout {
                let name = format!("{p}.downsample.0.weight");
                return Err(w.shape_error(&name, &[cout, cin, 1, 1], &d.weight.shape));
            }
            Some(d)
        } else if cin != cout || stride != 1 {
            return Err(Error::invalid(format!(
                "{}: tensor `{p}.downsample.0.weight` is missing: block `{p}` maps {cin} to {cout} channels \
                 (stride {stride}) and needs a downsample",
                w.path().display()
            )));
        } else {
            None
        };
        Ok(match last {
            Some(conv3) => Block::Bottleneck { conv1, conv2, conv3, down },
            None => Block::Basic { conv1, conv2, down },
        })
    }

    pub fn cout(&self) -> usize {
        match self {
            Block::Basic { conv2, .. } => conv2.cout(),
            Block::Bottleneck { conv3, .. } => conv3.cout(),
        }
    }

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

/// Blocks `{p}.0`, `{p}.1`, ... (block 0 gets `stride`); at least one must exist.
pub fn load_layer(w: &Weights, p: &str, cin: usize, stride: usize) -> Result<Vec<Block>> {
    let mut blocks = vec![];
    let mut c = cin;
    while w.contains(&format!("{p}.{}.conv1.weight", blocks.len())) {
        let b = Block::load(w, &format!("{p}.{}", blocks.len()), c, if blocks.is_empty() { stride } else { 1 })?;
        c = b.cout();
        blocks.push(b);
    }
    if blocks.is_empty() {
        return Err(w.missing(&format!("{p}.0.conv1.weight")));
    }
    Ok(blocks)
}

pub fn layer_cout(blocks: &[Block]) -> usize {
    blocks.last().map(Block::cout).unwrap_or(0)
}

pub fn record_layer(g: &mut Graph, label: &str, blocks: &[Block], mut x: TensorId) -> Result<TensorId> {
    for (i, b) in blocks.iter().enumerate() {
        x = b.record(g, &format!("{label}.{i}"), x, None)?;
    }
    Ok(x)
}

/// Does any tensor name start with `prefix`?
pub fn has_prefix(w: &Weights, prefix: &str) -> bool {
    let names = w.names();
    let i = names.partition_point(|n| n.as_str() < prefix);
    names.get(i).is_some_and(|n| n.starts_with(prefix))
}
