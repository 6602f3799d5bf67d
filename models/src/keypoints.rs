//! Keypoints (and orientation) for detection boxes of one frame, all on the GPU: every box
//! becomes an HRNet crop (`_xywh2cs`: aspect of the input, 1.25 padding, pixel_std 200),
//! all crops of the frame are warped and normalised by one pre-processing dispatch into one
//! batch, the network runs on that batch and the heatmaps are decoded on the GPU
//! (argmax, quarter-pixel shift, back to original pixels). Only keypoints and orientation
//! probabilities are read back.
//!
//! Two deployments: one MEBOW file giving keypoints and orientation together, or a keypoint
//! HRNet plus a separate orientation network (a MEBOW file whose heatmaps are not used).
use crate::hrnet::{GraphOptions, PoseModel};
use crate::runner::{extend, halve_on_limit};
use hpps_runtime::preprocess::{Crop, IMAGENET_MEAN, IMAGENET_STD};
use hpps_runtime::{Error, Executable, Gpu, Image, Preprocessor, Result, Shape, Weights};
use std::collections::HashMap;
use std::sync::Arc;

/// HRNet's padding of the box (`scale *= 1.25`).
pub const BOX_PADDING: f32 = 1.25;

/// One decoded joint, in original image pixels; `conf` is the heatmap peak value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Keypoint {
    /// Column, original image pixels.
    pub x: f32,
    /// Row, original image pixels.
    pub y: f32,
    /// Heatmap peak value.
    pub conf: f32,
}

/// The result for one box.
#[derive(Clone, Debug)]
pub struct Pose {
    /// The network-input crop made from the box.
    pub crop: Crop,
    /// One per joint, in the network's channel order.
    pub keypoints: Vec<Keypoint>,
    /// Softmax over the bins (bin j = j·360/B degrees), when an orientation net is loaded.
    pub orientation: Option<Vec<f32>>,
}

/// Check a box (x0, y0, x1, y1) in pixels of a `width` x `height` image and turn it into
/// a crop of aspect `aspect` (w/h). A box of zero area or one that does not overlap the
/// image is an error naming the box.
pub fn crop_for_box(b: [f32; 4], width: u32, height: u32, aspect: f32) -> Result<Crop> {
    let [x0, y0, x1, y1] = b;
    if b.iter().any(|v| !v.is_finite()) {
        return Err(Error::invalid(format!("box ({x0}, {y0}, {x1}, {y1}) has a non-finite coordinate")));
    }
    if !(x1 > x0 && y1 > y0) {
        return Err(Error::invalid(format!("box ({x0}, {y0}, {x1}, {y1}) has zero area (need x0 < x1 and y0 < y1)")));
    }
    if x0 >= width as f32 || y0 >= height as f32 || x1 <= 0.0 || y1 <= 0.0 {
        return Err(Error::invalid(format!("box ({x0}, {y0}, {x1}, {y1}) lies outside the {width}x{height} image")));
    }
    Crop::from_box(x0, y0, x1, y1, aspect, BOX_PADDING)
}

struct Compiled {
    keypoints: Executable,
    orientation: Option<Executable>,
}

/// Loaded networks plus their compiled executables per crop count.
pub struct PoseEstimator {
    gpu: Arc<Gpu>,
    pre: Preprocessor,
    keypoint_model: Arc<PoseModel>,
    orientation_model: Option<Arc<PoseModel>>,
    crop_w: u32,
    crop_h: u32,
    cache: HashMap<usize, Compiled>,
}

impl PoseEstimator {
    /// `keypoints`: an HRNet or MEBOW file. `orientation`: a separate MEBOW file; when
    /// absent and `keypoints` is a MEBOW file, its own head gives the orientation.
    /// Crops are 192x256 (W x H) as the official models; see [`PoseEstimator::with_crop_size`].
    pub fn new(gpu: &Arc<Gpu>, keypoints: &Weights, orientation: Option<&Weights>) -> Result<PoseEstimator> {
        let own_head = orientation.is_none() && PoseModel::has_head(keypoints);
        let keypoint_model = Arc::new(PoseModel::load(keypoints, own_head)?);
        let orientation_model = match orientation {
            Some(w) => Some(Arc::new(PoseModel::load(w, true)?)),
            None => None,
        };
        Ok(PoseEstimator {
            gpu: gpu.clone(),
            pre: Preprocessor::new(gpu),
            keypoint_model,
            orientation_model,
            crop_w: 192,
            crop_h: 256,
            cache: HashMap::new(),
        })
    }

    /// Network input size (crop width and height in pixels).
    pub fn with_crop_size(mut self, width: u32, height: u32) -> Result<PoseEstimator> {
        let m = self.keypoint_model.backbone.input_multiple() as u32;
        let m2 = self.orientation_model.as_ref().map(|o| o.backbone.input_multiple() as u32).unwrap_or(1);
        let m = m.max(m2);
        if width == 0 || height == 0 || !width.is_multiple_of(m) || !height.is_multiple_of(m) {
            return Err(Error::invalid(format!(
                "crop size {width}x{height}: width and height must be multiples of {m}"
            )));
        }
        self.crop_w = width;
        self.crop_h = height;
        self.cache.clear();
        Ok(self)
    }

