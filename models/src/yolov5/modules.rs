//! The YOLOv5 modules of ultralytics `models/common.py` and `models/yolo.py`, each read from
//! the view of its own prefix (`load(w.pp("model.2"), ..)`) and recorded into a [`Graph`]
//! by `forward`. A module's dispatch labels are its tensor prefix (`model.2.m.0.cv1`), so
//! per-layer timings name the PyTorch module.
use super::arch::{BN_EPS, STRIDES};
use crate::convbn::ConvBn;
use hpps_runtime::weights::Prefix;
use hpps_runtime::{Act, Conv2d, Error, Graph, Residual, Result, Shape, TensorId};

/// `Conv`: Conv2d + BatchNorm (eps 1e-3) + SiLU, folded.
#[derive(Clone, Debug)]
pub struct Conv {
    /// Tensor prefix (`model.0`, `model.2.cv1`, ...), also the dispatch label.
    pub name: String,
    /// The conv with its BatchNorm folded.
    pub conv: Conv2d,
}

impl Conv {
    /// `conv.weight` [cout, cin, k, k] and `bn.*`, checked against `cin` and `k`.
    pub fn load(w: Prefix, cin: usize, k: usize, stride: usize, pad: usize) -> Result<Conv> {
        let spec = ConvBn { cin, k, stride, pad, act: Act::Silu, eps: BN_EPS };
        let conv = spec.load(&w.pp("conv"), &w.pp("bn"))?;
        Ok(Conv { name: w.prefix().to_string(), conv })
    }

    /// Output channels.
    pub fn cout(&self) -> usize {
        self.conv.cout()
    }

    /// Parameters as PyTorch counts them (conv weight, BN weight and bias).
    pub fn parameters(&self) -> usize {
        self.conv.weight.numel() + 2 * self.cout()
    }

    /// The output's (h, w) for an input of (h, w).
    pub fn out_size(&self, h: usize, w: usize) -> (usize, usize) {
        self.conv.out_size(h, w)
    }

    /// Record on `x`, writing into `out` when given (a concatenation slot).
    pub fn forward(&self, g: &mut Graph, x: TensorId, out: Option<TensorId>) -> Result<TensorId> {
        g.conv(&self.name, x, &self.conv, None, out)
    }

    fn forward_add(&self, g: &mut Graph, x: TensorId, residual: TensorId, out: Option<TensorId>) -> Result<TensorId> {
        g.conv(&self.name, x, &self.conv, Some((residual, Residual::AfterAct)), out)
    }
}

/// `Bottleneck(c_, c_, shortcut, e=1.0)`: 1x1 then 3x3, plus the input when `shortcut`.
#[derive(Clone, Debug)]
pub struct Bottleneck {
    /// The 1x1 conv.
    pub cv1: Conv,
    /// The 3x3 conv.
    pub cv2: Conv,
    /// Whether the input is added to the output (backbone C3s: yes; head C3s: no).
    pub shortcut: bool,
}

impl Bottleneck {
    /// `cv1`, `cv2` on `c` channels in and out.
    pub fn load(w: Prefix, c: usize, shortcut: bool) -> Result<Bottleneck> {
        let cv1 = Conv::load(w.pp("cv1"), c, 1, 1, 0)?;
        let cv2 = Conv::load(w.pp("cv2"), cv1.cout(), 3, 1, 1)?;
        if cv2.cout() != c {
            return Err(w.shape_error("cv2.conv.weight", &[c, cv1.cout(), 3, 3], &[cv2.cout(), cv1.cout(), 3, 3]));
        }
        Ok(Bottleneck { cv1, cv2, shortcut })
    }

    /// Parameters as PyTorch counts them.
    pub fn parameters(&self) -> usize {
        self.cv1.parameters() + self.cv2.parameters()
    }

    /// Record on `x`, writing into `out` when given.
    pub fn forward(&self, g: &mut Graph, x: TensorId, out: Option<TensorId>) -> Result<TensorId> {
        let u = self.cv1.forward(g, x, None)?;
        if self.shortcut {
            self.cv2.forward_add(g, u, x, out)
        } else {
            self.cv2.forward(g, u, out)
        }
    }
}

/// `C3`: `cv3(cat(m(cv1(x)), cv2(x)))` with `m` a chain of bottlenecks, as many as the file
/// holds (`m.0`, `m.1`, ...: the depth multiple is read, not assumed).
#[derive(Clone, Debug)]
pub struct C3 {
    /// Tensor prefix (`model.2`, ...).
    pub name: String,
    /// 1x1 conv into the bottleneck chain.
    pub cv1: Conv,
    /// 1x1 conv, the bypass half of the concatenation.
    pub cv2: Conv,
    /// 1x1 conv on the concatenation.
    pub cv3: Conv,
    /// The bottlenecks, `m.0`, `m.1`, ...
    pub m: Vec<Bottleneck>,
}

