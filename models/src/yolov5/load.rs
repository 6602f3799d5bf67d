//! Building a YOLOv5 from its state_dict alone: channel counts from the conv shapes, depth
//! from the number of bottlenecks, classes and anchors from `model.24.*`, class names from the
//! safetensors metadata. Every shape is checked against the layer it feeds, so a damaged or
//! foreign file fails here with the tensor named, not later inside a kernel.
use super::arch::{self, Layer, BN_EPS, DETECT, HEADS, LAYERS, STRIDES, VARIANTS};
use hpps_runtime::{Act, Conv2d, Error, Result, Weights};

/// A layer with its BatchNorms folded.
#[derive(Clone, Debug)]
pub enum Block {
    Conv(Conv2d),
    C3 { cv1: Conv2d, cv2: Conv2d, cv3: Conv2d, m: Vec<(Conv2d, Conv2d)>, shortcut: bool },
    Sppf { cv1: Conv2d, cv2: Conv2d },
    Upsample,
    Concat { other: usize },
}

/// Everything the graph needs, read from one weights file.
#[derive(Clone, Debug)]
pub struct Model {
    pub blocks: Vec<Block>,
    /// Output channels of layers 0..=23.
    pub channels: Vec<usize>,
    /// Detect's three 1×1 convs (with bias, no activation).
    pub heads: Vec<Conv2d>,
    /// Anchors per level in input pixels (`model.24.anchors` × stride).
    pub anchors_px: Vec<Vec<(f32, f32)>>,
    pub nc: usize,
    pub names: Vec<String>,
    /// Bottlenecks per C3 layer, in layer order (2, 4, 6, 8, 13, 17, 20, 23).
    pub repeats: Vec<usize>,
    /// The depth and width multiples that reproduce these repeats and channels, when one of
    /// the official values does.
    pub depth_multiple: Option<f64>,
    pub width_multiple: Option<f64>,
}

impl Model {
    pub fn no(&self) -> usize {
        self.nc + 5
    }
    pub fn na(&self) -> usize {
        self.anchors_px[0].len()
    }
    /// "n", "s", ... when the multiples are an official variant's.
    pub fn variant(&self) -> Option<&'static str> {
        let (d, w) = (self.depth_multiple?, self.width_multiple?);
        VARIANTS.iter().find(|v| v.1 == d && v.2 == w).map(|v| v.0)
    }
    /// Parameters as PyTorch counts them (conv and BN weights and biases; no running stats).
    pub fn parameters(&self) -> usize {
        let conv = |c: &Conv2d, bn: bool| c.weight.numel() + if bn { 2 * c.cout() } else { c.cout() };
        let mut p = 0;
        for b in &self.blocks {
            p += match b {
                Block::Conv(c) => conv(c, true),
                Block::C3 { cv1, cv2, cv3, m, .. } => {
                    conv(cv1, true)
                        + conv(cv2, true)
                        + conv(cv3, true)
                        + m.iter().map(|(a, b)| conv(a, true) + conv(b, true)).sum::<usize>()
                }
                Block::Sppf { cv1, cv2 } => conv(cv1, true) + conv(cv2, true),
                Block::Upsample | Block::Concat { .. } => 0,
            };
        }
        p + self.heads.iter().map(|h| conv(h, false)).sum::<usize>()
    }
}

fn not_yolo(w: &Weights, missing: &str) -> Error {
    let hint = if w.names().iter().any(|n| n.contains(".dfl.")) {
        " (this looks like an anchor-free YOLOv5u/YOLOv8 head, a different architecture)".to_string()
    } else {
        match w.names().first() {
            Some(first) => format!(" (its first tensor is `{first}`)"),
            None => " (it holds no tensors)".to_string(),
        }
    };
    Error::File {
        path: w.path().to_path_buf(),
        reason: format!(
            "not an anchor-based YOLOv5 (ultralytics v6.0-v7.0) state_dict: tensor `{missing}` is missing{hint}"
        ),
    }
}

/// Conv2d + BatchNorm (eps 1e-3) + SiLU at `prefix` (`model.2.cv1`), checked against the input
/// channels `cin` and kernel size `k`.
fn conv_bn(w: &Weights, prefix: &str, cin: usize, k: usize, stride: usize, pad: usize) -> Result<Conv2d> {
    crate::convbn::conv_bn(
        w,
        &format!("{prefix}.conv.weight"),
        &format!("{prefix}.bn"),
        cin,
        k,
        stride,
        pad,
        Act::Silu,
        BN_EPS,
    )
}

