//! Host-side layer parameters: what a model loader builds from its weights before the
//! graph packs them for the kernels. BatchNorm is folded here, once, at load.
use crate::error::{Error, Result};
use crate::weights::HostTensor;

/// Activation fused into a kernel's epilogue. The codes match `kernels/act.wgsl`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Act {
    /// No activation.
    Identity = 0,
    /// max(x, 0).
    Relu = 1,
    /// x * sigmoid(x), YOLOv5's activation.
    Silu = 2,
    /// 1 / (1 + e^-x).
    Sigmoid = 3,
}

impl Act {
    /// The activation of `v` in f64, as the CPU references compute it.
    pub fn apply(self, v: f64) -> f64 {
        match self {
            Act::Identity => v,
            Act::Relu => v.max(0.0),
            Act::Silu => v / (1.0 + (-v).exp()),
            Act::Sigmoid => 1.0 / (1.0 + (-v).exp()),
        }
    }
}

/// Where a residual joins a convolution: before its activation (ResNet/HRNet blocks) or
/// after it (YOLOv5's Bottleneck `x + cv2(cv1(x))`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Residual {
    /// y = act(conv(x) + r).
    BeforeAct = 1,
    /// y = act(conv(x)) + r.
    AfterAct = 2,
}

/// A 2-D convolution with its bias (BatchNorm already folded in) and fused activation.
#[derive(Clone, Debug)]
pub struct Conv2d {
    /// [cout, cin, kh, kw], PyTorch's layout.
    pub weight: HostTensor,
    /// \[cout\]
    pub bias: Vec<f32>,
    /// (vertical, horizontal), in input pixels.
    pub stride: (usize, usize),
    /// Zero padding (top and bottom, left and right).
    pub pad: (usize, usize),
    /// (vertical, horizontal); [`Conv2d::new`] sets (1, 1).
    pub dilation: (usize, usize),
    /// Fused into the epilogue.
    pub act: Act,
}

/// BatchNorm2d parameters as stored by PyTorch.
pub struct BatchNorm {
    /// Scale, PyTorch's `weight`, one per channel.
    pub gamma: Vec<f32>,
    /// Shift, PyTorch's `bias`, one per channel.
    pub beta: Vec<f32>,
    /// `running_mean`, one per channel.
    pub mean: Vec<f32>,
    /// `running_var`, one per channel.
    pub var: Vec<f32>,
    /// Added to the variance before the square root (PyTorch's default 1e-5, YOLOv5's 1e-3).
    pub eps: f64,
}

impl Conv2d {
    /// A convolution with square `stride` and `pad`, dilation 1, and `bias` (zeros if
    /// `None`); `weight` must be [cout, cin, kh, kw].
    pub fn new(weight: HostTensor, bias: Option<Vec<f32>>, stride: usize, pad: usize, act: Act) -> Result<Conv2d> {
        if weight.shape.len() != 4 {
            return Err(Error::invalid(format!("conv weight must be 4-D, got shape {:?}", weight.shape)));
        }
        let cout = weight.shape[0];
        let bias = bias.unwrap_or_else(|| vec![0.0; cout]);
        if bias.len() != cout {
            return Err(Error::invalid(format!("conv bias has {} values for {} output channels", bias.len(), cout)));
        }
        Ok(Conv2d {
            weight,
            bias,
            stride: (stride, stride),
            pad: (pad, pad),
            dilation: (1, 1),
            act,
        })
    }

    /// Output channels.
    pub fn cout(&self) -> usize {
        self.weight.shape[0]
    }
    /// Input channels.
    pub fn cin(&self) -> usize {
        self.weight.shape[1]
    }
    /// Kernel size (kh, kw).
    pub fn kernel(&self) -> (usize, usize) {
        (self.weight.shape[2], self.weight.shape[3])
    }

    /// Fold an inference-mode BatchNorm that follows this convolution into it:
    /// w' = w * g / sqrt(v + eps), b' = (b - m) * g / sqrt(v + eps) + beta. Computed in f64.
    pub fn fold_bn(mut self, bn: &BatchNorm) -> Result<Conv2d> {
        let cout = self.cout();
        for (name, v) in
            [("weight", &bn.gamma), ("bias", &bn.beta), ("running_mean", &bn.mean), ("running_var", &bn.var)]
        {
            if v.len() != cout {
                return Err(Error::invalid(format!(
                    "BatchNorm {name} has {} channels, the convolution has {cout}",
                    v.len()
                )));
            }
        }
        let per = self.weight.numel() / cout.max(1);
        for o in 0..cout {
            let s = bn.gamma[o] as f64 / (bn.var[o] as f64 + bn.eps).sqrt();
            for w in &mut self.weight.data[o * per..(o + 1) * per] {
                *w = (*w as f64 * s) as f32;
            }
            self.bias[o] = ((self.bias[o] as f64 - bn.mean[o] as f64) * s + bn.beta[o] as f64) as f32;
        }
        Ok(self)
    }

    /// The output (height, width) for an input of `h` x `w`.
    pub fn out_size(&self, h: usize, w: usize) -> (usize, usize) {
        let (kh, kw) = self.kernel();
        let oh = (h + 2 * self.pad.0).saturating_sub(self.dilation.0 * (kh - 1) + 1) / self.stride.0 + 1;
        let ow = (w + 2 * self.pad.1).saturating_sub(self.dilation.1 * (kw - 1) + 1) / self.stride.1 + 1;
        (oh, ow)
    }

    /// Weights packed for the kernels: \[ceil(cout/4)\]\[cin*kh*kw\] x 4 output channels.
    pub fn packed_weights(&self) -> Vec<f32> {
        let cout = self.cout();
        let k = self.weight.numel() / cout.max(1);
        let cout4 = cout.div_ceil(4);
        let mut out = vec![0.0f32; cout4 * k * 4];
        for o in 0..cout {
            let (blk, lane) = (o / 4, o % 4);
            for j in 0..k {
                out[(blk * k + j) * 4 + lane] = self.weight.data[o * k + j];
            }
        }
        out
    }

    /// The bias zero-padded to a multiple of 4 channels, as the kernels read it.
    pub fn packed_bias(&self) -> Vec<f32> {
        let mut b = self.bias.clone();
        b.resize(self.cout().div_ceil(4) * 4, 0.0);
        b
    }

    /// Floating-point operations (a multiply-add counts 2) for a batch of `n` outputs of `oh` x `ow`.
    pub fn flops(&self, n: usize, oh: usize, ow: usize) -> f64 {
        2.0 * (n * oh * ow) as f64 * self.weight.numel() as f64
    }
}