impl C3 {
    /// The C3 at `w` on `cin` input channels; `shortcut` for every bottleneck.
    pub fn load(w: Prefix, cin: usize, shortcut: bool) -> Result<C3> {
        let cv1 = Conv::load(w.pp("cv1"), cin, 1, 1, 0)?;
        let c_ = cv1.cout();
        let cv2 = Conv::load(w.pp("cv2"), cin, 1, 1, 0)?;
        if cv2.cout() != c_ {
            return Err(w.shape_error("cv2.conv.weight", &[c_, cin, 1, 1], &[cv2.cout(), cin, 1, 1]));
        }
        let mut m = vec![];
        while w.pp("m").pp(m.len()).contains("cv1.conv.weight") {
            m.push(Bottleneck::load(w.pp("m").pp(m.len()), c_, shortcut)?);
        }
        if m.is_empty() {
            return Err(w.missing("m.0.cv1.conv.weight"));
        }
        let cv3 = Conv::load(w.pp("cv3"), 2 * c_, 1, 1, 0)?;
        Ok(C3 { name: w.prefix().to_string(), cv1, cv2, cv3, m })
    }

    /// Output channels.
    pub fn cout(&self) -> usize {
        self.cv3.cout()
    }

    /// Parameters as PyTorch counts them.
    pub fn parameters(&self) -> usize {
        let m: usize = self.m.iter().map(Bottleneck::parameters).sum();
        self.cv1.parameters() + self.cv2.parameters() + self.cv3.parameters() + m
    }

    /// The concatenation is one allocation: the last bottleneck writes its first half and
    /// `cv2` its second, so Concat costs nothing.
    pub fn forward(&self, g: &mut Graph, x: TensorId, out: Option<TensorId>) -> Result<TensorId> {
        let xs = g.shape(x);
        let c_ = self.cv1.cout();
        let cat = g.alloc(xs.n, 2 * c_, xs.h, xs.w);
        let (a, b) = (g.view(cat, 0, c_)?, g.view(cat, c_, c_)?);
        let mut t = self.cv1.forward(g, x, None)?;
        let last = self.m.len() - 1;
        for (k, bottleneck) in self.m.iter().enumerate() {
            t = bottleneck.forward(g, t, (k == last).then_some(a))?;
        }
        self.cv2.forward(g, x, Some(b))?;
        let whole = g.view(cat, 0, 2 * c_)?;
        self.cv3.forward(g, whole, out)
    }
}

/// `SPPF(k=5)`: `cv2(cat(x, m(x), m(m(x)), m(m(m(x)))))` with `x = cv1(input)` and `m` a 5x5
/// stride-1 max-pool; every term writes its slot of one allocation.
#[derive(Clone, Debug)]
pub struct Sppf {
    /// Tensor prefix (`model.9`), also the pools' label.
    pub name: String,
    /// 1x1 conv before the pools.
    pub cv1: Conv,
    /// 1x1 conv on the concatenation of its output and the three pools.
    pub cv2: Conv,
}

impl Sppf {
    /// The SPPF at `w` on `cin` input channels.
    pub fn load(w: Prefix, cin: usize) -> Result<Sppf> {
        let cv1 = Conv::load(w.pp("cv1"), cin, 1, 1, 0)?;
        let cv2 = Conv::load(w.pp("cv2"), 4 * cv1.cout(), 1, 1, 0)?;
        Ok(Sppf { name: w.prefix().to_string(), cv1, cv2 })
    }

    /// Output channels.
    pub fn cout(&self) -> usize {
        self.cv2.cout()
    }

    /// Parameters as PyTorch counts them.
    pub fn parameters(&self) -> usize {
        self.cv1.parameters() + self.cv2.parameters()
    }

    /// Record on `x`, writing into `out` when given.
    pub fn forward(&self, g: &mut Graph, x: TensorId, out: Option<TensorId>) -> Result<TensorId> {
        let xs = g.shape(x);
        let c_ = self.cv1.cout();
        let cat = g.alloc(xs.n, 4 * c_, xs.h, xs.w);
        let first = g.view(cat, 0, c_)?;
        let mut prev = self.cv1.forward(g, x, Some(first))?;
        for k in 1..4 {
            let slot = g.view(cat, k * c_, c_)?;
            prev = g.maxpool(&format!("{}.m.{k}", self.name), prev, 5, 1, 2, Some(slot))?;
        }
        let whole = g.view(cat, 0, 4 * c_)?;
        self.cv2.forward(g, whole, out)
    }
}

