//! Anchor-based YOLOv5 (ultralytics v6.0–v7.0) on the runtime, built from the official
//! state_dict names alone: any depth/width multiple, any class count, any anchors.
//!
//! * [`arch`]: the yaml layer table; [`modules`]: `Conv`, `Bottleneck`, `C3`, `SPPF` and
//!   `Detect`, each loaded from its prefix and recorded by `forward`; [`load`]: the table
//!   walked into a [`Model`]; [`graph`]: the forward pass; [`random_weights`]: seeded random
//!   state_dicts in the official layout (benchmarks, tests).
//! * [`Yolov5`] implements [`Network`] (`pred` [N, A, 5 + nc], then the golden taps) and
//!   runs the whole detector on images: GPU letterbox, forward, host NMS, boxes mapped back.
pub mod arch;
pub mod graph;
pub mod load;
pub mod modules;
pub mod random_weights;

pub use load::Model;

use crate::nms::{nms, Detection, NmsConfig};
use crate::runner::{extend, halve_on_limit};
use crate::{Network, Runner};
use hpps_runtime::preprocess::Letterbox;
use hpps_runtime::{Error, Gpu, HostTensor, Image, Preprocessor, Result, Shape, Weights};
use std::sync::Arc;

/// Detections of one image, in original image pixels, and where the letterbox put it.
#[derive(Clone, Debug)]
pub struct ImageDetections {
    /// How the image was scaled and padded into the network input.
    pub letterbox: Letterbox,
    /// After NMS, in original image pixels.
    pub detections: Vec<Detection>,
}

/// The YOLOv5 detector on a GPU: the model read from its weights and its compiled graphs.
pub struct Yolov5 {
    model: Arc<Model>,
    runner: Runner,
    pre: Preprocessor,
}

impl Yolov5 {
    /// Read the model from `weights` (see [`load::load`]); graphs are compiled per input
    /// shape on first use.
    pub fn new(gpu: &Arc<Gpu>, weights: &Weights) -> Result<Yolov5> {
        let model = Arc::new(load::load(weights)?);
        let variant = gpu.conv_variant();
        let m = model.clone();
        let runner = Runner::new(gpu, "images", Box::new(move |s, inter| graph::build(&m, variant, s, inter)));
        Ok(Yolov5 { model, runner, pre: Preprocessor::new(gpu) })
    }

    /// The model read from the weights.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Class names (from the metadata `names`, else `class<i>`).
    pub fn names(&self) -> &[String] {
        &self.model.names
    }

    /// The compiled forward pass for a batch shape (compiled once per shape, then cached).
    pub fn executable(&mut self, s: Shape) -> Result<&hpps_runtime::Executable> {
        graph::check_input(s)?;
        self.runner.executable(s, false)
    }

    /// Letterbox `images` to `width` x `height` on the GPU, run, NMS on the host, and map the
    /// boxes back to each original image (clipped to it). Batches that exceed the device
    /// limits are split.
    pub fn detect(
        &mut self,
        images: &[&Image],
        width: usize,
        height: usize,
        cfg: &NmsConfig,
    ) -> Result<Vec<ImageDetections>> {
        let per_image = self.detect_each(images, width, height, std::slice::from_ref(cfg))?;
        Ok(per_image.into_iter().map(|mut d| d.remove(0)).collect())
    }

    /// [`Yolov5::detect`] with several NMS settings on one forward pass: per image, one result
    /// per entry of `cfgs`, in order. An evaluation scores AP on every detection from confidence
    /// 0.001 while the pipeline acts on those above 0.25; the network runs once for both.
    pub fn detect_each(
        &mut self,
        images: &[&Image],
        width: usize,
        height: usize,
        cfgs: &[NmsConfig],
    ) -> Result<Vec<Vec<ImageDetections>>> {
        if images.is_empty() {
            return Ok(vec![]);
        }
        graph::check_input(Shape::new(images.len(), 3, height, width))?;
        if cfgs.is_empty() {
            return Err(Error::invalid("detect_each needs at least one NMS setting"));
        }
        for cfg in cfgs {
            cfg.check()?;
        }
        halve_on_limit(images, &mut |part| self.detect_batch(part, width, height, cfgs), &extend)
    }

    /// [`Yolov5::detect_each`] on one batch, as large as given.
    fn detect_batch(
        &mut self,
        images: &[&Image],
        width: usize,
        height: usize,
        cfgs: &[NmsConfig],
    ) -> Result<Vec<Vec<ImageDetections>>> {
        let s = Shape::new(images.len(), 3, height, width);
        let exe = self.runner.executable(s, false)?;
        let boxes = self.pre.prepare_letterbox(images, exe.input_buffer("images")?, width as u32, height as u32)?;
        let pre = &mut self.pre;
        let outputs = exe.run_with(|enc| pre.record(enc))?;
        let pred = outputs
            .into_iter()
            .find(|(n, _)| n == "pred")
            .map(|(_, t)| t)
            .ok_or_else(|| Error::invalid("no pred output"))?;
        pred.check_finite("the detector's output `pred`")?;
        let per_cfg = cfgs.iter().map(|cfg| nms(&pred, cfg)).collect::<Result<Vec<_>>>()?;
        Ok((0..images.len())
            .map(|i| {
                let (lb, img) = (boxes[i], images[i]);
                per_cfg
                    .iter()
                    .map(|per_image| ImageDetections {
                        letterbox: lb,
                        detections: per_image[i].iter().map(|d| d.unletterbox(&lb, img.width, img.height)).collect(),
                    })
                    .collect()
            })
            .collect())
    }
}

impl Network for Yolov5 {
    fn kind(&self) -> &'static str {
        "yolov5"
    }

    fn describe(&self) -> String {
        let m = &self.model;
        let fmt = |v: Option<f64>| v.map(|v| format!("{v}")).unwrap_or_else(|| "custom".into());
        let variant = m.variant().map(|v| format!(" = yolov5{v}")).unwrap_or_default();
        let mut names = m.names.iter().take(6).cloned().collect::<Vec<_>>().join(", ");
        if m.nc > 6 {
            names.push_str(", ...");
        }
        format!(
            "yolov5 (depth {}, width {}{variant}; C3 repeats {:?}; stem {} channels), {} classes [{names}], {} anchors x 3 levels, {:.2} M parameters",
            fmt(m.depth_multiple),
            fmt(m.width_multiple),
            m.repeats,
            m.channels[0],
            m.nc,
            m.na(),
            m.parameters() as f64 / 1e6
        )
    }

    fn forward(&mut self, images: &HostTensor, intermediates: bool) -> Result<Vec<(String, HostTensor)>> {
        if images.shape.len() != 4 {
            return Err(Error::invalid(format!(
                "YOLOv5 input `images` must have rank 4 [N, 3, H, W], got rank {} (shape {:?})",
                images.shape.len(),
                images.shape
            )));
        }
        let s = Shape::new(images.shape[0], images.shape[1], images.shape[2], images.shape[3]);
        graph::check_input(s)?;
        if images.data.len() != s.numel() {
            return Err(Error::invalid(format!(
                "`images` has {} values for shape {:?}",
                images.data.len(),
                images.shape
            )));
        }
        self.runner.run(images, intermediates)
    }
}
