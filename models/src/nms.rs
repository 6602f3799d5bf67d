//! YOLOv5's `non_max_suppression` on the host, and the way back from letterboxed input
//! pixels to the original image.
//!
//! Semantics of ultralytics `utils/general.py` with `multi_label=False`: keep rows with
//! objectness > conf, conf = obj × best class score (first maximum), keep conf > conf, sort
//! by conf (descending, stable), at most `max_nms` candidates, greedy NMS per class (a box
//! is dropped when its IoU with a kept box of its class is > iou; with `agnostic`, over all
//! classes), at most `max_det` boxes. Per class instead of the 7680-px offset trick: the
//! same result, without its limit on image size.
use hpps_runtime::preprocess::Letterbox;
use hpps_runtime::{Error, HostTensor, Result};

/// Thresholds, YOLOv5's defaults by `Default`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NmsConfig {
    /// Confidence threshold in [0, 1], applied to the objectness and then to obj × class score.
    pub conf: f32,
    /// IoU above which a box is suppressed by a kept one, in [0, 1].
    pub iou: f32,
    /// Most boxes kept per image.
    pub max_det: usize,
    /// Candidates kept for NMS after sorting (ultralytics `max_nms`).
    pub max_nms: usize,
    /// Suppress across classes.
    pub agnostic: bool,
}

impl Default for NmsConfig {
    fn default() -> Self {
        NmsConfig {
            conf: 0.25,
            iou: 0.45,
            max_det: 300,
            max_nms: 30000,
            agnostic: false,
        }
    }
}

impl NmsConfig {
    /// The thresholds of YOLOv5's `val.py` for measuring AP (confidence 0.001, IoU 0.6): a
    /// pipeline's own confidence threshold would cut the precision-recall curve short.
    pub const AP: NmsConfig = NmsConfig {
        conf: 0.001,
        iou: 0.6,
        max_det: 300,
        max_nms: 30000,
        agnostic: false,
    };

    /// Fails unless both thresholds are in [0, 1] and `max_det` ≥ 1.
    pub fn check(&self) -> Result<()> {
        if !(0.0..=1.0).contains(&self.conf) {
            return Err(Error::invalid(format!("confidence threshold {} is outside 0..1", self.conf)));
        }
        if !(0.0..=1.0).contains(&self.iou) {
            return Err(Error::invalid(format!("IoU threshold {} is outside 0..1", self.iou)));
        }
        if self.max_det == 0 {
            return Err(Error::invalid("max_det must be at least 1"));
        }
        Ok(())
    }
}

/// One box: corners, confidence (obj × class score) and class index.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Detection {
    /// Left edge, pixels.
    pub x0: f32,
    /// Top edge, pixels.
    pub y0: f32,
    /// Right edge, pixels.
    pub x1: f32,
    /// Bottom edge, pixels.
    pub y1: f32,
    /// Objectness × best class score.
    pub conf: f32,
    /// Index of the best class (into the model's class names).
    pub class: usize,
}

impl Detection {
    /// Area in square pixels (0 for an inverted box).
    pub fn area(&self) -> f64 {
        ((self.x1 - self.x0) as f64).max(0.0) * ((self.y1 - self.y0) as f64).max(0.0)
    }

    /// Map from network-input pixels back to an original image of `w` x `h` through the
    /// letterbox that made the input, clipped to the image (ultralytics `scale_boxes`).
    pub fn unletterbox(&self, lb: &Letterbox, w: u32, h: u32) -> Detection {
        let (x0, y0) = lb.unmap(self.x0, self.y0);
        let (x1, y1) = lb.unmap(self.x1, self.y1);
        let (w, h) = (w as f32, h as f32);
        Detection {
            x0: x0.clamp(0.0, w),
            y0: y0.clamp(0.0, h),
            x1: x1.clamp(0.0, w),
            y1: y1.clamp(0.0, h),
            ..*self
        }
    }
}