fn c3(w: &Weights, i: usize, cin: usize, shortcut: bool) -> Result<Block> {
    let p = format!("model.{i}");
    let cv1 = conv_bn(w, &format!("{p}.cv1"), cin, 1, 1, 0)?;
    let c_ = cv1.cout();
    let cv2 = conv_bn(w, &format!("{p}.cv2"), cin, 1, 1, 0)?;
    if cv2.cout() != c_ {
        let name = format!("{p}.cv2.conv.weight");
        return Err(w.shape_error(&name, &[c_, cin, 1, 1], &[cv2.cout(), cin, 1, 1]));
    }
    let mut m = vec![];
    while w.contains(&format!("{p}.m.{}.cv1.conv.weight", m.len())) {
        let b = format!("{p}.m.{}", m.len());
        let a = conv_bn(w, &format!("{b}.cv1"), c_, 1, 1, 0)?;
        let bb = conv_bn(w, &format!("{b}.cv2"), a.cout(), 3, 1, 1)?;
        if bb.cout() != c_ {
            let name = format!("{b}.cv2.conv.weight");
            return Err(w.shape_error(&name, &[c_, a.cout(), 3, 3], &[bb.cout(), a.cout(), 3, 3]));
        }
        m.push((a, bb));
    }
    if m.is_empty() {
        return Err(w.missing(&format!("{p}.m.0.cv1.conv.weight")));
    }
    let cv3 = conv_bn(w, &format!("{p}.cv3"), 2 * c_, 1, 1, 0)?;
    Ok(Block::C3 { cv1, cv2, cv3, m, shortcut })
}

/// Class names from the metadata `names`: a JSON list, or an object keyed by index.
fn class_names(w: &Weights, nc: usize) -> Result<Vec<String>> {
    let Some(raw) = w.metadata().get("names") else {
        return Ok((0..nc).map(|i| format!("class{i}")).collect());
    };
    let bad = |why: String| Error::File {
        path: w.path().to_path_buf(),
        reason: format!("metadata `names`: {why}"),
    };
    let v: serde_json::Value = serde_json::from_str(raw).map_err(|e| bad(format!("not JSON ({e})")))?;
    let names: Vec<String> = match v {
        serde_json::Value::Array(a) => a
            .into_iter()
            .enumerate()
            .map(|(i, s)| s.as_str().map(str::to_string).ok_or_else(|| bad(format!("entry {i} is not a string"))))
            .collect::<Result<_>>()?,
        serde_json::Value::Object(o) => {
            let mut out = vec![None; o.len()];
            for (k, s) in o {
                let i: usize = k.parse().map_err(|_| bad(format!("key `{k}` is not a class index")))?;
                let s = s.as_str().ok_or_else(|| bad(format!("entry `{k}` is not a string")))?;
                *out.get_mut(i).ok_or_else(|| bad(format!("class index {i} out of range")))? = Some(s.to_string());
            }
            out.into_iter().map(|s| s.ok_or_else(|| bad("class indices are not 0..n".into()))).collect::<Result<_>>()?
        }
        _ => return Err(bad("expected a JSON list of strings".into())),
    };
    if names.len() != nc {
        return Err(bad(format!("{} names for {nc} classes (model.24.m.*)", names.len())));
    }
    Ok(names)
}

/// The official multiple (if any) that reproduces `found` from the yaml values.
fn match_multiple(cands: &[f64], found: &[usize], scale: impl Fn(f64, usize) -> Option<usize>) -> Option<f64> {
    cands.iter().copied().find(|&g| (0..LAYERS.len()).filter_map(|i| scale(g, i)).eq(found.iter().copied()))
}