/// `Detect`: per level P3-P5 a 1x1 conv with bias to `na (5 + nc)` channels, decoded with
/// the level's anchors and stride into `pred` [N, A, 5 + nc].
#[derive(Clone, Debug)]
pub struct Detect {
    /// Tensor prefix (`model.24`).
    pub name: String,
    /// One 1x1 conv with bias per level (`m.0`, `m.1`, `m.2`).
    pub heads: Vec<Conv2d>,
    /// Anchors per level in input pixels (`anchors` x stride).
    pub anchors_px: Vec<Vec<(f32, f32)>>,
}

impl Detect {
    /// `anchors` [3, na, 2] in stride units and `m.{l}.weight` [na (5 + nc), cin[l], 1, 1]
    /// with `m.{l}.bias`; the class count is read from level 0 and checked on the others.
    pub fn load(w: Prefix, cin: [usize; 3]) -> Result<Detect> {
        let anchors = w.get("anchors")?;
        let s = &anchors.shape;
        if s.len() != 3 || s[0] != 3 || s[2] != 2 || s[1] == 0 || s[1] > 4 {
            let na = s.get(1).copied().unwrap_or(3).clamp(1, 4);
            return Err(Error::File {
                path: w.weights().path().to_path_buf(),
                reason: format!(
                    "tensor `{}` has shape {s:?}; expected [3, na, 2] (levels P3-P5, 1 to 4 anchors each), e.g. [3, {na}, 2]",
                    w.name("anchors")
                ),
            });
        }
        let na = s[1];
        let anchors_px: Vec<Vec<(f32, f32)>> = (0..3)
            .map(|l| {
                (0..na)
                    .map(|a| {
                        let o = (l * na + a) * 2;
                        (anchors.data[o] * STRIDES[l] as f32, anchors.data[o + 1] * STRIDES[l] as f32)
                    })
                    .collect()
            })
            .collect();
        let mut heads = vec![];
        let mut no = 0;
        for (l, &cin) in cin.iter().enumerate() {
            let m = w.pp("m").pp(l);
            let shape = m.shape("weight")?;
            if l == 0 {
                no = shape.first().copied().unwrap_or(0) / na;
            }
            if shape.len() != 4 || shape[0] != na * no || no < 6 || shape[1] != cin || shape[2] != 1 || shape[3] != 1 {
                return Err(Error::File {
                    path: w.weights().path().to_path_buf(),
                    reason: format!(
                        "tensor `{}` has shape {shape:?}; Detect needs [{na} anchors x (5 + classes), {cin}, 1, 1]{}",
                        m.name("weight"),
                        if l > 0 { format!(" with {} outputs like level 0", na * no) } else { String::new() }
                    ),
                });
            }
            let bias = m.get_shaped("bias", &[na * no])?.data;
            heads.push(Conv2d::new(m.get("weight")?, Some(bias), 1, 0, Act::Identity)?);
        }
        Ok(Detect { name: w.prefix().to_string(), heads, anchors_px })
    }

    /// Anchors per level.
    pub fn na(&self) -> usize {
        self.anchors_px[0].len()
    }

    /// Outputs per anchor: 5 + classes.
    pub fn no(&self) -> usize {
        self.heads[0].cout() / self.na()
    }

    /// Parameters as PyTorch counts them (weights and biases).
    pub fn parameters(&self) -> usize {
        self.heads.iter().map(|h| h.weight.numel() + h.cout()).sum()
    }

    /// Decode the three levels `p` of an input of shape `s` into `pred`.
    pub fn forward(&self, g: &mut Graph, p: [TensorId; 3], s: Shape) -> Result<TensorId> {
        let na = self.na();
        let a_total: usize = STRIDES.iter().map(|st| na * (s.h / st) * (s.w / st)).sum();
        let pred = g.pred_tensor(s.n, a_total, self.no());
        let mut base = 0;
        for (l, (&x, head)) in p.iter().zip(&self.heads).enumerate() {
            let t = g.conv(&format!("{}.m.{l}", self.name), x, head, None, None)?;
            let ts = g.shape(t);
            let stride = STRIDES[l];
            if ts.h * stride != s.h || ts.w * stride != s.w {
                return Err(Error::invalid(format!(
                    "{}.m.{l}: level grid {}x{} is not the input / {stride}",
                    self.name, ts.h, ts.w
                )));
            }
            g.detect(&format!("{}.detect.{l}", self.name), t, pred, base, stride as f32, &self.anchors_px[l])?;
            base += na * ts.h * ts.w;
        }
        Ok(pred)
    }
}
