//! One frame of HPPS perception, shared by the demo, `hpps track` and library users: YOLOv5
//! on the GPU, keypoints and orientation for the best idle boxes as one GPU batch, then the
//! ground-plane geometry on the CPU. Poses are in the robot base frame.
use crate::keypoints::{Keypoint, PoseEstimator};
use crate::nms::{Detection, NmsConfig};
use crate::yolov5::Yolov5;
use hpps::geometry::{locate, GeometryParams, KeypointObs, TrolleyEstimate};
use hpps::orientation::{decode_standard, OrientationEstimate};
use hpps::{CameraSetup, TrolleyModel};
use hpps_runtime::{Gpu, Image, Weights};
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

/// Idle trolleys per frame that get keypoints and orientation (one GPU batch).
pub const MAX_IDLE: usize = 4;

/// One idle trolley of a frame.
pub struct IdleTrolley {
    pub detection: Detection,
    pub keypoints: Vec<Keypoint>,
    pub orientation: Option<OrientationEstimate>,
    /// The orientation network's bins (softmax), for evaluation and logging.
    pub orientation_bins: Vec<f32>,
    /// Robot-frame pose, when at least one keypoint passed the geometry's guards.
    pub estimate: Option<TrolleyEstimate>,
}

pub struct FrameResult {
    pub detections: Vec<Detection>,
    pub idle: Vec<IdleTrolley>,
    pub detect_ms: f64,
    pub pose_ms: f64,
    pub geometry_ms: f64,
}

pub struct Perception {
    detector: Yolov5,
    poser: PoseEstimator,
    pub names: Vec<String>,
    idle_class: usize,
    pub size: usize,
    pub nms: NmsConfig,
    pub setup: CameraSetup,
    pub model: TrolleyModel,
    pub geometry: GeometryParams,
}

/// Why perception could not be loaded or run.
#[derive(Debug, thiserror::Error)]
pub enum PerceptionError {
    /// The runtime or a network failed (device, weights, shapes).
    #[error(transparent)]
    Runtime(#[from] hpps_runtime::Error),
    /// The inputs do not make a usable pipeline (a missing file, a network without a head).
    #[error("{0}")]
    Setup(String),
}

fn open(path: &Path, what: &str) -> Result<Weights, PerceptionError> {
    if !path.exists() {
        return Err(PerceptionError::Setup(format!(
            "{what} weights not found at {}: run from the repository root, or pass the file (see models/weights/README.md)",
            path.display()
        )));
    }
    Ok(Weights::open(path)?)
}

impl Perception {
    /// Load the networks (a keypoint HRNet plus an orientation network, or one MEBOW-style
    /// network giving both when `orientation` is None) and compile (and warm up) everything for up to `MAX_IDLE`
    /// crops, so the first frame runs at steady-state speed.
    #[allow(clippy::too_many_arguments)]
    pub fn load(
        gpu: &Arc<Gpu>,
        detector: &Path,
        keypoints: &Path,
        orientation: Option<&Path>,
        setup: CameraSetup,
        model: TrolleyModel,
        size: usize,
        nms: NmsConfig,
    ) -> Result<Perception, PerceptionError> {
        let det_w = open(detector, "detector")?;
        let kp_w = open(keypoints, "keypoint")?;
        let or_w = orientation.map(|p| open(p, "orientation")).transpose()?;
        let mut detector = Yolov5::new(gpu, &det_w)?;
        let poser = PoseEstimator::new(gpu, &kp_w, or_w.as_ref())?;
        if poser.bins().is_none() {
            return Err(PerceptionError::Setup(format!(
                "{} has no orientation head and no --orientation network was given; HPPS needs the yaw",
                keypoints.display()
            )));
        }
        if poser.joints() != model.len() {
            return Err(PerceptionError::Setup(format!(
                "{} predicts {} keypoints but the trolley model has {} ({}); the model's keypoints must be the \
                 network's joints, in order",
                keypoints.display(),
                poser.joints(),
                model.len(),
                model.keypoints.iter().map(|k| k.name.as_str()).collect::<Vec<_>>().join(", ")
            )));
        }
        let names = detector.names().to_vec();
        let idle_class = names.iter().position(|n| n.contains("idle")).unwrap_or(0);
        let warm = Image::new(8, 8, vec![128; 256])?;
        detector.detect(&[&warm], size, size, &nms)?;
        let mut p = Perception {
            detector,
            poser,
            names,
            idle_class,
            size,
            nms,
            setup,
            model,
            geometry: GeometryParams::default(),
        };
        for n in 1..=MAX_IDLE {
            p.poser.prepare(n)?;
        }
        Ok(p)
    }

    pub fn frame(&mut self, img: &Image) -> Result<FrameResult, PerceptionError> {
        let t0 = Instant::now();
        let detections = self.detector.detect(&[img], self.size, self.size, &self.nms)?.remove(0).detections;
        let detect_ms = t0.elapsed().as_secs_f64() * 1e3;
        // Detections come sorted by confidence; the keypoint stage takes the best idle ones.
        let idle_dets: Vec<Detection> =
            detections.iter().filter(|d| d.class == self.idle_class).take(MAX_IDLE).cloned().collect();
        let t1 = Instant::now();
        let boxes: Vec<[f32; 4]> = idle_dets.iter().map(|d| [d.x0, d.y0, d.x1, d.y1]).collect();
        let poses = if boxes.is_empty() { vec![] } else { self.poser.estimate(img, &boxes)? };
        let pose_ms = t1.elapsed().as_secs_f64() * 1e3;
        let t2 = Instant::now();
        let idle = idle_dets
            .into_iter()
            .zip(poses)
            .map(|(detection, p)| {
                let orientation = p.orientation.as_ref().and_then(|probs| {
                    let probs: Vec<f64> = probs.iter().map(|&x| x as f64).collect();
                    decode_standard(&probs).ok()
                });
                let kps: Vec<KeypointObs> = p
                    .keypoints
                    .iter()
                    .enumerate()
                    .map(|(j, kp)| KeypointObs::new(j, kp.x as f64, kp.y as f64, kp.conf as f64))
                    .collect();
                let estimate = orientation
                    .as_ref()
                    .and_then(|o| locate(&self.setup, &self.model, &kps, &o.yaw_input(), &self.geometry).estimate);
                let orientation_bins = p.orientation.unwrap_or_default();
                IdleTrolley {
                    detection,
                    keypoints: p.keypoints,
                    orientation,
                    orientation_bins,
                    estimate,
                }
            })
            .collect();
        let geometry_ms = t2.elapsed().as_secs_f64() * 1e3;
        Ok(FrameResult { detections, idle, detect_ms, pose_ms, geometry_ms })
    }
}
