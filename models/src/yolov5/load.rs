//! Building a YOLOv5 from its state_dict alone: channel counts from the conv shapes, depth
//! from the number of bottlenecks, classes and anchors from `model.24.*`, class names from the
//! safetensors metadata. Every shape is checked against the layer it feeds, so a damaged or
//! foreign file fails here with the tensor named, and a tensor the structure does not use
//! is an error too ([`Weights::check_unused`]).
use super::arch::{self, Layer, DETECT, HEADS, LAYERS, VARIANTS};
use super::modules::{Conv, Detect, Sppf, C3};
use hpps_runtime::{Error, Graph, Result, TensorId, Weights};

/// One entry of the `nn.Sequential` `model`, its BatchNorms folded.
#[derive(Clone, Debug)]
pub enum Block {
    /// A `Conv` layer.
    Conv(Conv),
    /// A `C3` layer.
    C3(C3),
    /// The `SPPF` layer.
    Sppf(Sppf),
    /// Nearest x2 upsample of the previous layer.
    Upsample {
        /// Dispatch label, `model.{i}`.
        name: String,
    },
    /// Concat of the previous layer (first) and layer `other`.
    Concat {
        /// Index of the second input.
        other: usize,
    },
}

impl Block {
    /// Record on `x`, writing into `out` when given. A Concat's producers have already
    /// written into its allocation, so it records nothing and is handled by the caller.
    pub fn forward(&self, g: &mut Graph, x: TensorId, out: Option<TensorId>) -> Result<TensorId> {
        match self {
            Block::Conv(m) => m.forward(g, x, out),
            Block::C3(m) => m.forward(g, x, out),
            Block::Sppf(m) => m.forward(g, x, out),
            Block::Upsample { name } => g.upsample(name, x, 2, out),
            Block::Concat { .. } => Err(Error::invalid("a Concat records nothing; read its allocation instead")),
        }
    }

    /// The output's (h, w) for an input of (h, w): only strided convs and the upsample change it.
    pub fn out_size(&self, h: usize, w: usize) -> (usize, usize) {
        match self {
            Block::Conv(c) => c.out_size(h, w),
            Block::Upsample { .. } => (h * 2, w * 2),
            _ => (h, w),
        }
    }

    fn parameters(&self) -> usize {
        match self {
            Block::Conv(m) => m.parameters(),
            Block::C3(m) => m.parameters(),
            Block::Sppf(m) => m.parameters(),
            Block::Upsample { .. } | Block::Concat { .. } => 0,
        }
    }
}

/// Everything the graph needs, read from one weights file.
#[derive(Clone, Debug)]
pub struct Model {
    /// Layers 0..=23, in order.
    pub blocks: Vec<Block>,
    /// Output channels of layers 0..=23.
    pub channels: Vec<usize>,
    /// The Detect layer, `model.24`.
    pub detect: Detect,
    /// Number of classes.
    pub nc: usize,
    /// Class names (from the metadata `names`, else `class<i>`), `nc` of them.
    pub names: Vec<String>,
    /// Bottlenecks per C3 layer, in layer order (2, 4, 6, 8, 13, 17, 20, 23).
    pub repeats: Vec<usize>,
    /// The depth and width multiples that reproduce these repeats and channels, when one of
    /// the official values does.
    pub depth_multiple: Option<f64>,
    /// The matching official width multiple, under the same condition.
    pub width_multiple: Option<f64>,
}

impl Model {
    /// Outputs per anchor: 5 + `nc` (box, objectness, class scores).
    pub fn no(&self) -> usize {
        self.nc + 5
    }
    /// Anchors per level.
    pub fn na(&self) -> usize {
        self.detect.na()
    }
    /// "n", "s", ... when the multiples are an official variant's.
    pub fn variant(&self) -> Option<&'static str> {
        let (d, w) = (self.depth_multiple?, self.width_multiple?);
        VARIANTS.iter().find(|v| v.1 == d && v.2 == w).map(|v| v.0)
    }
    /// Parameters as PyTorch counts them (conv and BN weights and biases; no running stats).
    pub fn parameters(&self) -> usize {
        self.blocks.iter().map(Block::parameters).sum::<usize>() + self.detect.parameters()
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

/// Read a YOLOv5 from `w`: the layer table [`LAYERS`] walked with each module's `load`.
pub fn load(w: &Weights) -> Result<Model> {
    for required in ["model.0.conv.weight", "model.24.anchors", "model.24.m.0.weight"] {
        if !w.contains(required) {
            return Err(not_yolo(w, required));
        }
    }
    let model = w.pp("model");
    let mut blocks = Vec::with_capacity(LAYERS.len());
    let mut channels: Vec<usize> = Vec::with_capacity(LAYERS.len());
    let mut repeats = vec![];
    for (i, layer) in LAYERS.iter().enumerate() {
        let cin = if i == 0 { 3 } else { channels[i - 1] };
        let p = model.pp(i);
        let block = match *layer {
            Layer::Conv { k, s, .. } => Block::Conv(Conv::load(p, cin, k, s, arch::conv_pad(i, k))?),
            Layer::C3 { shortcut, .. } => {
                let c3 = C3::load(p, cin, shortcut)?;
                repeats.push(c3.m.len());
                Block::C3(c3)
            }
            Layer::Sppf { .. } => Block::Sppf(Sppf::load(p, cin)?),
            Layer::Upsample => Block::Upsample { name: p.prefix().to_string() },
            Layer::Concat { other } => Block::Concat { other },
        };
        let cout = match (&block, *layer) {
            (Block::Conv(m), _) => m.cout(),
            (Block::C3(m), _) => m.cout(),
            (Block::Sppf(m), _) => m.cout(),
            (_, Layer::Concat { other }) => cin + channels[other],
            _ => cin,
        };
        blocks.push(block);
        channels.push(cout);
    }
    let detect = Detect::load(model.pp(DETECT), HEADS.map(|src| channels[src]))?;
    let nc = detect.no() - 5;
    let names = class_names(w, nc)?;
    w.check_unused("YOLOv5", |_| false)?;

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
        detect,
        nc,
        names,
        repeats,
        depth_multiple,
        width_multiple,
    })
}
