//! HRNet pose network (official deep-high-resolution-net tensor names), built from its
//! weights alone: any stem/layer1 width, any stage configuration (branches, modules,
//! blocks, BASIC or BOTTLENECK, channels) and any joint count.
//!
//! [`PoseModel`] is the backbone plus, for MEBOW files, the orientation head; its
//! [`PoseModel::build`] records the graph for one input shape with the outputs asked for
//! (heatmaps, orientation, GPU keypoint decode, golden intermediates).
pub mod backbone;
pub mod blocks;
pub mod synth;

pub use backbone::Backbone;

use crate::mebow::OrientationHead;
use crate::{Network, Runner};
use hpps_runtime::{ConvVariant, Error, Gpu, Graph, HostTensor, Result, Shape, Weights};
use std::sync::Arc;

/// What a graph built by [`PoseModel::build`] outputs, in this order: `heatmaps`,
/// `orientation` [n, bins, 1, 1], `keypoints` [n, k, 3] (needs the input `crops`
/// [n, 4, 1, 1] = cx, cy, sx, sy), then the intermediates.
#[derive(Clone, Copy, Debug)]
pub struct GraphOptions {
    pub intermediates: bool,
    pub heatmaps: bool,
    pub orientation: bool,
    pub decode: bool,
}

/// An HRNet, with MEBOW's orientation head when the file has one and it was asked for.
#[derive(Clone, Debug)]
pub struct PoseModel {
    pub backbone: Backbone,
    pub head: Option<OrientationHead>,
}

impl PoseModel {
    /// Read the model. With `orientation`, the `hoe_*` head is required; without, a head
    /// in the file is ignored (a MEBOW file used for keypoints only). Any other tensor the
    /// model does not use is an error, as PyTorch's strict loading.
    pub fn load(w: &Weights, orientation: bool) -> Result<PoseModel> {
        let backbone = Backbone::load(w)?;
        let head =
            if orientation { Some(OrientationHead::load(w, backbone.branch0_channels().iter().sum())?) } else { None };
        let unused: Vec<String> = w
            .unused()
            .into_iter()
            .filter(|n| !n.ends_with("num_batches_tracked") && (orientation || !n.starts_with("hoe_")))
            .collect();
        if !unused.is_empty() {
            let shown: Vec<&str> = unused.iter().take(5).map(String::as_str).collect();
            return Err(Error::invalid(format!(
                "{}: {} tensor(s) are not part of the HRNet{} structure read from the file: {}{}",
                w.path().display(),
                unused.len(),
                if orientation { "/MEBOW" } else { "" },
                shown.join(", "),
                if unused.len() > 5 { ", ..." } else { "" }
            )));
        }
        Ok(PoseModel { backbone, head })
    }

    /// Does the file at hand hold a MEBOW orientation head?
    pub fn has_head(w: &Weights) -> bool {
        w.names().iter().any(|n| n.starts_with("hoe_"))
    }

    pub fn joints(&self) -> usize {
        self.backbone.joints()
    }

    pub fn bins(&self) -> Option<usize> {
        self.head.as_ref().map(OrientationHead::bins)
    }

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
        let slots = match head {
            Some(_) => {
                let ch = self.backbone.branch0_channels();
                let m = self.backbone.input_multiple();
                if !s.h.is_multiple_of(m) || !s.w.is_multiple_of(m) {
                    return Err(Error::invalid(format!(
                        "input of {}x{} (HxW): this HRNet needs height and width that are multiples of {m}",
                        s.h, s.w
                    )));
                }
                let root = g.alloc(s.n, ch.iter().sum(), s.h / 4, s.w / 4);
                let mut views = vec![];
                let mut off = 0;
                for c in ch {
                    views.push(g.view(root, off, c)?);
                    off += c;
                }
                Some((root, views))
            }
            None => None,
        };
        let out = self.backbone.record(&mut g, x, slots.as_ref().map(|(_, v)| v.as_slice()))?;
        let mut outputs = vec![];
        if opt.heatmaps {
            outputs.push(("heatmaps".to_string(), out.heatmaps));
        }
        let mut taps = vec![];
        if let (Some(h), Some((root, _))) = (head, &slots) {
            let cat = g.view(*root, 0, h.cin)?;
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
