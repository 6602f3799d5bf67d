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
use hpps::relabel::Peak;
use hpps_runtime::preprocess::{Crop, IMAGENET_MEAN, IMAGENET_STD};
use hpps_runtime::reference::decode_peak;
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
    /// Every distinct peak of the heatmaps, with each joint's response there
    /// ([`heatmap_peaks`]): what [`hpps::relabel::resolve_peaks`] labels.
    pub peaks: Vec<Peak>,
    /// The crop's heatmaps, kept for [`CropHeatmaps::strongest_near`].
    pub heatmaps: CropHeatmaps,
}

/// One crop's heatmaps ([joints, h, w], row-major) and the crop they map back through.
#[derive(Clone, Debug)]
pub struct CropHeatmaps {
    /// Heatmap rows.
    pub h: usize,
    /// Heatmap columns.
    pub w: usize,
    /// The maps, joint by joint.
    pub data: Vec<f32>,
    /// The crop that maps heatmap cells to image pixels.
    pub crop: Crop,
}

impl CropHeatmaps {
    /// The strongest response of joint `j`'s map within `r` cells (either axis) of the image
    /// point (`u`, `v`), with where it is in image pixels (HRNet's decode); `None` when the
    /// point is off the heatmap or `j` has no map.
    pub fn strongest_near(&self, j: usize, u: f64, v: f64, r: usize) -> Option<([f64; 2], f32)> {
        let (h, w) = (self.h, self.w);
        let plane = self.data.get(j * h * w..(j + 1) * h * w)?;
        let sc = self.crop.scale[0] as f64 * 200.0 / w as f64;
        let cx = (u - self.crop.center[0] as f64) / sc + 0.5 * w as f64;
        let cy = (v - self.crop.center[1] as f64) / sc + 0.5 * h as f64;
        if !(cx >= 0.0 && cy >= 0.0 && cx < w as f64 && cy < h as f64) {
            return None;
        }
        let (x, y) = (cx.round().min(w as f64 - 1.0) as usize, cy.round().min(h as f64 - 1.0) as usize);
        let mut best: Option<(f32, usize, usize)> = None;
        for yy in y.saturating_sub(r)..(y + r + 1).min(h) {
            for xx in x.saturating_sub(r)..(x + r + 1).min(w) {
                let s = plane[yy * w + xx];
                if !s.is_nan() && best.is_none_or(|b| s > b.0) {
                    best = Some((s, xx, yy));
                }
            }
        }
        best.map(|(s, xx, yy)| (locate_peak(plane, w, h, xx, yy, &self.crop), s))
    }
}

/// Where the peak at cell (`x`, `y`) of one `w` x `h` map is, in original image pixels.
///
/// The targets are Gaussians (σ 2 cells), so the log of the map near a peak is a quadratic:
/// fitted to the 3x3 cells around a local maximum (gradient and Hessian by central
/// differences, the idea of DARK, Zhang et al. 2020), its vertex is the peak to a fraction of a
/// cell, where HRNet's quarter-cell shift ([`decode_peak`]) is off by up to a quarter of a cell:
/// at docking range a cell is 10-17 image pixels, and the paper's criterion allows 6. Where the
/// fit does not apply (a border cell, a cell that is no local maximum, a non-positive cell, a
/// log that is not concave) it is HRNet's decode. The official decode stays the GPU's
/// ([`hpps_runtime::reference::heatmap_decode`]), which the parity goldens check.
pub fn locate_peak(plane: &[f32], w: usize, h: usize, x: usize, y: usize, crop: &Crop) -> [f64; 2] {
    let fallback = || decode_peak(plane, w, h, x, y, crop);
    if x == 0 || y == 0 || x + 1 >= w || y + 1 >= h {
        return fallback();
    }
    let at = |dx: isize, dy: isize| plane[(y as isize + dy) as usize * w + (x as isize + dx) as usize] as f64;
    let c = at(0, 0);
    let mut cells = [-1isize, 0, 1].into_iter().flat_map(|dy| [-1isize, 0, 1].map(|dx| at(dx, dy)));
    if cells.any(|v| v.is_nan() || v <= 0.0 || v > c) {
        return fallback();
    }
    let l = |dx: isize, dy: isize| at(dx, dy).ln();
    let (gx, gy) = (0.5 * (l(1, 0) - l(-1, 0)), 0.5 * (l(0, 1) - l(0, -1)));
    let hxx = l(1, 0) - 2.0 * l(0, 0) + l(-1, 0);
    let hyy = l(0, 1) - 2.0 * l(0, 0) + l(0, -1);
    let hxy = 0.25 * (l(1, 1) - l(1, -1) - l(-1, 1) + l(-1, -1));
    let det = hxx * hyy - hxy * hxy;
    if !(hxx < 0.0 && det > 0.0) {
        return fallback();
    }
    // The vertex of the quadratic: -H⁻¹ g, within the half cell a local maximum can be off.
    let ox = (-(hyy * gx - hxy * gy) / det).clamp(-0.5, 0.5);
    let oy = (-(hxx * gy - hxy * gx) / det).clamp(-0.5, 0.5);
    let sc = crop.scale[0] as f64 * 200.0 / w as f64;
    [
        crop.center[0] as f64 + (x as f64 + ox - w as f64 * 0.5) * sc,
        crop.center[1] as f64 + (y as f64 + oy - h as f64 * 0.5) * sc,
    ]
}