    /// Keypoints per box.
    pub fn joints(&self) -> usize {
        self.keypoint_model.joints()
    }

    /// Orientation bins, when orientation is estimated.
    pub fn bins(&self) -> Option<usize> {
        match &self.orientation_model {
            Some(o) => o.bins(),
            None => self.keypoint_model.bins(),
        }
    }

    /// What was loaded: the keypoint model and, if separate, the orientation model.
    pub fn describe(&self) -> String {
        match &self.orientation_model {
            Some(o) => format!("keypoints: {}\norientation: {}", self.keypoint_model.describe(), o.describe()),
            None => self.keypoint_model.describe(),
        }
    }

    /// Compile (and warm up) the executables for `n` crops now rather than on first use.
    pub fn prepare(&mut self, n: usize) -> Result<()> {
        self.compiled(n).map(|_| ())
    }

    fn compiled(&mut self, n: usize) -> Result<&Compiled> {
        if !self.cache.contains_key(&n) {
            let variant = self.gpu.conv_variant();
            let s = Shape::new(n, 3, self.crop_h as usize, self.crop_w as usize);
            let own = self.keypoint_model.head.is_some();
            let mut g = self.keypoint_model.build(
                variant,
                s,
                &GraphOptions {
                    intermediates: false,
                    heatmaps: false,
                    orientation: own,
                    decode: true,
                },
            )?;
            self.gpu.tune(&mut g)?;
            let keypoints = Executable::compile(&self.gpu, g)?;
            let orientation = match &self.orientation_model {
                Some(m) => {
                    let opt = GraphOptions {
                        intermediates: false,
                        heatmaps: false,
                        orientation: true,
                        decode: false,
                    };
                    let mut g = m.build(variant, s, &opt)?;
                    self.gpu.tune(&mut g)?;
                    Some(Executable::compile(&self.gpu, g)?)
                }
                None => None,
            };
            self.cache.insert(n, Compiled { keypoints, orientation });
        }
        Ok(&self.cache[&n])
    }

    /// Keypoints (and orientation) for every box of `image`, one batch for all boxes.
    /// Boxes are (x0, y0, x1, y1) in image pixels.
    pub fn estimate(&mut self, image: &Image, boxes: &[[f32; 4]]) -> Result<Vec<Pose>> {
        let aspect = self.crop_w as f32 / self.crop_h as f32;
        let crops = boxes
            .iter()
            .enumerate()
            .map(|(i, b)| {
                crop_for_box(*b, image.width, image.height, aspect).map_err(|e| Error::invalid(format!("box {i}: {e}")))
            })
            .collect::<Result<Vec<_>>>()?;
        if crops.is_empty() {
            return Ok(vec![]);
        }
        self.run_crops(image, &crops)
    }

    /// As [`PoseEstimator::estimate`] for crops already computed.
    pub fn run_crops(&mut self, image: &Image, crops: &[Crop]) -> Result<Vec<Pose>> {
        halve_on_limit(crops, &mut |part| self.run_batch(image, part), &extend)
    }

    fn run_batch(&mut self, image: &Image, crops: &[Crop]) -> Result<Vec<Pose>> {
        let n = crops.len();
        let (w, h) = (self.crop_w, self.crop_h);
        let k = self.joints();
        self.compiled(n)?;
        let Self { cache, pre, .. } = self;
        let c = &cache[&n];
        let cs: Vec<f32> = crops.iter().flat_map(|c| [c.center[0], c.center[1], c.scale[0], c.scale[1]]).collect();
        c.keypoints.write_input("crops", &cs)?;
        pre.prepare_crops(image, crops, c.keypoints.input_buffer("images")?, w, h, IMAGENET_MEAN, IMAGENET_STD)?;
        let out = c.keypoints.run_with(|enc| pre.record(enc))?;
        let mut orientation = None;
        let mut kps = None;
        for (name, t) in out {
            match name.as_str() {
                "keypoints" => kps = Some(t),
                "orientation" => orientation = Some(t),
                _ => {}
            }
        }
        if let Some(exe) = &c.orientation {
            pre.prepare_crops(image, crops, exe.input_buffer("images")?, w, h, IMAGENET_MEAN, IMAGENET_STD)?;
            orientation =
                exe.run_with(|enc| pre.record(enc))?.into_iter().find(|(n, _)| n == "orientation").map(|(_, t)| t);
        }
        let kps = kps.ok_or_else(|| Error::invalid("internal: the keypoint graph has no `keypoints` output"))?;
        kps.check_finite("the keypoint network's output `keypoints`")?;
        if let Some(o) = &orientation {
            o.check_finite("the orientation network's output `orientation`")?;
        }
        let bins = orientation.as_ref().map(|o| o.numel() / n);
        Ok(crops
            .iter()
            .enumerate()
            .map(|(i, crop)| Pose {
                crop: *crop,
                keypoints: (0..k)
                    .map(|j| {
                        let r = &kps.data[(i * k + j) * 3..(i * k + j) * 3 + 3];
                        Keypoint { x: r[0], y: r[1], conf: r[2] }
                    })
                    .collect(),
                orientation: orientation.as_ref().zip(bins).map(|(o, b)| o.data[i * b..(i + 1) * b].to_vec()),
            })
            .collect())
    }
}