/// Read a YOLOv5 from `w`.
pub fn load(w: &Weights) -> Result<Model> {
    for required in ["model.0.conv.weight", "model.24.anchors", "model.24.m.0.weight"] {
        if !w.contains(required) {
            return Err(not_yolo(w, required));
        }
    }
    let mut blocks = Vec::with_capacity(LAYERS.len());
    let mut channels: Vec<usize> = Vec::with_capacity(LAYERS.len());
    let mut repeats = vec![];
    for (i, layer) in LAYERS.iter().enumerate() {
        let cin = if i == 0 { 3 } else { channels[i - 1] };
        let (block, cout) = match *layer {
            Layer::Conv { k, s, .. } => {
                let c = conv_bn(w, &format!("model.{i}"), cin, k, s, arch::conv_pad(i, k))?;
                let cout = c.cout();
                (Block::Conv(c), cout)
            }
            Layer::C3 { shortcut, .. } => {
                let b = c3(w, i, cin, shortcut)?;
                let Block::C3 { cv3, m, .. } = &b else { unreachable!("c3 builds a C3") };
                repeats.push(m.len());
                let cout = cv3.cout();
                (b, cout)
            }
            Layer::Sppf { .. } => {
                let cv1 = conv_bn(w, &format!("model.{i}.cv1"), cin, 1, 1, 0)?;
                let cv2 = conv_bn(w, &format!("model.{i}.cv2"), 4 * cv1.cout(), 1, 1, 0)?;
                let cout = cv2.cout();
                (Block::Sppf { cv1, cv2 }, cout)
            }
            Layer::Upsample => (Block::Upsample, cin),
            Layer::Concat { other } => (Block::Concat { other }, cin + channels[other]),
        };
        blocks.push(block);
        channels.push(cout);
    }

    // Detect: anchors [nl, na, 2] in stride units, heads [na (5 + nc), C, 1, 1] with bias.
    let anchors = w.get("model.24.anchors")?;
    let s = &anchors.shape;
    if s.len() != 3 || s[0] != 3 || s[2] != 2 || s[1] == 0 || s[1] > 4 {
        let na = s.get(1).copied().unwrap_or(3).clamp(1, 4);
        return Err(Error::File {
            path: w.path().to_path_buf(),
            reason: format!(
                "tensor `model.24.anchors` has shape {s:?}; expected [3, na, 2] (levels P3-P5, 1 to 4 anchors each), e.g. [3, {na}, 2]"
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
    for (l, &src) in HEADS.iter().enumerate() {
        let name = format!("model.{DETECT}.m.{l}.weight");
        let shape = w.shape(&name)?;
        let cin = channels[src];
        if l == 0 {
            no = shape.first().copied().unwrap_or(0) / na;
        }
        if shape.len() != 4 || shape[0] != na * no || no < 6 || shape[1] != cin || shape[2] != 1 || shape[3] != 1 {
            return Err(Error::File {
                path: w.path().to_path_buf(),
                reason: format!(
                    "tensor `{name}` has shape {shape:?}; Detect needs [{na} anchors x (5 + classes), {cin}, 1, 1]{}",
                    if l > 0 { format!(" with {} outputs like level 0", na * no) } else { String::new() }
                ),
            });
        }
        let bias = w.get_shaped(&format!("model.{DETECT}.m.{l}.bias"), &[na * no])?.data;
        heads.push(Conv2d::new(w.get(&name)?, Some(bias), 1, 0, Act::Identity)?);
    }
    let nc = no - 5;
    let names = class_names(w, nc)?;

    let depth_cands: Vec<f64> = VARIANTS.iter().map(|v| v.1).collect();
    let width_cands: Vec<f64> = VARIANTS.iter().map(|v| v.2).collect();
    let depth_multiple = match_multiple(&depth_cands, &repeats, |g, i| match LAYERS[i] {
        Layer::C3 { n, .. } => Some(arch::scale_depth(n, g)),
        _ => None,
    });
    let conv_out: Vec<usize> = LAYERS
        .iter()
        .enumerate()
        .filter(|(_, l)| matches!(l, Layer::Conv { .. } | Layer::C3 { .. } | Layer::Sppf { .. }))
        .map(|(i, _)| channels[i])
        .collect();
    let width_multiple = match_multiple(&width_cands, &conv_out, |g, i| match LAYERS[i] {
        Layer::Conv { c, .. } | Layer::C3 { c, .. } | Layer::Sppf { c } => Some(arch::scale_width(c, g)),
        _ => None,
    });
    Ok(Model {
        blocks,
        channels,
        heads,
        anchors_px,
        nc,
        names,
        repeats,
        depth_multiple,
        width_multiple,
    })
}