/// Intersection over union, areas without the +1 of old VOC code.
pub fn iou(a: &Detection, b: &Detection) -> f64 {
    let iw = (a.x1.min(b.x1) as f64 - a.x0.max(b.x0) as f64).max(0.0);
    let ih = (a.y1.min(b.y1) as f64 - a.y0.max(b.y0) as f64).max(0.0);
    let inter = iw * ih;
    let union = a.area() + b.area() - inter;
    if union > 0.0 {
        inter / union
    } else {
        0.0
    }
}

/// Candidates of one image's rows [A, 5 + nc]: (cx, cy, w, h, obj, classes...).
fn candidates(rows: &[f32], no: usize, conf: f32) -> Vec<Detection> {
    let mut out = vec![];
    for r in rows.chunks_exact(no) {
        let obj = r[4];
        if obj.is_nan() || obj <= conf {
            continue;
        }
        let mut best = 0;
        for c in 1..no - 5 {
            if r[5 + c] > r[5 + best] {
                best = c;
            }
        }
        let score = r[5 + best] * obj;
        if score > conf {
            let (hw, hh) = (r[2] / 2.0, r[3] / 2.0);
            out.push(Detection {
                x0: r[0] - hw,
                y0: r[1] - hh,
                x1: r[0] + hw,
                y1: r[1] + hh,
                conf: score,
                class: best,
            });
        }
    }
    out
}

/// Greedy NMS over boxes sorted by descending confidence; returns the kept ones in order.
fn greedy(sorted: &[Detection], iou_thres: f32, agnostic: bool) -> Vec<Detection> {
    let mut kept: Vec<Detection> = vec![];
    let mut alive = vec![true; sorted.len()];
    for i in 0..sorted.len() {
        if !alive[i] {
            continue;
        }
        let a = sorted[i];
        kept.push(a);
        for j in i + 1..sorted.len() {
            if alive[j] && (agnostic || sorted[j].class == a.class) && iou(&a, &sorted[j]) > iou_thres as f64 {
                alive[j] = false;
            }
        }
    }
    kept
}

/// NMS of one image's prediction rows (`no` = 5 + nc values per row).
pub fn nms_rows(rows: &[f32], no: usize, cfg: &NmsConfig) -> Vec<Detection> {
    let mut c = candidates(rows, no, cfg.conf);
    c.sort_by(|a, b| b.conf.total_cmp(&a.conf));
    c.truncate(cfg.max_nms);
    let mut kept = if cfg.agnostic {
        greedy(&c, cfg.iou, true)
    } else {
        // Classes never suppress each other, so NMS per class then a merge is the same as the
        // offset trick, at a fraction of the pairwise tests.
        let nc = no - 5;
        let mut per: Vec<Vec<Detection>> = vec![vec![]; nc];
        for d in c {
            per[d.class].push(d);
        }
        let mut all: Vec<Detection> = per.iter().flat_map(|p| greedy(p, cfg.iou, false)).collect();
        all.sort_by(|a, b| b.conf.total_cmp(&a.conf));
        all
    };
    kept.truncate(cfg.max_det);
    kept
}

/// NMS of a batch `pred` [N, A, 5 + nc]: the detections of each image, in input pixels.
pub fn nms(pred: &HostTensor, cfg: &NmsConfig) -> Result<Vec<Vec<Detection>>> {
    cfg.check()?;
    if pred.shape.len() != 3 || pred.shape[2] < 6 || pred.data.len() != pred.shape.iter().product::<usize>() {
        return Err(Error::invalid(format!(
            "NMS needs pred [N, A, 5 + classes] with at least one class, got shape {:?}",
            pred.shape
        )));
    }
    let (a, no) = (pred.shape[1], pred.shape[2]);
    if a == 0 {
        return Ok(vec![vec![]; pred.shape[0]]);
    }
    Ok(pred.data.chunks_exact(a * no).map(|rows| nms_rows(rows, no, cfg)).collect())
}
