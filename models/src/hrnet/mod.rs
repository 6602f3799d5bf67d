//! HRNet pose network (official deep-high-resolution-net tensor names), built from its
//! weights alone: any stem/layer1 width, any stage configuration (branches, modules,
//! blocks, BASIC or BOTTLENECK, channels) and any joint count.
//!
//! [`PoseModel`] is the backbone plus, for MEBOW files, the orientation head; its
//! [`PoseModel::build`] records the graph for one input shape with the outputs asked for
//! (heatmaps, orientation, GPU keypoint decode, golden intermediates).
pub mod backbone;
pub mod blocks;
pub mod random_weights;

pub use backbone::Backbone;

use crate::mebow::{OrientationHead, TapConcat};
use crate::{Network, Runner};
use hpps_runtime::{ConvVariant, Error, Gpu, Graph, HostTensor, Result, Shape, TensorId, Weights};
use std::sync::Arc;

/// What a graph built by [`PoseModel::build`] outputs, in this order: `heatmaps`,
/// `orientation` [n, bins, 1, 1], `keypoints` [n, k, 3] (needs the input `crops`
/// [n, 4, 1, 1] = cx, cy, sx, sy), then the intermediates.
#[derive(Clone, Copy, Debug)]
pub struct GraphOptions {
    /// Also output the golden-named activations (`stem`, `layer1`, `stage{s}.{b}`, `hoe_layer{L}`).
    pub intermediates: bool,
    /// Output `heatmaps` [n, joints, H/4, W/4].
    pub heatmaps: bool,
    /// Output `orientation`; the model needs its head.
    pub orientation: bool,
    /// Decode the heatmaps on the GPU into `keypoints` (x, y, conf) in original pixels.
    pub decode: bool,
}

/// An HRNet, with MEBOW's orientation head when the file has one and it was asked for.
#[derive(Clone, Debug)]
pub struct PoseModel {
    /// Stem, layer1, stages and the heatmap conv.
    pub backbone: Backbone,
    /// MEBOW's orientation head, when loaded.
    pub head: Option<OrientationHead>,
}

impl PoseModel {
    /// Read the model. With `orientation`, the `hoe_*` head is required; without, a head
    /// in the file is ignored (a MEBOW file used for keypoints only). Any other tensor the
    /// model does not use is an error ([`Weights::check_unused`]).
    pub fn load(w: &Weights, orientation: bool) -> Result<PoseModel> {
        let backbone = Backbone::load(w)?;
        let head =
            if orientation { Some(OrientationHead::load(w, backbone.branch0_channels().iter().sum())?) } else { None };
        w.check_unused(if orientation { "HRNet/MEBOW" } else { "HRNet" }, |n| !orientation && n.starts_with("hoe_"))?;
        Ok(PoseModel { backbone, head })
    }

    /// Does the file at hand hold a MEBOW orientation head?
    pub fn has_head(w: &Weights) -> bool {
        w.names().iter().any(|n| n.starts_with("hoe_"))
    }

    /// Keypoints (heatmap channels) per crop.
    pub fn joints(&self) -> usize {
        self.backbone.joints()
    }

    /// Orientation bins, when the head is loaded.
    pub fn bins(&self) -> Option<usize> {
        self.head.as_ref().map(OrientationHead::bins)
    }

    /// One line: the backbone's widths, and the head's when loaded.
    pub fn describe(&self) -> String {
        match &self.head {
            Some(h) => format!("{}; {}", self.backbone.describe(), h.describe()),
            None => self.backbone.describe(),
        }
    }

    /// The graph for input `images` of shape `s`.
    pub fn build(&self, variant: ConvVariant, s: Shape, opt: &GraphOptions) -> Result<Graph> {
        if s.c != 3 {
            return Err(Error::invalid(format!("`images` must have 3 channels (RGB), got {}", s.c)));
        }
        let mut g = Graph::new(variant);
        let x = g.input("images", s);
        let crops = opt.decode.then(|| g.input("crops", Shape::new(s.n, 4, 1, 1)));
        let head = match (&self.head, opt.orientation) {
            (Some(h), true) => Some(h),
            (None, true) => return Err(Error::invalid("this model has no orientation head (hoe_* tensors)")),
            _ => None,
        };
        let out = match head {
            Some(_) => {
                let concat = TapConcat::alloc(&mut g, &self.backbone, s)?;
                let mut copy = |g: &mut Graph, stage: usize, t: TensorId| concat.copy(g, stage, t);
                let out = self.backbone.record(&mut g, x, Some(&mut copy))?;
                (out, Some(concat))
            }
            None => (self.backbone.record(&mut g, x, None)?, None),
        };
        let (out, concat) = out;
        let mut outputs = vec![];
        if opt.heatmaps {
            outputs.push(("heatmaps".to_string(), out.heatmaps));
        }
        let mut taps = vec![];
        if let (Some(h), Some(concat)) = (head, &concat) {
            let cat = concat.tensor(&mut g)?;
            let (probs, head_taps) = h.record(&mut g, cat)?;
            outputs.push(("orientation".to_string(), probs));
            let last = format!("stage{}.0", self.backbone.stages.len() + 1);
            taps.extend(out.taps.iter().filter(|(n, _)| *n == last).cloned());
            taps.extend(head_taps);
        } else {
            taps = out.taps;
        }
        if let Some(cs) = crops {
            let kp = g.heatmap_decode("keypoint_decode", out.heatmaps, cs)?;
            outputs.push(("keypoints".to_string(), kp));
        }
        if opt.intermediates {
            outputs.extend(taps);
        }
        for (name, t) in outputs {
            g.output(&name, t);
        }
        Ok(g)
    }
}

/// `Network` kinds "hrnet" and "mebow" (the same backbone, with MEBOW's orientation head
/// when `orientation`). Outputs `heatmaps` [N, K, H/4, W/4], then for "mebow" `orientation`
/// [N, bins], then (with intermediates) the golden taps: `stem`, `layer1`, `stage{s}.{b}`,
/// and `hoe_layer{L}` for the head.
pub struct PoseNetwork {
    model: Arc<PoseModel>,
    runner: Runner,
    orientation: bool,
}

impl PoseNetwork {
    /// Read the model from `w` (see [`PoseModel::load`]) for a network of kind "mebow" when
    /// `orientation`, "hrnet" otherwise.
    pub fn load(gpu: &Arc<Gpu>, w: &Weights, orientation: bool) -> Result<PoseNetwork> {
        let model = Arc::new(PoseModel::load(w, orientation)?);
        let m = model.clone();
        let variant = gpu.conv_variant();
        let runner = Runner::new(
            gpu,
            "images",
            Box::new(move |s, intermediates| {
                m.build(variant, s, &GraphOptions { intermediates, heatmaps: true, orientation, decode: false })
            }),
        );
        Ok(PoseNetwork { model, runner, orientation })
    }

    /// The model the graphs are built from.
    pub fn model(&self) -> &Arc<PoseModel> {
        &self.model
    }
}

impl Network for PoseNetwork {
    fn kind(&self) -> &'static str {
        if self.orientation {
            "mebow"
        } else {
            "hrnet"
        }
    }
    fn describe(&self) -> String {
        self.model.describe()
    }
    fn forward(&mut self, images: &HostTensor, intermediates: bool) -> Result<Vec<(String, HostTensor)>> {
        let mut out = self.runner.run(images, intermediates)?;
        // The graph keeps vectors as [N, C, 1, 1]; PyTorch's orientation is [N, bins].
        for (name, t) in &mut out {
            if name == "orientation" {
                t.shape.truncate(2);
            }
        }
        Ok(out)
    }
}