/// Heatmap local maxima below this value are not peaks (the geometry's `min_conf` is 0.2).
pub const PEAK_MIN: f32 = 0.1;
/// Local maxima of different joints' maps this close (heatmap cells, either axis) are one peak.
pub const PEAK_MERGE_CELLS: usize = 2;
/// Peaks kept per crop, strongest first.
pub const MAX_PEAKS: usize = 12;

/// The distinct peaks of one crop's heatmaps `hm` ([joints, h, w], row-major), in original
/// image pixels: local maxima of every joint's map of at least [`PEAK_MIN`], strongest first,
/// pooled across joints (within [`PEAK_MERGE_CELLS`] cells they are one place), each with the
/// largest response of every joint's map within that distance. A net that cannot tell the
/// wheels apart gives each wheel map a peak at every wheel; pooled, that is one peak per
/// wheel, responding to all four wheel labels. Positions are [`locate_peak`]'s.
pub fn heatmap_peaks(hm: &[f32], joints: usize, h: usize, w: usize, crop: &Crop) -> Vec<Peak> {
    let plane = |j: usize| &hm[j * h * w..(j + 1) * h * w];
    let mut maxima = vec![];
    for j in 0..joints {
        let p = plane(j);
        for y in 0..h {
            for x in 0..w {
                let v = p[y * w + x];
                if v.is_nan() || v < PEAK_MIN {
                    continue;
                }
                // A plateau counts once: strictly above earlier neighbours, at least the later ones.
                let is_max = (y.saturating_sub(1)..(y + 2).min(h)).all(|yy| {
                    (x.saturating_sub(1)..(x + 2).min(w)).all(|xx| {
                        let o = p[yy * w + xx];
                        (yy, xx) == (y, x) || if (yy, xx) < (y, x) { v > o } else { v >= o }
                    })
                });
                if is_max {
                    maxima.push((v, j, x, y));
                }
            }
        }
    }
    maxima.sort_by(|a, b| b.0.total_cmp(&a.0));
    let near = |a: (usize, usize), b: (usize, usize)| a.0.abs_diff(b.0).max(a.1.abs_diff(b.1)) <= PEAK_MERGE_CELLS;
    let mut places: Vec<(usize, usize, usize)> = vec![];
    for &(_, j, x, y) in &maxima {
        if places.len() < MAX_PEAKS && !places.iter().any(|&(_, px, py)| near((px, py), (x, y))) {
            places.push((j, x, y));
        }
    }
    places
        .into_iter()
        .map(|(j, x, y)| {
            let [u, v] = locate_peak(plane(j), w, h, x, y, crop);
            let r = PEAK_MERGE_CELLS;
            // Maxima within `r` cells (either way) were merged into this one: joints that
            // close look alike.
            let reach = std::f64::consts::SQRT_2 * r as f64 * crop.scale[0] as f64 * 200.0 / w as f64;
            let scores = (0..joints)
                .map(|k| {
                    let q = plane(k);
                    let mut m = f32::NEG_INFINITY;
                    for yy in y.saturating_sub(r)..(y + r + 1).min(h) {
                        for xx in x.saturating_sub(r)..(x + r + 1).min(w) {
                            m = m.max(q[yy * w + xx]);
                        }
                    }
                    m as f64
                })
                .collect();
            Peak { u, v, scores, reach }
        })
        .collect()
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
                    heatmaps: true,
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
        let mut heat = None;
        for (name, t) in out {
            match name.as_str() {
                "keypoints" => kps = Some(t),
                "heatmaps" => heat = Some(t),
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
        let heat = heat.ok_or_else(|| Error::invalid("internal: the keypoint graph has no `heatmaps` output"))?;
        heat.check_finite("the keypoint network's output `heatmaps`")?;
        let (hh, hw) = match heat.shape[..] {
            [_, _, h, w] => (h, w),
            _ => return Err(Error::invalid(format!("internal: heatmaps of shape {:?}, not [n, k, h, w]", heat.shape))),
        };
        if let Some(o) = &orientation {
            o.check_finite("the orientation network's output `orientation`")?;
        }
        let bins = orientation.as_ref().map(|o| o.numel() / n);
        Ok(crops
            .iter()
            .enumerate()
            .map(|(i, crop)| {
                let maps = &heat.data[i * k * hh * hw..(i + 1) * k * hh * hw];
                Pose {
                    crop: *crop,
                    keypoints: (0..k)
                        .map(|j| {
                            let r = &kps.data[(i * k + j) * 3..(i * k + j) * 3 + 3];
                            Keypoint { x: r[0], y: r[1], conf: r[2] }
                        })
                        .collect(),
                    orientation: orientation.as_ref().zip(bins).map(|(o, b)| o.data[i * b..(i + 1) * b].to_vec()),
                    peaks: heatmap_peaks(maps, k, hh, hw, crop),
                    heatmaps: CropHeatmaps { h: hh, w: hw, data: maps.to_vec(), crop: *crop },
                }
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hpps_runtime::reference::{heatmap_decode, Tensor};
    use hpps_runtime::Shape;

    /// Heatmaps [joints, 64, 48] with Gaussian blobs (σ 2 cells) at `blobs`: (joint, x, y, peak).
    fn maps(joints: usize, blobs: &[(usize, f32, f32, f32)]) -> Vec<f32> {
        let (h, w) = (64, 48);
        let mut hm = vec![0.0f32; joints * h * w];
        for &(j, bx, by, a) in blobs {
            for y in 0..h {
                for x in 0..w {
                    let d2 = (x as f32 - bx).powi(2) + (y as f32 - by).powi(2);
                    let v = &mut hm[(j * h + y) * w + x];
                    *v = v.max(a * (-d2 / 8.0).exp());
                }
            }
        }
        hm
    }

    #[test]
    fn peaks_are_pooled_across_joints_and_the_strongest_is_where_the_decode_puts_it() {
        let crop = Crop { center: [300.0, 200.0], scale: [0.96, 1.28] };
        // Joints 0 and 1 see the same two wheels (as the bundled net's wheel maps do), joint 2
        // one of them a cell off, joint 3 its own place; a faint bump stays under PEAK_MIN.
        let blobs = [(0, 10.0, 50.0, 0.9), (0, 30.0, 52.0, 0.7), (1, 10.0, 50.0, 0.8), (1, 30.0, 52.0, 0.75)];
        let hm = maps(4, &[&blobs[..], &[(2, 31.0, 52.0, 0.6), (3, 24.0, 8.0, 0.95), (3, 40.0, 20.0, 0.05)]].concat());
        let peaks = heatmap_peaks(&hm, 4, 64, 48, &crop);
        assert_eq!(peaks.len(), 3, "{peaks:?}");
        // Strongest first: joint 3's own place, then the two wheels.
        assert_eq!(peaks.iter().map(|p| p.best().0).collect::<Vec<_>>(), vec![3, 0, 1]);
        let wheel = &peaks[2];
        assert!((wheel.scores[0] - 0.7).abs() < 1e-6 && (wheel.scores[1] - 0.75).abs() < 1e-6, "{wheel:?}");
        assert!((wheel.scores[2] - 0.6).abs() < 1e-6 && wheel.scores[3] < 0.01, "{wheel:?}");
        // Blobs centred on cells: each joint's strongest peak is where the reference decode puts it.
        let t = Tensor::new(Shape::new(1, 4, 64, 48), hm.iter().map(|&v| v as f64).collect());
        let decoded = heatmap_decode(&t, &[crop]);
        for (j, d) in decoded.iter().enumerate() {
            let p =
                peaks.iter().filter(|p| p.scores[j] > 0.1).max_by(|a, b| a.scores[j].total_cmp(&b.scores[j])).unwrap();
            if p.best().0 == j {
                assert!((p.u - d[0]).abs() < 1e-4 && (p.v - d[1]).abs() < 1e-4, "joint {j}: {p:?} vs {d:?}");
            }
        }
        // Pixels: the crop's affine (scale 0.96 * 200 / 48 = 4 px per cell).
        assert!(
            (peaks[0].u - (300.0 + (24.0 - 24.0) * 4.0)).abs() < 1.01
                && (peaks[0].v - (200.0 + (8.0 - 32.0) * 4.0)).abs() < 1.01
        );
    }

    #[test]
    fn a_shoulder_with_no_peak_of_its_own_is_found_beside_where_it_is_asked_for() {
        // One map with a ridge along row 50, brightest at column 10 and falling towards
        // column 22 (the bundled net's handle map: one peak, the other handle a shoulder).
        let (h, w) = (64usize, 48usize);
        let mut hm = vec![0.0f32; h * w];
        for y in 0..h {
            for x in 10..=22 {
                hm[y * w + x] = (0.9 - 0.05 * (x - 10) as f32) * (-((y as f32 - 50.0).powi(2)) / 8.0).exp();
            }
        }
        let crop = Crop { center: [300.0, 200.0], scale: [0.96, 1.28] };
        assert_eq!(heatmap_peaks(&hm, 1, h, w, &crop).len(), 1, "the shoulder is no peak");
        let maps = CropHeatmaps { h, w, data: hm, crop };
        let sc = 0.96 * 200.0 / w as f64;
        let image = |x: f64, y: f64| (300.0 + (x - 24.0) * sc, 200.0 + (y - 32.0) * sc);
        let (u, v) = image(22.0, 50.0);
        let ([pu, pv], s) = maps.strongest_near(0, u, v, 2).unwrap();
        // The window's brightest cell is column 20, two cells towards the peak.
        assert!((s - 0.4).abs() < 1e-6, "{s}");
        let (eu, ev) = image(20.0, 50.0);
        assert!((pu - eu).abs() <= 0.25 * sc + 1e-4 && (pv - ev).abs() < 1e-4, "({pu}, {pv}) vs ({eu}, {ev})");
        let (fu, fv) = image(40.0, 10.0);
        assert!(maps.strongest_near(0, fu, fv, 2).is_some_and(|(_, s)| s == 0.0), "nothing responds there");
        assert!(maps.strongest_near(0, 300.0 + 30.0 * sc, v, 2).is_none(), "off the heatmap");
        assert!(maps.strongest_near(1, u, v, 2).is_none(), "no map for joint 1");
    }

    #[test]
    fn a_gaussian_peak_between_cells_is_located_to_a_fraction_of_a_cell() {
        let crop = Crop { center: [300.0, 200.0], scale: [0.96, 1.28] };
        let sc = 0.96 * 200.0 / 48.0;
        let (mut fit, mut quarter) = (0.0f64, 0.0f64);
        for &(bx, by) in &[(17.3f32, 40.7f32), (30.5, 12.2), (8.9, 55.45), (24.0, 32.0), (40.2, 20.6)] {
            let hm = maps(1, &[(0, bx, by, 0.8)]);
            let peaks = heatmap_peaks(&hm, 1, 64, 48, &crop);
            assert_eq!(peaks.len(), 1, "{peaks:?}");
            let truth = (300.0 + (bx as f64 - 24.0) * sc, 200.0 + (by as f64 - 32.0) * sc);
            let err = |u: f64, v: f64| (u - truth.0).abs().max((v - truth.1).abs()) / sc;
            fit = fit.max(err(peaks[0].u, peaks[0].v));
            let (x, y) = ((bx.round()) as usize, (by.round()) as usize);
            let [qu, qv] = decode_peak(&hm, 48, 64, x, y, &crop);
            quarter = quarter.max(err(qu, qv));
        }
        assert!(fit < 0.01, "fitted peak {fit} cells off");
        assert!(quarter > 0.2, "HRNet's quarter shift is up to a quarter cell off ({quarter})");
    }

    #[test]
    fn a_map_the_fit_does_not_apply_to_gets_the_quarter_shift() {
        let crop = Crop { center: [300.0, 200.0], scale: [0.96, 1.28] };
        // A peak with a zero neighbour (no log), and one on the border.
        let mut hm = vec![0.0f32; 64 * 48];
        hm[20 * 48 + 10] = 0.9;
        hm[20 * 48 + 11] = 0.5;
        hm[30] = 0.7;
        for &(x, y) in &[(10usize, 20usize), (30, 0)] {
            assert_eq!(locate_peak(&hm, 48, 64, x, y, &crop), decode_peak(&hm, 48, 64, x, y, &crop));
        }
    }

    #[test]
    fn flat_maps_have_no_peaks() {
        let crop = Crop { center: [100.0, 100.0], scale: [1.0, 1.33] };
        assert!(heatmap_peaks(&vec![0.0; 2 * 64 * 48], 2, 64, 48, &crop).is_empty());
        assert_eq!(heatmap_peaks(&vec![0.5; 64 * 48], 1, 64, 48, &crop).len(), 1, "a plateau is one peak");
    }
}
